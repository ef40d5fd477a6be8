"""Generated C for CasADi functions: a function is written out as C by CasADi, compiled by the
system's C compiler once per machine, cached by the hash of its source, and loaded back.

The real-time iteration (:mod:`baselines.mpc.rti`) evaluates its linearisation this way: the
compiled function performs the same operations as CasADi's own virtual machine, so it gives the
same numbers (tested), in a fraction of the time.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from usv_gym._cache import (
    UnsafeCacheDir,
    cache_root,
    fallback_dir,
    private_dir,
    record_sha256,
    sha256_record,
    verify_sha256,
)

__all__ = ["cache_dir", "compiled", "library"]


#: The C compiler's flags for the linearisation (``-O1``: the generated function is one long
#: straight-line body, which ``-O2`` compiles no faster and no better).
_CFLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled CasADi functions are kept: ``$USV_GYM_CACHE``, else ``$XDG_CACHE_HOME/usv-gym``
    (``~/.cache/usv-gym``; :func:`usv_gym._cache.cache_root`, beside numba's cache)."""
    env = os.environ.get("USV_GYM_CACHE")
    if env:
        return Path(env)
    root = cache_root()
    if root is None:
        raise RuntimeError("no home directory to keep compiled functions in")
    return root[0]


def compiled(f: ca.Function, cache: Path | None = None) -> ca.Function:
    """``f`` generated as C by CasADi, compiled by the system's C compiler (``$CC``, else ``gcc``)
    and loaded back, or ``f`` itself (with a warning) where that fails.

    The library is kept in ``cache`` (default :func:`cache_dir`) under the hash of its source,
    flags and CasADi's version, so a function is compiled once per machine (the linearisation of
    the default horizon takes about a minute) and any change of the problem compiles anew.  The
    compiled function performs the same operations as CasADi's own virtual machine, so it gives
    the same numbers (tested).

    Loading a library runs its code in this process, so the directory must be private to the
    user (created 0700; a symbolic link, another user's or a group- or world-writable directory is
    refused for a private temporary one, with a warning: :func:`usv_gym._cache.private_dir`), and
    a library is loaded only if it and the SHA-256 recorded beside it when it was built
    (``<library>.sha256``) pass the same checks and the hash matches; otherwise it is compiled
    anew, with a warning, and never loaded.
    """
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c")
    gen.add(f)
    try:
        lib = library(name, gen.dump(), cache=cache)
    except OSError as exc:
        warnings.warn(f"{name}: {exc}; CasADi's interpreter is used", RuntimeWarning, stacklevel=2)
        return f
    return ca.external(name, str(lib))


def library(name: str, src: str, *, cflags: tuple[str, ...] = _CFLAGS, ldflags: tuple[str, ...] = (),
            cache: Path | None = None) -> Path:  # fmt: skip
    """The shared library compiled from the C source ``src``, kept in ``cache`` (default
    :func:`cache_dir`) under the hash of its source, flags and CasADi's version; ``OSError``
    (saying why) where no compiler is found or compiling fails.

    The checks of :func:`compiled` apply: the directory is private to the user, and the library
    is returned only if the SHA-256 recorded beside it when it was built matches.
    """
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        raise OSError("no C compiler found")
    # casadi/__init__.pyi omits __version__, which casadi/__init__.py sets.
    version: str = ca.__version__  # type: ignore[attr-defined]
    key = hashlib.sha256("\n".join([src, version, *cflags, *ldflags]).encode()).hexdigest()[:20]
    try:
        root = private_dir(cache_dir() if cache is None else Path(cache))
    except (UnsafeCacheDir, RuntimeError) as exc:  # RuntimeError: no home directory
        root = fallback_dir(exc)
    lib = root / f"{name}_{key}.so"
    try:
        why = verify_sha256(lib)
        if why is not None:
            if os.path.lexists(lib):
                warnings.warn(f"{name}: {why}; not loaded, compiled anew", RuntimeWarning, stacklevel=3)
            with tempfile.TemporaryDirectory(dir=root) as tmp:
                c, so = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
                c.write_text(src)
                subprocess.run([cc, *cflags, str(c), "-o", str(so), *ldflags], check=True, capture_output=True)
                # a process reading between the two renames sees a mismatch and compiles again
                os.replace(record_sha256(so), sha256_record(lib))
                os.replace(so, lib)  # atomic: a process compiling the same function at once is harmless
            why = verify_sha256(lib)
            if why is not None:
                raise OSError(why)
        return lib
    except subprocess.CalledProcessError as exc:
        err = exc.stderr.decode(errors="replace").strip().splitlines() if exc.stderr else []
        raise OSError(f"compiling failed ({err[0] if err else exc})") from None
    except (OSError, RuntimeError) as exc:
        raise OSError(f"compiling failed ({exc})") from None
