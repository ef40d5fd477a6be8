"""The load observer of the honest NMPC, on its own: an estimate ``τ̂_w`` of the lumped
disturbance (environmental load plus model error) from the measured velocities.

After each env period ``h`` the believed model (the scenario's ``controller_model``) predicts
``ν̂_k`` from the previous measurement, the force actually applied over the period and the
current estimate held constant (eq. (1), the env's own compiled RK4); the estimate then moves by
the momentum the prediction missed, ``τ̂_w ← τ̂_w + M (ν_k - ν̂_k) / T_obs``: a first-order lag of
time constant ``T_obs`` on the lumped load.  The body-frame load does not depend on the pose, so
only velocities, time and the applied input enter.

:class:`baselines.mpc.NMPC` holds its forecast load constant at this estimate; a policy
distilled from it (``agents.envs.observer``) reads the same estimate, so that both decide on the same
information.  Only numpy and usv_gym: no CasADi.
"""

from __future__ import annotations

import numpy as np

from usv_gym import _validate as _v
from usv_gym.core import ControllerInput
from usv_gym.disturbances import DisturbanceState
from usv_gym.dynamics import rk4_period
from usv_gym.scenarios import Scenario

__all__ = ["LoadObserver"]


class LoadObserver:
    """Per-vehicle load estimates ``d_hat`` (n, 3): N, N, N·m in the body frame.

    Parameters
    ----------
    n
        Vehicles.
    time_constant
        ``T_obs`` (s), > 0.

    Call :meth:`update` with every measurement of vehicle ``i`` (one per env period, the
    ``ControllerInput`` whose ``tau`` is the force applied since the previous one); the first
    after :meth:`reset` only records it.
    """

    def __init__(self, n: int, time_constant: float) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"LoadObserver.n must be an integer >= 0, got {n!r}")
        self.time_constant = _v.positive("LoadObserver", "time_constant", time_constant)
        self.n = int(n)
        self._dist = DisturbanceState.zeros(1)  # the constant-load model the prediction runs with
        self._dist.G[0] = np.eye(3)
        self.reset()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the estimate and the last measurement (all vehicles, or those in ``mask``)."""
        if mask is None:
            self.d_hat = np.zeros((self.n, 3))
            self.prev: list[tuple[float, np.ndarray, np.ndarray] | None] = [None] * self.n
            return
        for i in np.flatnonzero(mask):
            self.d_hat[i] = 0.0
            self.prev[i] = None

    def update(self, i: int, ci: ControllerInput, s: Scenario) -> None:
        """Vehicle ``i``'s estimate after the measurement ``ci`` (row ``i``) of scenario ``s``."""
        prev = self.prev[i]
        if prev is not None and ci.t[i] > prev[0]:
            h = float(ci.t[i] - prev[0])
            self._dist.c[0] = self.d_hat[i]
            model = s.controller_model
            _, nu = rk4_period(prev[1][None], prev[2][None], ci.tau[i : i + 1], np.array([prev[0]]), h, s.substeps,
                               model.packed()[None], self._dist)  # fmt: skip
            self.d_hat[i] += model.mass_matrix() @ (ci.nu[i] - nu[0]) / self.time_constant
        self.prev[i] = (float(ci.t[i]), ci.eta[i].copy(), ci.nu[i].copy())
