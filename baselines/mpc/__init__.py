"""The nonlinear MPC beside the paper's controllers, in the manner of acados' modules:

=================================  ==============================================================
:mod:`baselines.mpc.plant`         the plant (eq. (1)) with RK4 as CasADi expressions
:mod:`baselines.mpc.observer`      the load observer the honest MPC plans with
:mod:`baselines.mpc.problem`       the parameters (:class:`NMPCParams`) and the NLP over the horizon
:mod:`baselines.mpc.policy`        the reference policy :class:`NMPC` (honest and privileged)
:mod:`baselines.mpc.rti`           the real-time iteration (one SQP step per call)
:mod:`baselines.mpc.ocp_qp`        its QP in stages, solved by HPIPM
:mod:`baselines.mpc.filter`        the predictive safety filter around any policy (:class:`SafetyFilter`)
:mod:`baselines.mpc.codegen`       generated C for CasADi functions, compiled once and cached
:mod:`baselines.mpc.feasibility`   per-scenario feasibility evidence and a verdict
=================================  ==============================================================

All but :mod:`baselines.mpc.observer` need the ``mpc`` extra (CasADi); ``NMPC``, ``NMPCParams``
and ``SafetyFilter`` are imported from here on first use, so importing the package costs nothing.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from typing import Any

from usv_gym.cli import MissingExtra

__all__ = ["NMPC", "NMPCParams", "SafetyFilter"]  # imported from their modules on first use
_HOME = {"NMPC": "baselines.mpc.policy", "NMPCParams": "baselines.mpc.policy", "SafetyFilter": "baselines.mpc.filter"}


def _require_casadi(what: str) -> None:
    if importlib.util.find_spec("casadi") is None:
        raise MissingExtra(f"{what} needs CasADi, the mpc extra: pip install 'usv-gym[mpc]'")


def __getattr__(name: str) -> Any:
    if name in __all__:
        _require_casadi(f"baselines.mpc.{name}")
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module 'baselines.mpc' has no attribute {name!r}")


def feasibility_cli() -> int:
    """``usv-feasibility``: :func:`baselines.mpc.feasibility.cli`, or one line naming the extra
    when CasADi is not installed (this module imports without it)."""
    try:
        _require_casadi("usv-feasibility")
    except MissingExtra as exc:
        print(f"usv-feasibility: error: {exc}", file=sys.stderr)
        return 2
    return int(importlib.import_module("baselines.mpc.feasibility").cli())
