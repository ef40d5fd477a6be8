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

__all__ = ["cache_dir", "compiled"]


#: The C compiler's flags for the linearisation (``-O1``: the generated function is one long
#: straight-line body, which ``-O2`` compiles no faster and no better).
_CFLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled CasADi functions are kept: ``$USV_GYM_CACHE``, else ``$XDG_CACHE_HOME/usv-gym``
    (``~/.cache/usv-gym``)."""
    env = os.environ.get("USV_GYM_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "usv-gym"


def compiled(f: ca.Function, cache: Path | None = None) -> ca.Function:
    """``f`` generated as C by CasADi, compiled by the system's C compiler (``$CC``, else ``gcc``)
    and loaded back, or ``f`` itself (with a warning) where that fails.

    The library is kept in ``cache`` (default :func:`cache_dir`) under the hash of its source,
    flags and CasADi's version, so a function is compiled once per machine (the linearisation of
    the default horizon takes about a minute) and any change of the problem compiles anew.  The
    compiled function performs the same operations as CasADi's own virtual machine, so it gives
    the same numbers (tested).
    """
    cc = shutil.which(os.environ.get("CC", "gcc"))
    if cc is None:
        warnings.warn(f"{f.name()}: no C compiler found; CasADi's interpreter is used", RuntimeWarning, stacklevel=2)
        return f
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c")
    gen.add(f)
    src = gen.dump()
    key = hashlib.sha256("\n".join([src, ca.__version__, *_CFLAGS]).encode()).hexdigest()[:20]
    root = cache_dir() if cache is None else Path(cache)
    lib = root / f"{name}_{key}.so"
    try:
        if not lib.exists():
            root.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=root) as tmp:
                c, so = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
                c.write_text(src)
                subprocess.run([cc, *_CFLAGS, str(c), "-o", str(so)], check=True, capture_output=True)
                os.replace(so, lib)  # atomic: a process compiling the same function at once is harmless
        return ca.external(name, str(lib))
    except (OSError, subprocess.CalledProcessError, RuntimeError) as exc:
        warnings.warn(f"{name}: compiling failed ({exc}); CasADi's interpreter is used", RuntimeWarning, stacklevel=2)
        return f
