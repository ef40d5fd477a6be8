"""Cache directories only their owner can write: another user's directory, a world-writable one and
a symbolic link are refused, with a warning, for a fresh private temporary directory; a private
one is used.  Old key directories are pruned, and nothing but this user's key directories."""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
import time
from pathlib import Path

import pytest

from usv_gym import _cache

posix = pytest.mark.skipif(not hasattr(os, "geteuid"), reason="POSIX ownership")
KEY = _cache.kernel_key()


def _other_uid(d: Path) -> None:
    d.mkdir(mode=0o700)
    if os.geteuid() != 0:
        pytest.skip("changing a directory's owner needs root")
    os.chown(d, 12345, 12345)


def _world_writable(d: Path) -> None:
    d.mkdir()
    d.chmod(0o777)


def _group_writable(d: Path) -> None:
    d.mkdir()
    d.chmod(0o770)


def _symlink(d: Path) -> None:
    target = d.parent / "elsewhere"
    target.mkdir(mode=0o700)  # private, ours: only being a link is wrong
    d.symlink_to(target)


def _a_file(d: Path) -> None:
    d.write_text("")


BAD = {
    "another user's": (_other_uid, "is owned by uid 12345"),
    "world-writable": (_world_writable, "is writable by group or others (mode 0777)"),
    "group-writable": (_group_writable, "is writable by group or others (mode 0770)"),
    "a symbolic link": (_symlink, "is a symbolic link"),
    "a file": (_a_file, "is not a directory"),
}


def _refused(d: str, refused: Path) -> Path:
    """The directory given instead of ``refused``: a new private one in the temporary directory."""
    p = Path(d)
    assert p.parent == Path(tempfile.gettempdir()) and p.name.startswith("usv-gym-cache-")
    assert not p.is_relative_to(refused.parent)
    st = os.lstat(p)
    assert stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid() and stat.S_IMODE(st.st_mode) == 0o700
    return p


@posix
@pytest.mark.parametrize("level", ["usv-gym", "numba", "key"])
@pytest.mark.parametrize("kind", list(BAD))
def test_an_unsafe_numba_cache_directory_is_refused_for_a_private_one(tmp_path, kind, level):
    """Each unsafe state, at each directory the project makes (``usv-gym``, ``numba``, the key),
    gives one warning naming the directory and the reason, and a private temporary directory."""
    make, reason = BAD[kind]
    root = tmp_path / "usv-gym"
    bad = {"usv-gym": root, "numba": root / "numba", "key": root / "numba" / KEY}[level]
    bad.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    make(bad)
    with pytest.warns(_cache.UnsafeCacheDirWarning) as rec:
        d, by_user = _cache.numba_cache_dir({"XDG_CACHE_HOME": str(tmp_path)})
    try:
        assert not by_user and len(rec) == 1
        msg = str(rec[0].message)
        assert f"{bad}: it {reason}" in msg and d in msg and "\n" not in msg
        _refused(d, bad)
    finally:
        shutil.rmtree(d, ignore_errors=True)


@posix
def test_a_private_numba_cache_directory_is_used(tmp_path, recwarn):
    """Fresh: every directory made is 0700.  Existing, ours and not writable by others (0755 too):
    used as it is, without a warning."""
    d, _ = _cache.numba_cache_dir({"XDG_CACHE_HOME": str(tmp_path)})
    want = tmp_path / "usv-gym" / "numba" / KEY
    assert Path(d) == want
    for p in (want, want.parent, want.parent.parent):
        assert stat.S_IMODE(os.lstat(p).st_mode) == 0o700
    for p in (want, want.parent, want.parent.parent):
        p.chmod(0o755)
    assert _cache.numba_cache_dir({"XDG_CACHE_HOME": str(tmp_path)})[0] == d
    assert not [w for w in recwarn if issubclass(w.category, _cache.UnsafeCacheDirWarning)]


@posix
def test_the_users_cache_home_itself_may_be_a_link(tmp_path, recwarn):
    """``XDG_CACHE_HOME`` (or ``~/.cache``) is the user's and not checked: pointing it elsewhere
    with a symbolic link is common.  Only what the project makes below it is."""
    real = tmp_path / "disk"
    real.mkdir()
    (tmp_path / "home").symlink_to(real)
    d, _ = _cache.numba_cache_dir({"XDG_CACHE_HOME": str(tmp_path / "home")})
    assert Path(d) == tmp_path / "home" / "usv-gym" / "numba" / KEY and (real / "usv-gym").is_dir()
    assert not [w for w in recwarn if issubclass(w.category, _cache.UnsafeCacheDirWarning)]


@posix
@pytest.mark.parametrize("kind", list(BAD))
def test_private_dir_checks_only_below_its_base(tmp_path, kind):
    """:func:`private_dir` raises for each unsafe state of a component it makes; the same state
    in ``base`` or above is not its business."""
    make, reason = BAD[kind]
    make(tmp_path / "x")
    with pytest.raises(_cache.UnsafeCacheDir, match=reason.replace("(", r"\(").replace(")", r"\)")):
        _cache.private_dir(tmp_path / "x")
    if kind != "a file":
        assert _cache.private_dir(tmp_path / "x" / "y", base=tmp_path / "x") == tmp_path / "x" / "y"


def test_uncreatable_directory_is_refused(tmp_path):
    """A cache home that cannot be created (a read-only parent) is refused, with the OS's reason."""
    if os.geteuid() == 0:  # root writes anywhere: make the parent a file instead
        (tmp_path / "ro").write_text("")
        want = "cannot be created"
    else:
        (tmp_path / "ro").mkdir(mode=0o500)
        want = "cannot be created (Permission denied)"
    with pytest.warns(_cache.UnsafeCacheDirWarning, match=want.replace("(", r"\(").replace(")", r"\)")):
        d = _cache.usable_dir(tmp_path / "ro" / "home" / "usv-gym", base=tmp_path / "ro" / "home")
    shutil.rmtree(d)


def test_check_private_file(tmp_path):
    """A regular file of ours, not writable by others, may be trusted; a link, a world-writable
    file, another user's or a missing one may not."""
    f = tmp_path / "lib.so"
    f.write_bytes(b"x")
    f.chmod(0o644)
    assert _cache.check_private_file(f) is None
    (tmp_path / "link").symlink_to(f)
    assert "symbolic link" in _cache.check_private_file(tmp_path / "link")
    assert "cannot be read" in _cache.check_private_file(tmp_path / "missing")
    f.chmod(0o666)
    assert "writable by group or others" in _cache.check_private_file(f)
    if os.geteuid() == 0:
        f.chmod(0o644)
        os.chown(f, 12345, 12345)
        assert "owned by uid 12345" in _cache.check_private_file(f)


@posix
def test_old_key_directories_are_pruned(tmp_path):
    """Beyond the ``KEEP_KEYS`` most recently used key directories, older ones are removed; the
    current one is kept however old; links, other names and other users' directories are left."""
    numba_dir = _cache.private_dir(tmp_path / "usv-gym" / "numba", base=tmp_path)
    now = time.time()
    keys = [f"{i:016x}" for i in range(7)]
    for age, k in enumerate(keys):  # keys[0] newest
        (numba_dir / k / "sub").mkdir(parents=True, mode=0o700)
        os.utime(numba_dir / k, (now - 3600 * age, now - 3600 * age))
    current = numba_dir / keys[-1]  # the oldest, but in use
    (numba_dir / "not-a-key").mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    (numba_dir / "00000000000000aa").symlink_to(outside)
    gone = _cache.prune(numba_dir, current)
    kept = sorted(p.name for p in numba_dir.iterdir())
    assert sorted(p.name for p in gone) == keys[_cache.KEEP_KEYS - 1 : -1]
    assert kept == sorted([*keys[: _cache.KEEP_KEYS - 1], keys[-1], "not-a-key", "00000000000000aa"])
    assert outside.is_dir()
    if os.geteuid() == 0:
        (numba_dir / "00000000000000bb").mkdir()
        os.utime(numba_dir / "00000000000000bb", (0, 0))
        os.chown(numba_dir / "00000000000000bb", 12345, 12345)
        assert _cache.prune(numba_dir, current) == []


def test_using_a_key_directory_marks_it_recent_and_prunes_the_rest(tmp_path):
    """``numba_cache_dir`` touches its directory and prunes its siblings."""
    numba_dir = tmp_path / "usv-gym" / "numba"
    numba_dir.mkdir(parents=True, mode=0o700)
    for i in range(_cache.KEEP_KEYS + 2):
        (numba_dir / f"{i:016x}").mkdir(mode=0o700)
    d, _ = _cache.numba_cache_dir({"XDG_CACHE_HOME": str(tmp_path)})
    assert len(list(numba_dir.iterdir())) == _cache.KEEP_KEYS and Path(d).is_dir()
    assert max(numba_dir.iterdir(), key=lambda p: p.stat().st_mtime) == Path(d)
