"""The kernel cache of a read-only install (imported first by ``usv_gym``)."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=d).close()
    except OSError:
        return False
    return True


def _numba_cache_dir() -> str | None:
    """Where the compiled kernels are cached when this package's directory is read-only.

    numba caches each ``cache=True`` kernel beside its source (``__pycache__``), else under
    ``~/.cache/numba``; with neither writable it cannot cache at all (a read-only install in a
    container would not even import).  Unless ``NUMBA_CACHE_DIR`` is set, a read-only package
    directory makes the cache ``$XDG_CACHE_HOME/usv-gym/numba`` (default ``~/.cache/usv-gym/numba``),
    or ``<tmp>/usv-gym-numba-<uid>`` when that is not writable either, so every process after the
    first loads the kernels instead of compiling them.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    if _writable(Path(__file__).resolve().parent / "__pycache__"):
        return None  # numba's own cache beside the sources
    candidates = []
    try:
        candidates.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "usv-gym" / "numba")
    except RuntimeError:  # no home directory
        pass
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    candidates.append(Path(tempfile.gettempdir()) / f"usv-gym-numba-{uid}")
    for d in candidates:
        if _writable(d):
            os.environ["NUMBA_CACHE_DIR"] = str(d)
            if "numba" in sys.modules:  # numba read its configuration when it was imported
                sys.modules["numba"].config.CACHE_DIR = str(d)
            return str(d)
    return None


#: The directory the kernels are cached in when it is not numba's default (see ``_numba_cache_dir``).
NUMBA_CACHE_DIR = _numba_cache_dir()
