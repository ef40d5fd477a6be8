"""The numba cache is keyed on the kernel modules' sources: an edit of a module whose function a
cached kernel of another module calls recompiles that kernel (numba's own cache would load the old
machine code), and the list of keyed modules misses none."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import pytest

import usv_gym
from usv_gym import _cache

SRC = Path(usv_gym.__file__).resolve().parent.parent
PACKAGES = ("usv_gym", "baselines")
_ON_DISK = re.compile(r"\bcache\s*=\s*True\b")
_NUMBA_DECORATORS = {"njit", "jit", "vectorize", "guvectorize", "cfunc", "stencil", "generated_jit"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _source_modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((SRC / pkg).rglob("*.py"))}


class _Deps:
    """Which modules of the two packages decide what a name of a module compiles to: its own
    module, and recursively those of the names its value (an assignment) or its numba-compiled
    body reads (numba freezes globals and compiles callees into the caller)."""

    def __init__(self, modules: dict[str, Path]) -> None:
        self.modules = modules
        self.memo: dict[tuple[str, str], set[str]] = {}
        self.parsed: dict[str, tuple[dict, dict, dict]] = {}

    def _parse(self, mod: str):
        if mod not in self.parsed:
            tree = ast.parse(self.modules[mod].read_text(encoding="utf-8"))
            imports, defs, aliases = {}, {}, {}  # name -> (module, name); name -> node; name -> module
            for node in tree.body:
                if isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:  # relative: resolved against this module's package
                        parts = mod.split(".")
                        keep = len(parts) - node.level + (self.modules[mod].name == "__init__.py")
                        base = ".".join([*parts[:keep], base] if base else parts[:keep])
                    for a in node.names:
                        if f"{base}.{a.name}" in self.modules:
                            aliases[a.asname or a.name] = f"{base}.{a.name}"
                        elif base in self.modules:
                            imports[a.asname or a.name] = (base, a.name)
                elif isinstance(node, ast.Import):
                    for a in node.names:
                        if a.name in self.modules and a.asname:
                            aliases[a.asname] = a.name
                elif isinstance(node, ast.FunctionDef | ast.ClassDef):
                    defs[node.name] = node
                elif isinstance(node, ast.Assign | ast.AnnAssign):
                    for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                        for n in ast.walk(t):
                            if isinstance(n, ast.Name):
                                defs[n.id] = node
            self.parsed[mod] = (imports, defs, aliases)
        return self.parsed[mod]

    def of_node(self, mod: str, node: ast.AST) -> set[str]:
        imports, defs, aliases = self._parse(mod)
        out = {mod}
        for n in ast.walk(node):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases:
                out |= self.of_name(aliases[n.value.id], n.attr)
            elif isinstance(n, ast.Name):
                if n.id in aliases:
                    out.add(aliases[n.id])
                elif n.id in imports:
                    out |= self.of_name(*imports[n.id])
                elif n.id in defs and defs[n.id] is not node:
                    out |= self.of_name(mod, n.id)
        return out

    def of_name(self, mod: str, name: str) -> set[str]:
        key = (mod, name)
        if key in self.memo:
            return self.memo[key]
        self.memo[key] = {mod}  # a cycle adds nothing new
        imports, defs, _ = self._parse(mod)
        node = defs.get(name)
        if name in imports:
            deps = {mod} | self.of_name(*imports[name])
        elif isinstance(node, ast.FunctionDef) and not _is_numba(node):
            deps = {mod}  # plain Python: numba does not compile it into a kernel
        elif node is not None:
            deps = self.of_node(mod, node)
        else:
            deps = {mod}
        self.memo[key] = deps
        return deps


def _is_numba(fn: ast.FunctionDef) -> bool:
    for d in fn.decorator_list:
        f = d.func if isinstance(d, ast.Call) else d
        if (f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")) in _NUMBA_DECORATORS:
            return True
    return False


def test_every_module_with_cached_kernels_is_keyed():
    """Every module of ``usv_gym`` and ``baselines`` that enables numba's on-disk cache is in
    ``KERNEL_MODULES``, and every listed module exists (a move on main must update the list)."""
    modules = _source_modules()
    cached = {m for m, p in modules.items() if _ON_DISK.search(p.read_text(encoding="utf-8"))}
    assert "baselines.kernels" in cached and "usv_gym.core" in cached  # the scan sees them
    listed = set(_cache.KERNEL_MODULES)
    assert cached <= listed, f"add to usv_gym._cache.KERNEL_MODULES: {sorted(cached - listed)}"
    assert listed <= set(modules), f"listed but not found: {sorted(listed - set(modules))}"


def test_every_module_a_cached_kernel_reads_is_keyed():
    """The modules whose functions or globals a numba function of a kernel module reads (directly,
    through a module-level assignment, or through such a function of another module) are keyed
    too: ``usv_gym.core``'s kernels freeze ``usv_gym.bounds.Z_CLIP``, for one."""
    modules = _source_modules()
    deps = _Deps(modules)
    need: dict[str, set[str]] = {}
    for mod in _cache.KERNEL_MODULES:
        for node in ast.walk(ast.parse(modules[mod].read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and _is_numba(node):
                for dep in deps.of_node(mod, node):
                    need.setdefault(dep, set()).add(f"{mod}.{node.name}")
    assert any(k.startswith("usv_gym.core.") for k in need["usv_gym.bounds"])  # the scan sees Z_CLIP
    missing = {m: sorted(by)[:3] for m, by in need.items() if m not in _cache.KERNEL_MODULES}
    assert not missing, f"read by cached kernels but not keyed: {missing}"


def test_the_package_configured_numba_before_its_kernels():
    """``import usv_gym`` pointed numba at ``<cache root>/numba/<key of the installed sources>``
    (unless the user set ``NUMBA_CACHE_DIR``), and the kernels are cached there."""
    from usv_gym import core

    assert numba.config.CACHE_DIR == usv_gym.NUMBA_CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
    if os.environ.get("USV_GYM_NUMBA_CACHE_DIR") != usv_gym.NUMBA_CACHE_DIR:
        pytest.skip("NUMBA_CACHE_DIR set by the user")
    assert Path(usv_gym.NUMBA_CACHE_DIR).name == _cache.kernel_key()
    assert Path(core._clip._cache._cache_path).is_relative_to(usv_gym.NUMBA_CACHE_DIR)


def test_a_users_numba_cache_dir_is_honoured_and_an_inherited_one_rekeyed(tmp_path):
    """``NUMBA_CACHE_DIR`` set by the user is used as it is; one this package set in a parent
    process (marked so) is computed anew, so a child running other sources gets its own key."""
    assert _cache.numba_cache_dir({"NUMBA_CACHE_DIR": "/somewhere"}) == ("/somewhere", True)
    env = {"NUMBA_CACHE_DIR": "/parent", "USV_GYM_NUMBA_CACHE_DIR": "/parent", "XDG_CACHE_HOME": str(tmp_path)}
    d, by_user = _cache.numba_cache_dir(env)
    assert not by_user and Path(d) == tmp_path / "usv-gym" / "numba" / _cache.kernel_key()


def test_the_key_changes_with_each_keyed_source_and_nothing_else(tmp_path):
    """Every keyed module's bytes are in the key (a missing module too); another module's are not."""
    (tmp_path / "pkg").mkdir()
    for name in ("a", "b", "other"):
        (tmp_path / "pkg" / f"{name}.py").write_text(f"X = '{name}'\n")
    mods = ("pkg.a", "pkg.b", "pkg.gone")
    keys = {_cache.kernel_key(tmp_path, mods)}
    (tmp_path / "pkg" / "other.py").write_text("X = 'edited'\n")
    assert _cache.kernel_key(tmp_path, mods) in keys
    for name in ("a", "b"):
        (tmp_path / "pkg" / f"{name}.py").write_text("X = 'edited'\n")
        keys.add(_cache.kernel_key(tmp_path, mods))
    (tmp_path / "pkg" / "gone.py").write_text("")
    keys.add(_cache.kernel_key(tmp_path, mods))
    assert len(keys) == 4 and all(re.fullmatch("[0-9a-f]{16}", k) for k in keys)
    assert _cache.kernel_key(tmp_path, mods[:2]) != _cache.kernel_key(tmp_path, mods[1::-1])


# A cached kernel in module B calling one of module A: numba compiles A's function into B's cache
# entry, which it checks against B's file only.
TINY = {
    "pkg/__init__.py": "",
    "pkg/a.py": "import numba\n\n\n@numba.njit(cache=True)\ndef f():\n    return 1\n",
    "pkg/b.py": "import numba\n\nfrom pkg.a import f\n\n\n@numba.njit(cache=True)\ndef g():\n    return f() + 10\n",
}
DRIVER = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from pkg.b import g
    print(g(), sum(g.stats.cache_hits.values()), sum(g.stats.cache_misses.values()))
""")


def _tiny_tree(root: Path) -> Path:
    for rel, text in TINY.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def _edit_callee(root: Path) -> None:
    p = root / "pkg" / "a.py"
    p.write_text(p.read_text().replace("return 1", "return 2000"))


def _run(tree: Path, cache_dir: str | None) -> tuple[int, int, int]:
    """(g(), cache hits, cache misses) of a new process, numba caching in ``cache_dir`` (None:
    numba's default, ``__pycache__`` beside the sources)."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "USV_GYM_NUMBA_CACHE_DIR")}
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # Python's own bytecode cache is not what is tested
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", DRIVER, str(tree)], env=env, capture_output=True, text=True,
                         timeout=120, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr
    value, hits, misses = map(int, out.stdout.split())
    return value, hits, misses


def test_the_key_recompiles_a_caller_after_its_callees_module_changed(tmp_path):
    """Keyed on both modules, a new process after an edit of module A caches in a new directory,
    compiles B's kernel anew and returns the new value; without an edit it loads from the cache."""
    tree = _tiny_tree(tmp_path / "src")
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache")}
    mods = ("pkg.a", "pkg.b")
    d1, _ = _cache.numba_cache_dir(env, src=tree, modules=mods)
    assert _run(tree, d1) == (11, 0, 1)  # compiled
    assert _run(tree, d1) == (11, 1, 0)  # loaded
    _edit_callee(tree)
    d2, _ = _cache.numba_cache_dir(env, src=tree, modules=mods)
    assert d2 != d1 and Path(d2).parent == Path(d1).parent
    assert _run(tree, d2) == (2010, 0, 1)  # compiled anew: the edit is seen
    assert _run(tree, d2) == (2010, 1, 0)


def test_numbas_unkeyed_cache_serves_the_stale_caller(tmp_path):
    """The bug the key fixes: with numba's default cache, B's kernel is loaded after A changed and
    still returns A's old value (numba checks a cached function against its own file only)."""
    tree = _tiny_tree(tmp_path / "src")
    assert _run(tree, None) == (11, 0, 1)
    _edit_callee(tree)
    value, hits, misses = _run(tree, None)
    if value == 2010:
        pytest.skip(f"numba {numba.__version__} sees the callee's change: the key is only a belt now")
    assert (value, hits, misses) == (11, 1, 0)  # stale: the old callee's machine code, loaded
