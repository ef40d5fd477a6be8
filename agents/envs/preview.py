"""The env with the reference ahead appended: what an MPC sees over its horizon and one
observation does not tell.

An MPC plans against the reference over its whole horizon (the honest NMPC: 30 intervals of
0.1 s, so 3 s).  Where the reference changes course it turns the ship *before* the change, the
more so when the sway axis is unactuated: a sway error is corrected only by turning, and the yaw
moment is limited.  The env's observation shows the reference's velocity now
(:data:`usv_gym.OBS_LAYOUT`, ``u_d, v_d, r_d``), not when it will bend; in a training mix whose
switching times are drawn (the ``lab`` mix's line-ellipse switches at ``t_c`` ∈ U(5, 15) s) a
student distilled from the MPC must average the teacher's early turn over the episodes where the
bend comes and those where it does not.  :class:`PreviewVecEnv` appends the reference ahead,
so the teacher's decision is a function of what the student sees.

For each preview time ``h`` (s) of ``horizons``, three elements are appended, in this order:

=====  ==============================================================================
3k     Δx_b(h) = ( cos ψ ·Δx_d + sin ψ ·Δy_d)  (m), Δ = η_d(t + h) − η_d(t)
3k+1   Δy_b(h) = (−sin ψ ·Δx_d + cos ψ ·Δy_d)  (m)
3k+2   Δψ_d(h) = ψ_d(t + h) − ψ_d(t)  (rad)
=====  ==============================================================================

with ψ the *measured* heading, the frame of the observation's ``u_d, v_d`` and ``e_b``.  Each is
clipped to ±:data:`usv_gym.core.OBS_CLIP`.  The reference is the scenario's own
(:meth:`usv_gym.references.Reference.evaluate`), so the elements are exact, noise-free functions
of the reference and the time, and the measured heading.  In the agent format it is the
augmentation record ``{"kind": "preview", "horizons": [h, ...]}`` (:class:`ReferencePreview`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from agents.envs.appended import AppendedVecEnv
from agents.envs.augmentations import Augmentation, register
from usv_gym.core import OBS_CLIP

__all__ = ["PreviewVecEnv", "DEFAULT_HORIZONS", "check_horizons", "preview_features", "preview_rows",
           "ReferencePreview"]  # fmt: skip

#: The honest NMPC's horizon (3 s) in steps of its half second.
DEFAULT_HORIZONS: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)


def check_horizons(horizons: object, where: str = "preview") -> tuple[float, ...]:
    """``horizons`` as a tuple of floats: a non-empty, strictly increasing list of finite times
    > 0 (s); else a ``ValueError`` naming ``where`` and the value."""
    ok = isinstance(horizons, (list, tuple)) and len(horizons) > 0
    if ok:
        ok = all(not isinstance(h, bool) and isinstance(h, (int, float)) and math.isfinite(h) and h > 0
                 for h in horizons)  # fmt: skip
    if ok:
        ok = all(b > a for a, b in zip(horizons, horizons[1:]))
    if not ok:
        raise ValueError(f"{where} must be a non-empty, strictly increasing list of times > 0 (s), got {horizons!r}")
    return tuple(float(h) for h in horizons)


def preview_features(t: float, psi: float, reference, horizons: Sequence[float]) -> np.ndarray:
    """The appended elements (see the module docstring) of one vehicle at time ``t`` (s) with
    measured heading ``psi`` (rad) following ``reference``: float64 ``(3 len(horizons),)``."""
    times = t + np.concatenate([[0.0], np.asarray(horizons, float)])
    eta = reference.evaluate(times).eta
    d = eta[1:] - eta[0]
    c, s = math.cos(psi), math.sin(psi)
    out = np.empty((len(horizons), 3))
    out[:, 0] = c * d[:, 0] + s * d[:, 1]
    out[:, 1] = -s * d[:, 0] + c * d[:, 1]
    out[:, 2] = d[:, 2]
    out = out.reshape(-1)
    out[~np.isfinite(out)] = 0.0  # a user reference's NaN never reaches a policy
    return np.clip(out, -OBS_CLIP, OBS_CLIP)


def preview_rows(ci, scenarios, horizons: Sequence[float]) -> np.ndarray:
    """:func:`preview_features` of every vehicle of the measurement ``ci`` (``usv_gym.ControllerInput``)
    following ``scenarios``: float32 ``(N, 3 len(horizons))``, the elements a policy reads."""
    rows = [preview_features(float(ci.t[i]), float(ci.eta[i, 2]), s.reference, horizons)
            for i, s in enumerate(scenarios)]  # fmt: skip
    return np.asarray(rows, np.float32).reshape(len(scenarios), 3 * len(horizons))


class PreviewVecEnv(AppendedVecEnv):
    """An SB3 ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs with the reference ahead appended
    to every observation (three elements per preview time, see the module docstring).

    Parameters
    ----------
    venv
        The envs (a ``DummyVecEnv`` of the bare env); read through
        :func:`baselines.policy.make_reader`, the path every reference controller reads by.
    horizons
        Preview times (s), strictly increasing and > 0; default :data:`DEFAULT_HORIZONS`.

    Notes
    -----
    The ``terminal_observation`` of an ended episode carries the elements of that episode's last
    observation before it (by the time they could be read the env has reset to a new reference).
    """

    def __init__(self, venv: VecEnv, horizons: Sequence[float] = DEFAULT_HORIZONS) -> None:
        self.horizons = check_horizons(horizons, "PreviewVecEnv horizons")
        super().__init__(venv, 3 * len(self.horizons))

    def _compute(self, ci, scenarios, out) -> None:
        out[:] = preview_rows(ci, scenarios, self.horizons)


@register
class ReferencePreview(Augmentation):
    """Record ``{"kind": "preview", "horizons": [h, ...]}``: the reference ahead appended
    (:class:`PreviewVecEnv`, preview times in s)."""

    KIND = "preview"
    FIELDS = ("horizons",)

    def __init__(self, horizons: Sequence[float]) -> None:
        self.horizons = check_horizons(horizons, "field 'horizons'")

    def record(self) -> dict[str, Any]:
        return {"horizons": list(self.horizons)}

    def wrap_env(self, venv: VecEnv) -> VecEnv:
        return PreviewVecEnv(venv, self.horizons)
