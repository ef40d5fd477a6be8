"""Reference policies: the controllers of Dai, He and Lin (2019), MBC (§3) and ANNC (§4), a
nonlinear MPC under the same constraints (:mod:`baselines.mpc`, needs the ``mpc`` extra), and the
cheap baselines of :mod:`baselines.trivial` (no force; MBC's action scaled by 0.8)."""

from __future__ import annotations

import importlib
from typing import Any

from baselines.annc import ANNC, ANNCParams
from baselines.mbc import MBC, MBCParams
from baselines.policy import ReferenceController, read_env
from baselines.trivial import MBCScaled, ScaledController, ZeroAction
from usv_gym.cli import MissingExtra


class _Deferred:
    """A controller class imported on first use (the MPC needs CasADi, an optional extra)."""

    def __init__(self, module: str, attr: str, name: str, params: dict[str, Any] | None = None,
                 **kwargs: Any) -> None:  # fmt: skip
        self.module, self.attr, self.name, self.kwargs = module, attr, name, kwargs
        self.params = params  # fields of the module's NMPCParams, built at first use

    def __call__(self, env: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            mod = importlib.import_module(self.module)
            cls = getattr(mod, self.attr)  # baselines.mpc's lazy attributes refuse without CasADi
        except MissingExtra:
            raise MissingExtra(f"{self.name} needs the mpc extra: pip install 'usv-gym[mpc]'") from None
        except ImportError as exc:
            raise MissingExtra(f"{self.name} needs the mpc extra: pip install 'usv-gym[mpc]' ({exc})") from None
        if self.params is not None and not args and "params" not in kwargs:
            kwargs["params"] = mod.NMPCParams(**self.params)
        ctrl = cls(env, *args, **{**self.kwargs, **kwargs})
        ctrl.name = self.name
        return ctrl


#: Reference controllers by key: ``CONTROLLERS[key](env)`` builds one for ``env``.
CONTROLLERS: dict[str, Any] = {
    "mbc": MBC,
    "annc": ANNC,
    "nmpc": _Deferred("baselines.mpc", "NMPC", "NMPC"),
    "nmpc-oracle": _Deferred("baselines.mpc", "NMPC", "NMPC-oracle", oracle=True),
    # The real-time iteration (one structured QP per call, a few ms) instead of IPOPT's full solve.
    "nmpc-rt": _Deferred("baselines.mpc", "NMPC", "NMPC-RT", params={"solver": "rti"}),
    "nmpc-rt-oracle": _Deferred("baselines.mpc", "NMPC", "NMPC-RT-oracle", params={"solver": "rti"}, oracle=True),
    "zero": ZeroAction,
    "mbc-scaled": MBCScaled,
}


def __getattr__(name: str) -> Any:
    if name in ("NMPC", "NMPCParams"):
        return getattr(importlib.import_module("baselines.mpc"), name)
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")


__all__ = ["MBC", "MBCParams", "ANNC", "ANNCParams", "NMPC", "NMPCParams", "ReferenceController", "read_env",
           "ZeroAction", "ScaledController", "MBCScaled", "CONTROLLERS"]  # fmt: skip
