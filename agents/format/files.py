"""Small file helpers of the agent format: hashing, atomic writes, strict JSON and numpy reads."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["AgentFileError", "sha256", "atomic_write", "write_json", "write_npz", "read_json", "load_npz"]


class AgentFileError(ValueError):
    """An agent directory that cannot be loaded: the message names the file and the field."""


def sha256(path: Path) -> str:
    """The SHA-256 of the file at ``path`` as a hex string."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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


def read_json(path: Path) -> Any:
    """The JSON document at ``path`` (``NaN`` and infinities refused), or :class:`AgentFileError`."""
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise AgentFileError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise AgentFileError(f"{path}: cannot be read ({exc})") from None
    try:
        return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"{c} is not allowed")))
    except ValueError as exc:
        raise AgentFileError(f"{path}: not valid JSON ({exc})") from None


def load_npz(path: Path, expected: dict[str, tuple[tuple[int, ...], str]] | None = None) -> dict[str, np.ndarray]:
    """The arrays of a numpy archive, read without pickle; with ``expected`` (name -> (shape, dtype
    kind)) exactly those names, shapes and kinds, all finite, or :class:`AgentFileError`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise AgentFileError(f"{path}: cannot be read as a numpy archive ({exc})") from None
    if expected is not None:
        if set(arrays) != set(expected):
            missing, extra = sorted(set(expected) - set(arrays)), sorted(set(arrays) - set(expected))
            raise AgentFileError(f"{path}: arrays do not match: missing {missing}, unexpected {extra}")
        for k, (shape, kind) in expected.items():
            if arrays[k].shape != shape or arrays[k].dtype.kind != kind:
                raise AgentFileError(
                    f"{path}: array {k!r} has shape {arrays[k].shape} and dtype {arrays[k].dtype}, "
                    f"expected {shape} and kind {kind!r}"
                )
            if not np.isfinite(arrays[k]).all():
                raise AgentFileError(f"{path}: array {k!r} is not finite")
    return arrays
