"""The MPC's compiled libraries are loaded only after a hash check: a library whose bytes are not
those recorded when it was built (tampered, swapped, truncated), whose record is missing, or
which another user could have written, is compiled anew and never loaded; so is one in a directory
another user could write to (a private temporary directory is used instead, with a warning)."""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path

import pytest

from usv_gym import _cache

ca = pytest.importorskip("casadi")
nmpc_rt = pytest.importorskip("baselines.mpc.codegen")
pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="no C compiler")


def _tiny(factor: float):
    """A function named ``tiny`` (the library's symbol): ``x -> factor * x``."""
    x = ca.SX.sym("x")
    return ca.Function("tiny", [x], [factor * x])


@pytest.fixture
def loads(monkeypatch):
    """Every library CasADi is asked to load: (path, SHA-256 of its bytes at that moment)."""
    seen = []
    real = ca.external

    def spy(name, path, *args):
        seen.append((Path(path), _cache.file_sha256(path)))
        return real(name, path, *args)

    monkeypatch.setattr(ca, "external", spy)
    return seen


def _library(cache: Path) -> Path:
    (lib,) = cache.glob("tiny_*.so")
    return lib


def _recorded(lib: Path) -> str:
    return _cache.sha256_record(lib).read_text().strip()


def test_a_built_library_is_recorded_and_loaded_again_without_building(tmp_path, loads, recwarn):
    """The build writes ``<library>.sha256``; the next call verifies and loads the same file."""
    f = nmpc_rt.compiled(_tiny(2.0), cache=tmp_path)
    lib = _library(tmp_path)
    assert float(f(3.0)) == 6.0 and not f.is_a("SXFunction")
    assert _recorded(lib) == _cache.file_sha256(lib) and loads == [(lib, _recorded(lib))]
    mtime = lib.stat().st_mtime_ns
    assert float(nmpc_rt.compiled(_tiny(2.0), cache=tmp_path)(3.0)) == 6.0
    assert lib.stat().st_mtime_ns == mtime and len(loads) == 2
    assert not [w for w in recwarn if "not loaded" in str(w.message)]


def _tamper_append(lib: Path) -> None:
    with open(lib, "ab") as fh:
        fh.write(b"\0")


def _tamper_record(lib: Path) -> None:
    _cache.sha256_record(lib).unlink()


def _tamper_mode(lib: Path) -> None:
    lib.chmod(0o666)


def _tamper_link(lib: Path) -> None:
    copy = lib.parent.parent / "copy.so"
    shutil.copy2(lib, copy)
    lib.unlink()
    lib.symlink_to(copy)


TAMPER = {
    "a byte appended": (_tamper_append, "is not the"),
    "no record": (_tamper_record, "cannot be read"),
    "world-writable": (_tamper_mode, "writable by group or others"),
    "a symbolic link": (_tamper_link, "symbolic link"),
}


@pytest.mark.parametrize("kind", list(TAMPER))
def test_a_library_failing_its_check_is_not_loaded_but_built_anew(tmp_path, loads, kind):
    """After the tampering, the call warns (naming the reason), compiles anew and loads only a
    file whose bytes are those just recorded: the tampered file is never loaded."""
    cache = tmp_path / "cache"
    nmpc_rt.compiled(_tiny(2.0), cache=cache)
    lib = _library(cache)
    tamper, why = TAMPER[kind]
    tamper(lib)
    bad = _cache.file_sha256(lib)
    loads.clear()
    with pytest.warns(RuntimeWarning, match=f"{why}.*not loaded, compiled anew"):
        f = nmpc_rt.compiled(_tiny(2.0), cache=cache)
    assert float(f(3.0)) == 6.0 and not f.is_a("SXFunction")
    assert loads == [(lib, _recorded(lib))] and _cache.verify_sha256(lib) is None
    if kind == "a byte appended":
        assert bad != _recorded(lib)


def test_a_swapped_library_is_not_run(tmp_path):
    """A working library of the same symbol but other code (``3 x`` for ``2 x``) put in place of
    the recorded one, in a directory not loaded from before: the call still computes ``2 x``."""
    nmpc_rt.compiled(_tiny(3.0), cache=tmp_path / "evil")
    nmpc_rt.compiled(_tiny(2.0), cache=tmp_path / "good")
    evil, good = _library(tmp_path / "evil"), _library(tmp_path / "good")
    swapped = tmp_path / "swapped"
    swapped.mkdir(mode=0o700)
    shutil.copy2(evil, swapped / good.name)
    shutil.copy2(_cache.sha256_record(good), _cache.sha256_record(swapped / good.name))
    with pytest.warns(RuntimeWarning, match="not loaded, compiled anew"):
        f = nmpc_rt.compiled(_tiny(2.0), cache=swapped)
    assert float(f(3.0)) == 6.0


@pytest.mark.skipif(not hasattr(os, "geteuid"), reason="POSIX ownership")
def test_an_unsafe_library_directory_is_refused_for_a_private_one(tmp_path, loads):
    """A world-writable cache directory: one warning naming it, the library built and loaded in a
    private temporary directory instead, reused by the next call (no second warning)."""
    bad = tmp_path / "shared"
    bad.mkdir()
    bad.chmod(0o777)
    with pytest.warns(_cache.UnsafeCacheDirWarning, match=f"{bad}: it is writable by group or others"):
        f = nmpc_rt.compiled(_tiny(2.0), cache=bad)
    assert float(f(3.0)) == 6.0 and not list(bad.iterdir())
    ((lib, _),) = loads
    assert lib.parent.name.startswith("usv-gym-cache-") and (lib.parent.stat().st_mode & 0o777) == 0o700
    with warnings.catch_warnings(record=True) as again:
        warnings.simplefilter("always")
        nmpc_rt.compiled(_tiny(2.0), cache=bad)
    assert not again and [p for p, _ in loads] == [lib, lib]
    shutil.rmtree(lib.parent)


def test_the_default_library_directory_is_the_private_per_user_one(tmp_path, monkeypatch):
    """Without ``cache`` or ``USV_GYM_CACHE``: ``$XDG_CACHE_HOME/usv-gym``, made 0700, beside numba's."""
    monkeypatch.delenv("USV_GYM_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert float(nmpc_rt.compiled(_tiny(2.0))(3.0)) == 6.0
    lib = _library(tmp_path / "usv-gym")
    assert _cache.verify_sha256(lib) is None and (lib.parent.stat().st_mode & 0o777) == 0o700
