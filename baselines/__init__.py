"""Reference policies: the controllers of Dai, He and Lin (2019), MBC (§3) and ANNC (§4), and a
nonlinear MPC under the same constraints (:mod:`baselines.mpc`, needs the ``mpc`` extra)."""

from __future__ import annotations

import importlib
from typing import Any

from baselines.annc import ANNC, ANNCParams
from baselines.mbc import MBC, MBCParams
from baselines.policy import ReferenceController, read_env
from usv_gym.cli import MissingExtra


class _Deferred:
    """A controller class imported on first use (the MPC needs CasADi, an optional extra)."""

    def __init__(self, module: str, attr: str, name: str, **kwargs: Any) -> None:
        self.module, self.attr, self.name, self.kwargs = module, attr, name, kwargs

    def __call__(self, env: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            cls = getattr(importlib.import_module(self.module), self.attr)
        except ImportError as exc:
            raise MissingExtra(f"{self.name} needs the mpc extra: pip install 'usv-gym[mpc]' ({exc})") from None
        return cls(env, *args, **{**self.kwargs, **kwargs})


#: Reference controllers by key: ``CONTROLLERS[key](env)`` builds one for ``env``.
CONTROLLERS: dict[str, Any] = {
    "mbc": MBC,
    "annc": ANNC,
    "nmpc": _Deferred("baselines.mpc", "NMPC", "NMPC"),
    "nmpc-oracle": _Deferred("baselines.mpc", "NMPC", "NMPC-oracle", oracle=True),
}


def __getattr__(name: str) -> Any:
    if name in ("NMPC", "NMPCParams"):
        return getattr(importlib.import_module("baselines.mpc"), name)
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")


__all__ = ["MBC", "MBCParams", "ANNC", "ANNCParams", "NMPC", "NMPCParams", "ReferenceController", "read_env",
           "CONTROLLERS"]  # fmt: skip
