"""The nonlinear MPC beside the paper's controllers, in the manner of acados' modules:

=================================  ==============================================================
:mod:`baselines.mpc.plant`         the plant (eq. (1)) with RK4 as CasADi expressions
:mod:`baselines.mpc.observer`      the load observer the honest MPC plans with
:mod:`baselines.mpc.problem`       the parameters (:class:`NMPCParams`) and the NLP over the horizon
:mod:`baselines.mpc.policy`        the reference policy :class:`NMPC` (honest and privileged)
:mod:`baselines.mpc.rti`           the real-time iteration (one SQP step per call)
:mod:`baselines.mpc.codegen`       generated C for CasADi functions, compiled once and cached
:mod:`baselines.mpc.feasibility`   per-scenario feasibility evidence and a verdict
=================================  ==============================================================

All but :mod:`baselines.mpc.observer` need the ``mpc`` extra (CasADi); ``NMPC`` and
``NMPCParams`` are imported from here on first use, so importing the package costs nothing.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["NMPC", "NMPCParams"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("baselines.mpc.policy"), name)
    raise AttributeError(f"module 'baselines.mpc' has no attribute {name!r}")
