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
from usv_gym.disturbances import DK_CONSTANT, DisturbanceState
from usv_gym.dynamics import plant_kernel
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
        # Its kind is fixed (a constant load, G = I: usv_gym.disturbances.disturbance_kinds says
        # so whatever the estimate), so the compiled plant is called with it directly; reading it
        # off the arrays at every period cost more than the prediction itself.
        self._dk, self._slots = np.array([DK_CONSTANT], dtype=np.int64), np.zeros(1, dtype=np.int64)
        self._eta, self._nu = np.zeros((1, 3)), np.zeros((1, 3))
        self._tau, self._t0 = np.zeros((1, 2)), np.zeros(1)
        self._model: tuple[object, np.ndarray, np.ndarray] | None = None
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
            d = self._dist
            d.c[0] = self.d_hat[i]
            model = s.controller_model
            if self._model is None or self._model[0] is not model:
                self._model = (model, model.packed()[None].copy(), model.mass_matrix())
            _, P, M = self._model
            self._eta[0], self._nu[0], self._tau[0], self._t0[0] = prev[1], prev[2], ci.tau[i], prev[0]
            plant_kernel(self._eta, self._nu, self._tau, self._t0, h, int(s.substeps), P, self._dk, self._slots,
                         d.G, d.c, d.amp, d.omega, d.phase, d.gm_T, d.gm_b, d.gm_w)  # fmt: skip
            self.d_hat[i] += M @ (ci.nu[i] - self._nu[0]) / self.time_constant
        self.prev[i] = (float(ci.t[i]), ci.eta[i].copy(), ci.nu[i].copy())
