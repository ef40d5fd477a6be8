"""A read-only install: the kernels are cached in the user's cache directory, so the second process
loads them instead of compiling; with no writable cache directory at all the package still imports
and runs, caching in a private temporary directory for the one process (with a warning)."""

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
import atexit, cmath, copy, ctypes, json, math, operator, pickle, re, shutil, stat, tempfile, uuid
import hashlib, inspect, warnings
import numpy, scipy, scipy.special, gymnasium, gymnasium.envs.registration, llvmlite
import numba, numba.core.caching, numba.np.ufunc_db, numba.np.npyimpl, numba.cpython.mathimpl
import numba.cpython.cmathimpl, numba.misc.appdirs
if os.getuid() == 0:
    os.setgid(65534)
    os.setuid(65534)
sys.path.insert(0, sys.argv[1])
import usv_gym.core as core
assert core.__file__.startswith(sys.argv[1]), core.__file__
core._clip(0.5, 0.0, 1.0)  # one small cached kernel: compiled once, then loaded
d = sys.modules['usv_gym'].NUMBA_CACHE_DIR
print(sum(core._clip.stats.cache_hits.values()), sum(core._clip.stats.cache_misses.values()), d,
      oct(os.stat(d).st_mode & 0o777))
"""


@pytest.fixture
def read_only_install():
    """(package dir, environment, temporary root): a copy of usv_gym and a HOME, both read-only."""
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
        for k in ("NUMBA_CACHE_DIR", "USV_GYM_NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH"):
            env.pop(k, None)
        yield pkg, env, root
    finally:
        for p in [root, *root.rglob("*")]:
            try:
                p.chmod(p.stat().st_mode | stat.S_IWUSR)
            except OSError:
                pass
        shutil.rmtree(root, ignore_errors=True)


def _probe(pkg, env):
    out = subprocess.run([sys.executable, "-c", PROBE, str(pkg)], env=env, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    if out.returncode and "ModuleNotFoundError" in out.stderr and "usv_gym" not in out.stderr:
        pytest.skip(f"the interpreter cannot run unprivileged here: {out.stderr.splitlines()[-1]}")
    assert out.returncode == 0, out.stderr
    return out.stdout.split(), out.stderr


@pytest.mark.skipif(not hasattr(os, "setuid"), reason="POSIX permissions")
def test_a_read_only_install_caches_its_kernels_in_a_writable_directory(read_only_install):
    """With the package directory and HOME read-only but ``XDG_CACHE_HOME`` writable, the first
    process compiles into ``$XDG_CACHE_HOME/usv-gym/numba/<key>`` (mode 0700) and the second loads
    from it (a cache hit, no compilation)."""
    pkg, env, root = read_only_install
    xdg = root / "xdg"
    xdg.mkdir()
    if os.getuid() == 0:
        os.chown(xdg, 65534, 65534)  # the probe's unprivileged user's own cache home
    env["XDG_CACHE_HOME"] = str(xdg)
    (hits1, misses1, dir1, mode1), err1 = _probe(pkg, env)
    (hits2, misses2, dir2, mode2), err2 = _probe(pkg, env)
    assert dir1 == dir2 and Path(dir1).parent == xdg / "usv-gym" / "numba" and mode1 == "0o700"
    assert "UnsafeCacheDirWarning" not in err1 + err2
    assert (hits1, misses1) == ("0", "1")  # compiled and written
    assert (hits2, misses2) == ("1", "0")  # loaded, not compiled


@pytest.mark.skipif(not hasattr(os, "setuid"), reason="POSIX permissions")
def test_a_read_only_install_without_a_writable_cache_home_still_runs(read_only_install):
    """With nowhere to keep a per-user cache, the package imports with one warning naming the
    directory it could not create, and caches in a private temporary directory removed at exit."""
    pkg, env, root = read_only_install
    (hits, misses, d, mode), err = _probe(pkg, env)
    assert Path(d).parent == root / "tmp" and mode == "0o700" and (hits, misses) == ("0", "1")
    assert not Path(d).exists()  # removed at exit
    warned = [line for line in err.splitlines() if "UnsafeCacheDirWarning" in line]
    assert len(warned) == 1 and f"{root / 'home' / '.cache'} cannot be created" in warned[0], err
