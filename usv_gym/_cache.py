"""Private, keyed cache directories: numba's compiled kernels and the MPC's compiled libraries.

Imported first by ``usv_gym`` (before any kernel is decorated), this module points numba's cache at
``<cache root>/numba/<key>``, where

* the cache root is ``$XDG_CACHE_HOME/usv-gym``, else ``~/.cache/usv-gym`` (per user);
* the key hashes the source of every module listed in :data:`KERNEL_MODULES` with the versions of
  Python, numba, llvmlite and numpy.  numba checks a cached function against its own file only, so
  a kernel that inlines or calls a function of another module (``baselines.kernels`` compiles
  ``usv_gym.core``'s engine into its own cache) would otherwise run that function's old code after
  an edit.  Any edit of a listed module therefore recompiles every kernel once.

Every directory it creates is mode 0700 and used only if it is a real directory (``lstat``: not
a symbolic link), owned by the current user and not writable by group or others
(:func:`private_dir`): numba unpickles the index files it finds in its cache, so a directory
another user can write to would let them run code in this process.  A refused directory is
replaced by a fresh private temporary directory (``tempfile.mkdtemp``, removed at exit) with a
:class:`UnsafeCacheDirWarning`.

The MPC's compiled libraries (``baselines.mpc.codegen.compiled``) are kept in a directory checked the
same way, each with its SHA-256 recorded beside it at build time (:func:`record_sha256`) and
checked before it is loaded (:func:`verify_sha256`).

A ``NUMBA_CACHE_DIR`` set by the user is used as it is, unkeyed and unchecked: its staleness and
who can write to it are then the user's to manage.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import re
import shutil
import stat
import sys
import tempfile
import warnings
from collections.abc import Iterable, MutableMapping
from pathlib import Path

import llvmlite
import numba  # its version is part of the key; the package imports it next anyway
import numpy

__all__ = [
    "KEEP_KEYS", "KERNEL_MODULES", "NUMBA_CACHE_DIR", "UnsafeCacheDir", "UnsafeCacheDirWarning",
    "cache_root", "check_private_file", "fallback_dir", "file_sha256", "kernel_key", "numba_cache_dir",
    "private_dir", "prune", "record_sha256", "sha256_record", "usable_dir", "verify_sha256",
]  # fmt: skip

#: The modules whose source the key hashes: every module of ``usv_gym`` and ``baselines`` that
#: defines a ``numba`` function with the on-disk cache enabled, and every module whose globals such
#: a function reads (numba freezes a global into the machine code as a constant).  A test checks
#: that no such module is missing.
KERNEL_MODULES = (
    "usv_gym.bounds",  # Z_CLIP, read by usv_gym.core's kernels
    "usv_gym.layout",  # the packed arrays' columns, read by every kernel
    "usv_gym.params",  # the packed parameters' columns, read by baselines.kernels
    "usv_gym.kernels",
    "usv_gym.disturbances",
    "usv_gym.dynamics",
    "usv_gym.core",
    "usv_gym.vector_env",
    "baselines.kernels",
)

#: How many key directories of the numba cache are kept (the current one included); older ones,
#: left by edited sources or upgraded libraries, are removed.  A few, not one, so that switching
#: between branches or installs of one user does not recompile every time.
KEEP_KEYS = 4

_KEY_LEN = 16
_KEY_RE = re.compile(f"[0-9a-f]{{{_KEY_LEN}}}")
#: Where ``usv_gym`` and ``baselines`` are (both are installed side by side, or both in the tree).
_SRC = Path(__file__).resolve().parent.parent
#: Set to the directory this package chose, so that a child process (which inherits the
#: environment) tells its parent's choice from a ``NUMBA_CACHE_DIR`` the user set.
_MARK = "USV_GYM_NUMBA_CACHE_DIR"


class UnsafeCacheDir(OSError):
    """A cache directory that cannot be created or that another user could write to."""


class UnsafeCacheDirWarning(UserWarning):
    """A cache directory was refused and a private temporary one is used instead."""


def _check(st: os.stat_result, want_dir: bool) -> str | None:
    """Why a file of this ``lstat`` may not be trusted, or None."""
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if want_dir and not stat.S_ISDIR(st.st_mode):
        return "it is not a directory"
    if not want_dir and not stat.S_ISREG(st.st_mode):
        return "it is not a regular file"
    if hasattr(os, "geteuid"):
        if st.st_uid != os.geteuid():
            return f"it is owned by uid {st.st_uid}, not by this process's uid {os.geteuid()}"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"it is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def private_dir(path: str | os.PathLike, base: str | os.PathLike | None = None) -> Path:
    """``path`` made (mode 0700) and checked to be private to the current user.

    Every component of ``path`` below ``base`` (default: ``path``'s parent, so only ``path``
    itself) is created if missing and checked with ``lstat``: a real directory, owned by the
    current uid, not writable by group or others.  ``base`` is created if missing but not checked
    (it is the user's, e.g. ``~/.cache``, which may well be a symbolic link).

    Parameters
    ----------
    path
        The directory wanted.
    base
        An ancestor of ``path`` that the project does not own.

    Returns
    -------
    Path
        ``path``, absolute.

    Raises
    ------
    UnsafeCacheDir
        When a component cannot be created or fails a check; the message names it and says why.
    ValueError
        When ``path`` is not below ``base``.
    """
    path = Path(os.path.abspath(path))
    base = path.parent if base is None else Path(os.path.abspath(base))
    parts = path.relative_to(base).parts
    if not parts:
        raise ValueError(f"{path} is not below {base}")
    try:
        base.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise UnsafeCacheDir(f"{base} cannot be created ({exc.strerror or exc})") from exc
    d = base
    for part in parts:
        d = d / part
        try:
            d.mkdir(mode=0o700)
        except FileExistsError:
            pass  # ours from an earlier run, or not: the check below decides
        except OSError as exc:
            raise UnsafeCacheDir(f"{d} cannot be created ({exc.strerror or exc})") from exc
        why = _check(os.lstat(d), want_dir=True)
        if why:
            raise UnsafeCacheDir(f"{d}: {why}")
    return path


def fallback_dir(refused: BaseException | str, stacklevel: int = 2) -> Path:
    """A private temporary directory (removed at exit), with a warning saying what was refused.

    The same refusal again in this process gives the same directory and no new warning, so that
    what was cached there is found again.

    Parameters
    ----------
    refused
        The reason (usually the :class:`UnsafeCacheDir` raised by :func:`private_dir`).
    stacklevel
        As for :func:`warnings.warn`.
    """
    tmp = _FALLBACKS.get(str(refused))
    if tmp is not None:
        try:
            if _check(os.lstat(tmp), want_dir=True) is None:
                return tmp
        except OSError:
            pass  # removed meanwhile: a new one
    tmp = Path(tempfile.mkdtemp(prefix="usv-gym-cache-"))  # 0700, unpredictable name
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    _FALLBACKS[str(refused)] = tmp
    warnings.warn(f"usv-gym: cache directory refused: {refused}; using the private temporary directory "
                  f"{tmp} instead (removed at exit)", UnsafeCacheDirWarning, stacklevel=stacklevel + 1)  # fmt: skip
    return tmp


_FALLBACKS: dict[str, Path] = {}


def usable_dir(path: str | os.PathLike, base: str | os.PathLike | None = None) -> Path:
    """:func:`private_dir`, or on refusal :func:`fallback_dir` (with its warning)."""
    try:
        return private_dir(path, base)
    except UnsafeCacheDir as exc:
        return fallback_dir(exc, stacklevel=3)


def check_private_file(path: str | os.PathLike) -> str | None:
    """Why the file at ``path`` may not be trusted (missing, a symbolic link, not a regular file,
    another user's, writable by group or others), or None when it may."""
    try:
        st = os.lstat(path)
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    return _check(st, want_dir=False)


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of the file's bytes, in hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def sha256_record(path: str | os.PathLike) -> Path:
    """Where the SHA-256 of the file at ``path`` is recorded: ``<path>.sha256`` beside it."""
    return Path(f"{os.fspath(path)}.sha256")


def record_sha256(path: str | os.PathLike) -> Path:
    """Record the SHA-256 of the file at ``path`` in :func:`sha256_record` (written whole, then
    renamed into place, so a reader never sees half of it).

    Returns
    -------
    Path
        The record.
    """
    record = sha256_record(path)
    fd, tmp = tempfile.mkstemp(dir=record.parent, prefix=f".{record.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(file_sha256(path) + "\n")
        os.replace(tmp, record)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return record


def verify_sha256(path: str | os.PathLike) -> str | None:
    """Why the file at ``path`` may not be loaded, or None when it may: it and its record (see
    :func:`record_sha256`) must pass :func:`check_private_file`, and its SHA-256 equal the record."""
    record = sha256_record(path)
    for p in (path, record):
        why = check_private_file(p)
        if why:
            return f"{p}: {why}"
    try:
        want = Path(record).read_text().strip()
        got = file_sha256(path)
    except OSError as exc:
        return f"{path}: it cannot be read ({exc.strerror or exc})"
    if got != want:
        return f"{path}: its SHA-256 {got[:16]}… is not the {want[:16]}… recorded when it was built"
    return None


def cache_root(environ: MutableMapping[str, str] | None = None) -> tuple[Path, Path] | None:
    """The project's cache root and the user's directory it is in.

    Returns
    -------
    (Path, Path) or None
        ``($XDG_CACHE_HOME/usv-gym, $XDG_CACHE_HOME)``, else ``(~/.cache/usv-gym, ~/.cache)``;
        None without a home directory.  A relative ``XDG_CACHE_HOME`` is ignored, as the XDG
        specification asks.
    """
    environ = os.environ if environ is None else environ
    xdg = environ.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):
        home = Path(xdg)
    else:
        try:
            home = Path.home() / ".cache"
        except RuntimeError:  # no home directory
            return None
    return home / "usv-gym", home


def kernel_key(src: str | os.PathLike = _SRC, modules: Iterable[str] = KERNEL_MODULES) -> str:
    """The hash that names the numba cache directory.

    Parameters
    ----------
    src
        The directory the modules' packages are in.
    modules
        Dotted module names; a missing one is hashed as missing.

    Returns
    -------
    str
        16 hex digits of the SHA-256 of the sources and the versions of Python, numba, llvmlite
        and numpy (numba's own index checks numba's version only).
    """
    h = hashlib.sha256()
    for v in (sys.version, numba.__version__, llvmlite.__version__, numpy.__version__):
        h.update(v.encode() + b"\0")
    for name in modules:
        path = Path(src, *name.split("."))
        try:
            data = path.with_suffix(".py").read_bytes()
        except OSError:
            try:
                data = (path / "__init__.py").read_bytes()
            except OSError:
                data = None
        h.update(name.encode() + b"\0")
        h.update(b"missing\0" if data is None else len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:_KEY_LEN]


def prune(parent: Path, current: Path, keep: int = KEEP_KEYS) -> list[Path]:
    """Remove the key directories in ``parent`` beyond the ``keep`` most recently used.

    Only this user's real directories named like a key are considered (a symbolic link or
    anything else is left alone).  ``current`` is always kept.  A process still running on a
    removed key only loses its cache: numba recreates the directory when it next writes.

    Returns
    -------
    list of Path
        The directories removed.
    """
    uid = os.geteuid() if hasattr(os, "geteuid") else None
    old = []
    try:
        with os.scandir(parent) as it:
            for e in it:
                if e.name == current.name or not _KEY_RE.fullmatch(e.name):
                    continue
                st = e.stat(follow_symlinks=False)
                if stat.S_ISDIR(st.st_mode) and uid in (None, st.st_uid):
                    old.append((st.st_mtime, Path(e.path)))
    except OSError:
        return []
    old.sort(reverse=True)
    gone = [p for _, p in old[max(keep - 1, 0) :]]
    for p in gone:
        shutil.rmtree(p, ignore_errors=True)  # another process may be removing it too
    return gone


def numba_cache_dir(environ: MutableMapping[str, str] | None = None, src: str | os.PathLike = _SRC,
                    modules: Iterable[str] = KERNEL_MODULES) -> tuple[str, bool]:  # fmt: skip
    """The directory numba should cache this package's kernels in.

    Parameters
    ----------
    environ
        The environment (default ``os.environ``); only read.
    src, modules
        As for :func:`kernel_key`.

    Returns
    -------
    (str, bool)
        The directory, and whether the user chose it (``NUMBA_CACHE_DIR`` set other than by this
        package in a parent process), in which case it is neither keyed nor checked.
        Otherwise ``<cache root>/numba/<key>``, created and checked by :func:`private_dir`, or a
        private temporary directory (with a warning) when that is refused.
    """
    environ = os.environ if environ is None else environ
    user = environ.get("NUMBA_CACHE_DIR", "")
    if user and user != environ.get(_MARK):
        return user, True
    key = kernel_key(src, modules)
    root = cache_root(environ)
    if root is None:
        return str(fallback_dir("no home directory to keep a per-user cache in", stacklevel=3)), False
    try:
        d = private_dir(root[0] / "numba" / key, base=root[1])
    except UnsafeCacheDir as exc:
        return str(fallback_dir(exc, stacklevel=3)), False
    try:
        os.utime(d)  # its mtime is when it was last used, for pruning
    except OSError:
        pass
    prune(d.parent, d)
    return str(d), False


def _install(d: str) -> None:
    """numba told to cache in ``d``, through the environment (read when numba is imported, and
    again by its compiler whenever a ``NUMBA_`` variable changed) and its loaded configuration."""
    os.environ["NUMBA_CACHE_DIR"] = d
    os.environ[_MARK] = d
    # numba.config sets its options in a function (through globals()), so mypy sees no CACHE_DIR.
    numba.config.CACHE_DIR = d  # type: ignore[attr-defined]


def _configure() -> str:
    d, by_user = numba_cache_dir()
    if not by_user:
        _install(d)
        fresh = not any(os.scandir(d))
        if fresh and sys.stderr is not None and sys.stderr.isatty():  # a person waiting, not a log
            print("usv-gym: compiling the kernels (first run after an install or an edit: 10-20 s of CPU, "
                  "then cached)", file=sys.stderr)  # fmt: skip
    return d


#: The directory numba caches this package's kernels in (see :func:`numba_cache_dir`).
NUMBA_CACHE_DIR = _configure()
