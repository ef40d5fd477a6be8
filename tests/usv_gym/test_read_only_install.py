"""A read-only install: the kernels are cached in a writable directory, so the second process loads
them instead of compiling (and the package imports at all when neither it nor HOME is writable)."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

import usv_gym

PROBE = """
import os, sys
# Everything but usv_gym is imported before dropping privileges (the interpreter's own files may
# not be readable by the unprivileged user); usv_gym itself comes from the read-only copy.
import cmath, copy, ctypes, json, math, operator, pickle, tempfile, uuid, hashlib, inspect
import numpy, scipy, scipy.special, gymnasium, gymnasium.envs.registration
import numba, numba.core.caching, numba.np.ufunc_db, numba.np.npyimpl, numba.cpython.mathimpl
import numba.cpython.cmathimpl, numba.misc.appdirs
if os.getuid() == 0:
    os.setgid(65534)
    os.setuid(65534)
sys.path.insert(0, sys.argv[1])
import usv_gym.core as core
assert core.__file__.startswith(sys.argv[1]), core.__file__
core._clip(0.5, 0.0, 1.0)  # one small cached kernel: compiled once, then loaded
print(sum(core._clip.stats.cache_hits.values()), sum(core._clip.stats.cache_misses.values()), usv_gym.NUMBA_CACHE_DIR)
""".replace("usv_gym.NUMBA", "sys.modules['usv_gym'].NUMBA")


@pytest.mark.skipif(not hasattr(os, "setuid"), reason="POSIX permissions")
def test_a_read_only_install_caches_its_kernels_in_a_writable_directory():
    """With the package directory and HOME read-only, the first process compiles into a writable cache
    directory and the second loads from it (a cache hit, no compilation)."""
    root = Path(tempfile.mkdtemp(prefix="usv-ro-"))
    try:
        os.chmod(root, 0o755)
        pkg = root / "site"
        shutil.copytree(Path(usv_gym.__file__).parent, pkg / "usv_gym",
                        ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
        home, tmp = root / "home", root / "tmp"
        home.mkdir()
        tmp.mkdir()
        os.chmod(tmp, 0o777)
        for p in [pkg, *pkg.rglob("*"), home]:
            mode = p.stat().st_mode
            p.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
        env = {**os.environ, "HOME": str(home), "TMPDIR": str(tmp), "PYTHONDONTWRITEBYTECODE": "1"}
        for k in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH"):
            env.pop(k, None)
        runs = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", PROBE, str(pkg)], env=env, capture_output=True, text=True,
                                 timeout=300)  # fmt: skip
            if out.returncode and "ModuleNotFoundError" in out.stderr and "usv_gym" not in out.stderr:
                pytest.skip(f"the interpreter cannot run unprivileged here: {out.stderr.splitlines()[-1]}")
            assert out.returncode == 0, out.stderr
            runs.append(out.stdout.split())
        (hits1, misses1, dir1), (hits2, misses2, dir2) = runs
        assert dir1 == dir2 and Path(dir1).is_relative_to(tmp)
        assert (hits1, misses1) == ("0", "1")  # compiled and written
        assert (hits2, misses2) == ("1", "0")  # loaded, not compiled
    finally:
        for p in [root, *root.rglob("*")]:
            try:
                p.chmod(p.stat().st_mode | stat.S_IWUSR)
            except OSError:
                pass
        shutil.rmtree(root, ignore_errors=True)
