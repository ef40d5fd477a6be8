"""Small file helpers of the agent format: hashing, atomic writes, strict, bounded JSON and numpy reads.

Every read of an agent's file goes through :func:`open_regular`: the file is opened without
following a symbolic link and without blocking (a FIFO would otherwise hang the reader), must be
a regular file, and is read only up to a cap (a fixed one for JSON, the size the manifest lists
for an archive).  An archive's members are checked by name and by the uncompressed size the zip
directory declares, and each array's ``.npy`` header (shape, dtype) against what is expected,
before any of its data is read, so a hostile file costs what its honest twin would.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import stat
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "AgentFileError",
    "MAX_JSON_BYTES",
    "sha256",
    "atomic_write",
    "write_json",
    "write_npz",
    "check_dir",
    "open_regular",
    "read_bytes",
    "verify_file",
    "read_json",
    "npz_headers",
    "load_npz",
]

#: The cap on ``manifest.json`` and ``meta.json`` (a real one has a few kB).
MAX_JSON_BYTES = 1 << 20
#: The most a ``.npy`` member may hold beyond its data: numpy's own header limit and the magic.
_NPY_HEADER_MAX = 10_000 + 16
#: The largest item an agent's array may have (float64, int64).
_MAX_ITEMSIZE = 8
_OPEN_FLAGS = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)


class AgentFileError(ValueError):
    """An agent directory that cannot be loaded: the message names the file and the field."""


def atomic_write(path: str | Path, write: Callable[[Any], None]) -> Path:
    """Write ``path`` through ``write(binary file)`` into a temporary file beside it, fsync, then
    rename over ``path``: a crash leaves the old file or the new one, never half of one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            # closefd=False: some writers (SB3's zip) close the file they are given; the fsync
            # below still needs the descriptor.
            with os.fdopen(fd, "wb", closefd=False) as fh:
                write(fh)
                if not fh.closed:
                    fh.flush()
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return path


def write_json(path: Path, obj: Any) -> None:
    """``obj`` as sorted, indented JSON (no NaN or infinity), written atomically."""
    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"
    atomic_write(path, lambda fh: fh.write(text.encode()))


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` as an uncompressed numpy archive, written atomically."""
    atomic_write(path, lambda fh: np.savez(fh, **arrays))


# -- reading -----------------------------------------------------------------------------------------
def check_dir(path: Path) -> None:
    """``path`` is a directory and not a symbolic link (an agent directory, or its ``base/``), or
    :class:`AgentFileError`: a link could point the loader at files the directory does not hold."""
    try:
        st = os.lstat(path)
    except OSError:
        raise AgentFileError(f"{path}: not an agent directory (it does not exist or is not a directory)") from None
    if stat.S_ISLNK(st.st_mode):
        raise AgentFileError(f"{path}: is a symbolic link; an agent directory must be a real directory")
    if not stat.S_ISDIR(st.st_mode):
        raise AgentFileError(f"{path}: not an agent directory (it does not exist or is not a directory)")


@contextmanager
def open_regular(path: Path, max_bytes: int) -> Iterator[IO[bytes]]:
    """``path`` opened for reading if it is a regular file of at most ``max_bytes`` bytes, or
    :class:`AgentFileError` saying why not.

    ``O_NOFOLLOW`` refuses a symbolic link (one to ``/dev/zero`` or out of the directory) and
    ``O_NONBLOCK`` makes opening a FIFO return at once, so the ``fstat`` check refuses it
    instead of the reader waiting forever for a writer.
    """
    try:
        fd = os.open(path, _OPEN_FLAGS)
    except FileNotFoundError:
        raise AgentFileError(f"{path}: file is missing") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise AgentFileError(f"{path}: is a symbolic link; the files of an agent must be regular files") from None
        raise AgentFileError(f"{path}: cannot be opened ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = (
                "a FIFO"
                if stat.S_ISFIFO(st.st_mode)
                else "a directory"
                if stat.S_ISDIR(st.st_mode)
                else "a device or socket"
            )
            raise AgentFileError(f"{path}: is {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise AgentFileError(f"{path}: has {st.st_size} bytes, more than the {max_bytes} allowed")
        os.set_blocking(fd, True)  # a regular file: reads behave as usual from here
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        yield fh


def _read_capped(fh: IO[bytes], path: Path, max_bytes: int) -> bytes:
    # a file can grow after fstat (or report size 0, as /proc's do): never read past the cap
    data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise AgentFileError(f"{path}: has more than the {max_bytes} bytes allowed")
    return data


def read_bytes(path: Path, max_bytes: int) -> bytes:
    """The contents of the regular file ``path`` (at most ``max_bytes``), see :func:`open_regular`."""
    with open_regular(path, max_bytes) as fh:
        return _read_capped(fh, path, max_bytes)


def sha256(path: Path, max_bytes: int | None = None) -> str:
    """The SHA-256 of the regular file at ``path`` as a hex string (at most ``max_bytes`` read)."""
    cap = max_bytes if max_bytes is not None else 1 << 62
    h = hashlib.sha256()
    n = 0
    with open_regular(path, cap) as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            n += len(block)
            if n > cap:
                raise AgentFileError(f"{path}: has more than the {cap} bytes allowed")
            h.update(block)
    return h.hexdigest()


def verify_file(path: Path, size: int, digest: str, where: str) -> None:
    """``path`` is a regular file of exactly ``size`` bytes with SHA-256 ``digest`` (``where``
    names the manifest field that lists it), or :class:`AgentFileError`; one open, no link followed."""
    if size < 0:
        raise AgentFileError(f"{where}.bytes: must be >= 0, got {size}")
    with open_regular(path, 1 << 62) as fh:
        actual = os.fstat(fh.fileno()).st_size
        if actual != size:
            raise AgentFileError(f"{path}: has {actual} bytes, {where}.bytes' says {size} (truncated or replaced)")
        h = hashlib.sha256()
        n = 0
        for block in iter(lambda: fh.read(1 << 20), b""):
            n += len(block)
            if n > size:
                raise AgentFileError(f"{path}: grew past the {size} bytes listed in {where}.bytes'")
            h.update(block)
    if h.hexdigest() != digest:
        raise AgentFileError(f"{path}: SHA-256 differs from {where}.sha256' (the file was modified or corrupted)")


def _no_constant(c: str) -> Any:
    raise ValueError(f"{c} is not allowed")


def read_json(path: Path, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """The JSON document at ``path`` (a regular file of at most ``max_bytes``; ``NaN`` and
    infinities refused), or :class:`AgentFileError`."""
    data = read_bytes(path, max_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise AgentFileError(f"{path}: cannot be read ({exc})") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        raise AgentFileError(f"{path}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:
        raise AgentFileError(f"{path}: not valid JSON ({exc})") from None


_Header = tuple[tuple[int, ...], np.dtype]


def _read_header(stream: IO[bytes], where: str) -> tuple[_Header, bool]:
    """The ``.npy`` header of ``stream`` ((shape, dtype), fortran order), nothing past it read."""
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, EOFError, OSError, SyntaxError, TypeError, zipfile.BadZipFile) as exc:
        raise AgentFileError(f"{where}: not a numpy array ({exc})") from None
    if dtype.hasobject:
        raise AgentFileError(f"{where}: holds Python objects (dtype {dtype}); refused, they need pickle")
    return (tuple(shape), dtype), bool(fortran)


def _members(zf: zipfile.ZipFile, path: Path) -> dict[str, zipfile.ZipInfo]:
    """The archive's members by array name, each a plain ``NAME.npy`` stored or deflated, unencrypted."""
    out: dict[str, zipfile.ZipInfo] = {}
    for info in zf.infolist():
        name = info.filename
        if not name.endswith(".npy") or "/" in name or name in (".npy",):
            raise AgentFileError(f"{path}: member {name!r:.100} is not an array of the format (NAME.npy)")
        if name[:-4] in out:
            raise AgentFileError(f"{path}: member {name!r:.100} appears twice")
        if info.flag_bits & 0x1 or info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise AgentFileError(f"{path}: member {name!r:.100} is encrypted or compressed in an unsupported way")
        out[name[:-4]] = info
    return out


@contextmanager
def _archive(path: Path, max_bytes: int) -> Iterator[zipfile.ZipFile]:
    with open_regular(path, max_bytes) as fh:
        try:
            with zipfile.ZipFile(fh) as zf:
                yield zf
        except (OSError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError) as exc:
            raise AgentFileError(f"{path}: cannot be read as a numpy archive ({exc})") from None
        except MemoryError:
            raise AgentFileError(f"{path}: cannot be read as a numpy archive (out of memory)") from None


def npz_headers(path: Path, max_bytes: int) -> dict[str, _Header]:
    """Name -> (shape, dtype) of every array in the archive ``path``, from the zip directory and
    each ``.npy`` header alone: no array's data is read, whatever the header claims."""
    with _archive(path, max_bytes) as zf:
        out = {}
        for name, info in _members(zf, path).items():
            with zf.open(info) as stream:
                out[name] = _read_header(stream, f"{path}: member {info.filename!r}")[0]
        return out


def load_npz(path: Path, expected: dict[str, tuple[tuple[int, ...], str]], max_bytes: int) -> dict[str, np.ndarray]:
    """The arrays of the numpy archive ``path`` (a regular file of at most ``max_bytes``), read
    without pickle: exactly the names of ``expected`` (name -> (shape, dtype kind)), those shapes
    and kinds, all finite, or :class:`AgentFileError`.

    Names and declared sizes are checked from the zip directory, shapes and dtypes from each
    ``.npy`` header, before any data is read; nothing larger than the expected arrays is allocated.
    """
    arrays: dict[str, np.ndarray] = {}
    with _archive(path, max_bytes) as zf:
        members = _members(zf, path)
        if set(members) != set(expected):
            missing, extra = sorted(set(expected) - set(members)), sorted(set(members) - set(expected))
            raise AgentFileError(f"{path}: arrays do not match: missing {missing}, unexpected {extra!s:.200}")
        for k, (shape, kind) in expected.items():
            info = members[k]
            limit = math.prod(shape) * _MAX_ITEMSIZE + _NPY_HEADER_MAX
            if info.file_size > limit:
                raise AgentFileError(
                    f"{path}: array {k!r} declares {info.file_size} uncompressed bytes, more than the "
                    f"{limit} an array of shape {shape} can need"
                )
            with zf.open(info) as stream:
                (got_shape, dtype), fortran = _read_header(stream, f"{path}: array {k!r}")
                if got_shape != shape or dtype.kind != kind or dtype.itemsize > _MAX_ITEMSIZE:
                    raise AgentFileError(
                        f"{path}: array {k!r} has shape {got_shape!s:.100} and dtype {dtype}, "
                        f"expected {shape} and kind {kind!r}"
                    )
                nbytes = math.prod(shape) * dtype.itemsize
                try:
                    data = stream.read(nbytes)
                    rest = stream.read(1)  # reaching the end checks the member's CRC
                except (OSError, EOFError, zipfile.BadZipFile) as exc:
                    raise AgentFileError(f"{path}: array {k!r} cannot be read ({exc})") from None
                except MemoryError:
                    raise AgentFileError(f"{path}: array {k!r} cannot be read (out of memory)") from None
                if len(data) != nbytes or rest:
                    raise AgentFileError(
                        f"{path}: array {k!r} holds {'more' if rest else 'less'} data than its header says"
                    )
            arr = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C").copy()
            if not np.isfinite(arr).all():
                raise AgentFileError(f"{path}: array {k!r} is not finite")
            arrays[k] = arr
    return arrays
