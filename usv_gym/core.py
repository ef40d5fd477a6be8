"""The batched engine: ``N`` vehicles stepped together; the single env is ``N = 1`` of it.

Everything here is plain arrays; Gymnasium lives one layer up (:mod:`usv_gym.env`).  One step
follows ARCHITECTURE's data flow: saturate ``τ``, integrate the plant over the control period
(RK4, disturbance inside every stage), advance the disturbance state, measure, then evaluate the
reference and bounds at the new time and report the constraint check and the reward terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from usv_gym import _validate as _v
from usv_gym import kernels as K
from usv_gym.bounds import Z_CLIP, BoundValues
from usv_gym.disturbances import (
    DK_GAUSS_MARKOV,
    DK_GENERAL,
    DK_NONE,
    DK_SINE1,
    MAX_SINES,
    DisturbanceState,
    disturbance_kinds,
    disturbance_params,
    fill_state,
    gm_advance,
    wave_params,
)
from usv_gym.dynamics import rk4_sine1_pair, rk4_vehicle
from usv_gym.references import ReferenceValues
from usv_gym.scenarios import Scenario

__all__ = ["OBS_LAYOUT", "OBS_DIM", "observe", "RewardWeights", "Engine", "ControllerInput", "time_functions", "FAULTS"]

#: Observation elements: (name, unit, meaning). Errors use the *measured* state.
OBS_LAYOUT: tuple[tuple[str, str, str], ...] = (
    ("n_e1", "-", "e_1/e_up_1 if e_1 >= 0 else e_1/e_low_1 (±1 on the bounds), clipped to ±10"),
    ("n_e2", "-", "same for e_2"),
    ("n_e3", "-", "same for e_3"),
    ("z_1", "-", f"transformed error z_11 of eq. (10), clipped to ±{Z_CLIP:g}"),
    ("z_2", "-", "z_12"),
    ("z_3", "-", "z_13"),
    ("u", "m/s", "measured surge velocity"),
    ("v", "m/s", "measured sway velocity"),
    ("r", "rad/s", "measured yaw rate"),
    ("u_d", "m/s", "reference velocity in the body frame, J(ψ)ᵀ η̇_d, surge"),
    ("v_d", "m/s", "same, sway"),
    ("r_d", "rad/s", "ψ̇_d"),
    ("e_low_1", "m", "lower bound magnitude e_low_1(t)"),
    ("e_low_2", "m", "e_low_2(t)"),
    ("e_low_3", "rad", "e_low_3(t)"),
    ("e_up_1", "m", "upper bound e_up_1(t)"),
    ("e_up_2", "m", "e_up_2(t)"),
    ("e_up_3", "rad", "e_up_3(t)"),
    ("e_b1", "m", "position error in the body frame, surge axis"),
    ("e_b2", "m", "position error in the body frame, sway axis"),
    ("e_3", "rad", "heading error e_3 = ψ - ψ_d"),
)
OBS_DIM = len(OBS_LAYOUT)
OBS_CLIP = 1e3  # every element is finite and within ±OBS_CLIP


@dataclass(frozen=True)
class RewardWeights:
    """``r = -w_track · mean_i n_ei² - w_effort · mean_j a_j² - w_violation · 1[violation]``."""

    tracking: float = 1.0
    effort: float = 0.01
    violation: float = 10.0

    def __post_init__(self) -> None:
        for n in ("tracking", "effort", "violation"):
            _v.positive("RewardWeights", n, getattr(self, n), allow_zero=True)


class ControllerInput(NamedTuple):
    """What a reference controller reads from the env: the *measured* state, never the truth.

    ``t`` (N,) s; ``eta`` (N, 3) m, m, rad; ``nu`` (N, 3) m/s, m/s, rad/s; ``tau`` (N, 2) the
    force and moment actually applied over the previous period (N, N·m).
    """

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray


def time_functions(
    scenarios: list[Scenario], t: np.ndarray, *, uniform: bool | None = None
) -> tuple[ReferenceValues, BoundValues]:
    """Reference and bounds of vehicle ``i`` from ``scenarios[i]`` at ``t[i]`` (one call when shared)."""
    if uniform is None:
        uniform = all(s is scenarios[0] for s in scenarios)
    if uniform:
        s = scenarios[0]
        return s.reference.evaluate(t), s.bounds.evaluate(t)
    parts = [(s.reference.evaluate(t[i : i + 1]), s.bounds.evaluate(t[i : i + 1])) for i, s in enumerate(scenarios)]
    ref = ReferenceValues(*(np.concatenate([p[0][k] for p in parts]) for k in range(3)))
    bnd = BoundValues(*(np.concatenate([p[1][k] for p in parts]) for k in range(6)))
    return ref, bnd


# -- report layout (one row per vehicle) ---------------------------------------------------------
R_E, R_MARGIN, R_Z, R_NE, R_LOW, R_UP, R_REF = 0, 3, 6, 9, 12, 15, 18  # R_REF: η_d, η̇_d, η̈_d (9)
R_VIOL, R_COST, R_TRACK, R_EFFORT, R_VIOLPEN, R_REWARD, R_FAULT = 27, 28, 29, 30, 31, 32, 33
# A copy of the state in the same fresh row, so an env's info can be views of it, never copies.
R_ETA, R_NU, R_ETAM, R_NUM, R_TAU, R_T = 34, 37, 40, 43, 46, 48
N_REPORT = 49

FAULTS = {0: None, 1: "non-finite state", 2: "diverged: a body velocity exceeded max_speed"}


@numba.njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@numba.njit(cache=True, inline="always")
def _oclip(x, lo, hi):
    """An observation element: clipped, and 0 for NaN (a user reference's NaN never leaves the engine)."""
    return 0.0 if x != x else min(max(x, lo), hi)


@numba.njit(cache=True, inline="always")
def _observe_into(obs, eta_m, nu_m, ref, low, up, z_true, exact):
    """One vehicle's observation (:data:`OBS_LAYOUT`) from the measured state; with ``exact``
    (the measured position is the true one) the transformed errors are the report's ``z_true``,
    the same formula on the same numbers."""
    c = math.cos(eta_m[2])
    s = math.sin(eta_m[2])
    for a in range(3):
        e = eta_m[a] - ref[a]
        n = e / up[a] if e >= 0.0 else e / low[a]
        obs[a] = _oclip(n, -10.0, 10.0)
        if exact:
            z = z_true[a]
        elif -low[a] < e < up[a]:
            z = 0.5 * math.log((low[a] + e) * up[a] / (low[a] * (up[a] - e)))
        else:
            z = Z_CLIP if e >= up[a] else -Z_CLIP
        obs[3 + a] = _oclip(z, -Z_CLIP, Z_CLIP)
        obs[6 + a] = _oclip(nu_m[a], -OBS_CLIP, OBS_CLIP)
        obs[12 + a] = _oclip(low[a], -OBS_CLIP, OBS_CLIP)
        obs[15 + a] = _oclip(up[a], -OBS_CLIP, OBS_CLIP)
    e0 = eta_m[0] - ref[0]
    e1 = eta_m[1] - ref[1]
    obs[9] = _oclip(c * ref[3] + s * ref[4], -OBS_CLIP, OBS_CLIP)
    obs[10] = _oclip(-s * ref[3] + c * ref[4], -OBS_CLIP, OBS_CLIP)
    obs[11] = _oclip(ref[5], -OBS_CLIP, OBS_CLIP)
    obs[18] = _oclip(c * e0 + s * e1, -OBS_CLIP, OBS_CLIP)
    obs[19] = _oclip(-s * e0 + c * e1, -OBS_CLIP, OBS_CLIP)
    obs[20] = _oclip(eta_m[2] - ref[2], -OBS_CLIP, OBS_CLIP)


@numba.njit(cache=True, inline="always")
def _report_into(rep, obs, i, t, eta, nu_m_row, eta_m_row, ref_kind, ref_par, ref_ext, bnd):
    """Reference, bounds, constraint check (true state) and observation (measured) at ``t``."""
    ref = rep[R_REF : R_REF + 9]
    if ref_kind[i] >= 0:
        K.ref_eval(ref_kind[i], ref_par[i], t, ref)
    else:
        for j in range(9):
            ref[j] = ref_ext[i, j]
    lows = rep[R_LOW : R_LOW + 3]
    ups = rep[R_UP : R_UP + 3]
    K.bound_low_up(bnd[i], t, lows, ups)
    viol = 0.0
    for a in range(3):
        low = lows[a]
        up = ups[a]
        e = eta[i, a] - ref[a]
        rep[R_E + a] = e
        m = min(e + low, up - e) / (0.5 * (up + low))
        rep[R_MARGIN + a] = m
        if m <= 0.0:
            viol = 1.0
        if -low < e < up:
            z = 0.5 * math.log((low + e) * up / (low * (up - e)))
        else:
            z = Z_CLIP if e >= up else -Z_CLIP
        rep[R_Z + a] = _clip(z, -Z_CLIP, Z_CLIP)
        rep[R_NE + a] = abs(e / up if e >= 0.0 else e / low)
    rep[R_VIOL] = viol
    rep[R_COST] = viol
    for a in range(3):
        rep[R_ETA + a] = eta[i, a]
        rep[R_ETAM + a] = eta_m_row[a]
        rep[R_NUM + a] = nu_m_row[a]
    rep[R_T] = t
    exact = eta_m_row[0] == eta[i, 0] and eta_m_row[1] == eta[i, 1] and eta_m_row[2] == eta[i, 2]
    _observe_into(obs, eta_m_row, nu_m_row, ref, lows, ups, rep[R_Z : R_Z + 3], exact)


@numba.njit(cache=True)
def _plant_one(i, xs, eta, nu, tau, t, dt, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b, gm_w):  # noqa: PLR0913
    """Vehicle ``i``'s state after the period (:func:`usv_gym.dynamics.rk4_vehicle`) into ``xs[i]``."""
    dp = disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
    wv = wave_params(dk[i], i, amp, omega, phase)
    x = rk4_vehicle(eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2], tau[i, 0], tau[i, 1], t[i], dt[i],
                    substeps[i], P[i], dk[i], slots[i], dp, wv)  # fmt: skip
    for j in range(6):
        xs[i, j] = x[j]


def observe(ci: ControllerInput, scenarios: list[Scenario]) -> np.ndarray:
    """The observation (:data:`OBS_LAYOUT`, float32 ``(N, OBS_DIM)``) the env shows at the
    measurement ``ci`` of vehicles following ``scenarios``: the engine's own kernel on the
    reference and bounds at ``ci.t`` and the measured ``η, ν``, so a controller that reads the env
    through its measurement (``baselines.read_env``) sees what an agent on the env sees.

    Raises ``ValueError`` when the arrays and the scenarios disagree in number."""
    n = len(scenarios)
    if ci.t.shape != (n,) or ci.eta.shape != (n, 3) or ci.nu.shape != (n, 3):
        raise ValueError(f"observe: need one scenario per vehicle, got {n} scenario(s) and a measurement of shapes "
                         f"t {ci.t.shape}, eta {ci.eta.shape}, nu {ci.nu.shape}")  # fmt: skip
    ref, bnd = time_functions(scenarios, np.asarray(ci.t, float))
    r9 = np.ascontiguousarray(np.concatenate([ref.eta, ref.deta, ref.ddeta], axis=1))
    low, up = np.ascontiguousarray(bnd.low), np.ascontiguousarray(bnd.up)
    eta, nu = np.ascontiguousarray(ci.eta, float), np.ascontiguousarray(ci.nu, float)
    obs = np.zeros((n, OBS_DIM), np.float32)
    z = np.zeros(3)
    for i in range(n):  # not ``exact``: with the true position measured the formula is the same
        _observe_into(obs[i], eta[i], nu[i], r9[i], low[i], up[i], z, False)
    return obs


@numba.njit(cache=True)
def engine_step(  # noqa: PLR0913
    action, t, k, eta, nu, eta_m, nu_m, tau, dt, substeps, P, act_scale, act_limit, noise_std,
    dk, slots, G, c, amp, omega, phase, gm_T, gm_sigma_w, gm_wmax, gm_b, gm_w, gm_hold, gm_elapsed,
    ref_kind, ref_par, ref_ext, bnd, noise_draw, gm_draw, weights, max_speed, active, obs, rep,
):  # fmt: skip
    """One control period for ``N`` vehicles (ARCHITECTURE's data flow, steps 5 then 1-2).

    ``action`` (N, 2) in [-1, 1]; ``noise_draw`` (N, 6) and ``gm_draw`` (N, 3) standard normals
    drawn by the caller from each env's ``np_random``; writes ``obs`` (N, 21) and ``rep``
    (N, :data:`N_REPORT`) and updates the state arrays in place.  Vehicles with ``active[i]``
    false are left untouched (the vector env resets them instead of stepping them).
    """
    for i in range(action.shape[0]):  # refuse a non-finite action before anything changes
        if active[i] and not (math.isfinite(action[i, 0]) and math.isfinite(action[i, 1])):
            return False
    # The plant first, for every vehicle (its RK4 reads only its own row), the paper's load two
    # vehicles at a time (rk4_sine1_pair); the results wait in ``xs`` for the checks below.
    n = action.shape[0]
    xs = np.empty((n, 6))
    waiting = -1
    for i in range(n):
        if not active[i]:
            continue
        tu = _clip(action[i, 0], -1.0, 1.0) * act_scale[i, 0]
        tr = _clip(action[i, 1], -1.0, 1.0) * act_scale[i, 1]
        tau[i, 0] = _clip(tu, -act_limit[i, 0], act_limit[i, 0])
        tau[i, 1] = _clip(tr, -act_limit[i, 1], act_limit[i, 1])
        if dk[i] != DK_SINE1:
            _plant_one(i, xs, eta, nu, tau, t, dt, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b, gm_w)
        elif waiting >= 0 and substeps[waiting] == substeps[i]:
            w = waiting
            waiting = -1
            xw, xi = rk4_sine1_pair(
                (eta[w, 0], eta[w, 1], eta[w, 2], nu[w, 0], nu[w, 1], nu[w, 2]),
                (eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2]),
                tau[w, 0], tau[w, 1], tau[i, 0], tau[i, 1], t[w], t[i], dt[w], dt[i], substeps[i], P[w], P[i],
                disturbance_params(w, G, c, amp, omega, phase, gm_T, gm_b, gm_w),
                disturbance_params(i, G, c, amp, omega, phase, gm_T, gm_b, gm_w),
            )  # fmt: skip
            for j in range(6):
                xs[w, j] = xw[j]
                xs[i, j] = xi[j]
        else:
            if waiting >= 0:  # a different number of substeps: the waiting vehicle goes alone
                _plant_one(waiting, xs, eta, nu, tau, t, dt, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T,
                           gm_b, gm_w)  # fmt: skip
            waiting = i
    if waiting >= 0:
        _plant_one(waiting, xs, eta, nu, tau, t, dt, substeps, P, dk, slots, G, c, amp, omega, phase, gm_T, gm_b,
                   gm_w)  # fmt: skip
    for i in range(n):
        if not active[i]:
            continue
        tu = tau[i, 0]
        tr = tau[i, 1]
        x = xs[i]
        fault = 0.0
        for j in range(6):
            if not math.isfinite(x[j]):
                fault = 1.0
        if fault == 0.0:
            for j in range(3):
                if abs(x[3 + j]) > max_speed:
                    fault = 2.0
        if fault == 0.0:  # a faulted vehicle keeps its last finite state
            for j in range(3):
                eta[i, j] = x[j]
                nu[i, j] = x[3 + j]
        if dk[i] == DK_GAUSS_MARKOV or dk[i] == DK_GENERAL or dk[i] == DK_NONE:
            gm_advance(i, dt[i], gm_T, gm_sigma_w, gm_wmax, gm_b, gm_w, gm_hold, gm_elapsed, gm_draw[i])
        else:
            # No Gauss-Markov term (b = w = 0 and σ_w = 0, disturbance_kinds): of gm_advance only
            # the hold clock moves; the rest of it would leave every number as it is.
            gm_elapsed[i] += dt[i]
            if gm_elapsed[i] >= gm_hold[i] - 1e-9:
                gm_elapsed[i] = 0.0
        k[i] += 1
        t[i] = k[i] * dt[i]
        for j in range(3):
            eta_m[i, j] = eta[i, j] + noise_draw[i, j] * noise_std[i, j]
            nu_m[i, j] = nu[i, j] + noise_draw[i, 3 + j] * noise_std[i, 3 + j]
        r = rep[i]
        _report_into(r, obs[i], i, t[i], eta, nu_m[i], eta_m[i], ref_kind, ref_par, ref_ext, bnd)
        for a in range(3):
            r[R_NU + a] = nu[i, a]
        r[R_TAU] = tu
        r[R_TAU + 1] = tr
        ne = 0.0
        for a in range(3):
            ne += min(r[R_NE + a], 10.0) ** 2
        r[R_TRACK] = -weights[0] * ne / 3.0
        r[R_EFFORT] = -weights[1] * 0.5 * (_clip(action[i, 0], -1.0, 1.0) ** 2 + _clip(action[i, 1], -1.0, 1.0) ** 2)
        r[R_VIOLPEN] = -weights[2] * r[R_VIOL]
        r[R_REWARD] = r[R_TRACK] + r[R_EFFORT] + r[R_VIOLPEN]
        r[R_FAULT] = fault
    return True


_S_COLS = 22  # t, eta, nu, eta_m, nu_m, tau, gm_b, gm_w, gm_elapsed
_F_COLS = 51  # dt, P(19), act_scale, act_limit, noise_std(6), ref_par(8), c, gm_T, gm_sigma_w, gm_wmax, gm_hold


@numba.njit(cache=True)
def engine_step_packed(action, S, F, I, W, G, bnd, X, misc, active, obs, rep):  # noqa: E741
    """:func:`engine_step` on the engine's packed arrays (the layout is in ``Engine.__init__``)."""
    return engine_step(
        action, S[:, 0], I[:, 0], S[:, 1:4], S[:, 4:7], S[:, 7:10], S[:, 10:13], S[:, 13:15], F[:, 0], I[:, 1],
        F[:, 1:20], F[:, 20:22], F[:, 22:24], F[:, 24:30], I[:, 3], I[:, 4], G, F[:, 38:41], W[:, :, 0:3],
        W[:, :, 3:6], W[:, :, 6:9], F[:, 41:44], F[:, 44:47], F[:, 47:50], S[:, 15:18], S[:, 18:21], F[:, 50], S[:, 21],
        I[:, 2], F[:, 30:38], X[:, 0:9], bnd, X[:, 9:15], X[:, 15:18], misc[0:3], misc[3], active, obs, rep,
    )  # fmt: skip


@numba.njit(cache=True)
def engine_report(t, eta, nu, eta_m, nu_m, ref_kind, ref_par, ref_ext, bnd, idx, obs, rep):
    """Report and observation of the vehicles ``idx`` at their current time (after a reset)."""
    for i in idx:
        _report_into(rep[i], obs[i], i, t[i], eta, nu_m[i], eta_m[i], ref_kind, ref_par, ref_ext, bnd)
        for j in range(R_TRACK, R_FAULT + 1):
            rep[i, j] = 0.0
        for a in range(3):
            rep[i, R_NU + a] = nu[i, a]
        rep[i, R_TAU] = 0.0
        rep[i, R_TAU + 1] = 0.0


class Engine:
    """State and step of ``N`` vehicles; vehicle ``i`` follows ``scenarios[i]``.

    The engine owns no random generator: callers pass one generator per vehicle (the envs pass
    their ``np_random``), so every random number flows from the env's seed.  Per-vehicle scenario
    data is packed into arrays at reset, so one compiled call steps every vehicle.
    """

    def __init__(self, scenarios: list[Scenario], *, reward: RewardWeights, max_speed: float = 100.0) -> None:
        self.n = n = len(scenarios)
        self.scenarios = list(scenarios)
        self.reward_weights = reward
        self.max_speed = _v.positive("Engine", "max_speed", max_speed)
        # Packed per-vehicle arrays, so one compiled call takes a handful of arguments (numba's
        # dispatch costs ~0.1 µs per argument); the named attributes below are views of them.
        self.S = np.zeros((n, _S_COLS))  # dynamic state
        self.F = np.zeros((n, _F_COLS))  # static per-vehicle parameters
        self.I = np.zeros((n, 5), dtype=np.int64)  # k, substeps, reference kind, disturbance kind, slots
        self.W = np.zeros((n, MAX_SINES, 9))  # amp, omega, phase of the sinusoids
        self.G = np.zeros((n, 3, 3))
        self.bnd = np.zeros((n, 6, 3))
        self.X = np.zeros((n, 18))  # per-step inputs: user reference (9), noise (6), GM draws (3)
        self._bind_views()
        self.dist.gm_T[:] = 1.0
        self.dist.gm_hold[:] = 1.0
        self.substeps[:] = 1
        self.act_limit[:] = np.inf
        self.act_scale[:] = 1.0
        self.noise_on = np.zeros(n, dtype=bool)
        self.misc = np.array([reward.tracking, reward.effort, reward.violation, self.max_speed])
        self.obs = np.zeros((n, OBS_DIM), dtype=np.float32)
        self.rep = np.zeros((n, N_REPORT))
        self._all_active = np.ones(n, dtype=np.bool_)
        self._any_gm = False
        #: Counts the scenario packings (one per vehicle per reset): a caller that packed its own
        #: copy of :attr:`scenarios` knows them unchanged while this stays the same.
        self.scenario_epoch = 0
        for i, s in enumerate(scenarios):
            self._pack(i, s)

    _VIEWS = ("t", "eta", "nu", "eta_m", "nu_m", "tau", "k", "substeps", "ref_kind", "dt", "P", "act_scale",
              "act_limit", "noise_std", "ref_par", "ref_ext", "dist", "dist_kind", "dist_slots")  # fmt: skip

    def _bind_views(self) -> None:
        S, F = self.S, self.F
        self.t = S[:, 0]
        self.eta, self.nu, self.eta_m, self.nu_m = S[:, 1:4], S[:, 4:7], S[:, 7:10], S[:, 10:13]
        self.tau = S[:, 13:15]
        self.k, self.substeps, self.ref_kind = self.I[:, 0], self.I[:, 1], self.I[:, 2]
        self.dist_kind, self.dist_slots = self.I[:, 3], self.I[:, 4]
        self.dt, self.P = F[:, 0], F[:, 1:20]
        self.act_scale, self.act_limit, self.noise_std = F[:, 20:22], F[:, 22:24], F[:, 24:30]
        self.ref_par = F[:, 30:38]
        self.ref_ext = self.X[:, 0:9]
        self.dist = DisturbanceState(
            G=self.G, c=F[:, 38:41], amp=self.W[:, :, 0:3], omega=self.W[:, :, 3:6], phase=self.W[:, :, 6:9],
            gm_T=F[:, 41:44], gm_sigma_w=F[:, 44:47], gm_wmax=F[:, 47:50], gm_b=S[:, 15:18], gm_w=S[:, 18:21],
            gm_hold=F[:, 50], gm_elapsed=S[:, 21],
        )  # fmt: skip

    def __getstate__(self) -> dict:
        # The named attributes are views of the packed arrays: pickle the arrays, rebuild the views.
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        state.setdefault("scenario_epoch", 0)
        self.__dict__.update(state)
        self._bind_views()

    def _pack(self, i: int, s: Scenario) -> None:
        self.scenarios[i] = s
        self.scenario_epoch += 1
        self.dt[i] = s.dt
        self.substeps[i] = s.substeps
        self.P[i] = s.vessel.packed()
        self.act_scale[i] = s.actuator.scale
        self.act_limit[i] = np.inf if s.actuator.limit is None else s.actuator.limit
        self.noise_std[i] = s.noise.eta_std + s.noise.nu_std
        self.noise_on[i] = s.noise.enabled
        self.ref_kind[i] = s.reference.kind
        self.ref_par[i] = s.reference.params() if s.reference.kind >= 0 else 0.0
        self.bnd[i] = s.bounds.params()
        self._any_noise = bool(self.noise_on.any())
        self._any_user = bool((self.ref_kind < 0).any())
        self._draws = self._any_gm or self._any_noise or self._any_user

    def _refresh_flags(self, i: int) -> None:
        # Which specialisation evaluates vehicle i's disturbance, read from its arrays.
        kind, slots = disturbance_kinds(self.dist, slice(i, i + 1))
        self.dist_kind[i], self.dist_slots[i] = kind[0], slots[0]
        # Draw bookkeeping only where a Gauss-Markov term can be present (draws_due then decides).
        self._any_gm = bool(((self.dist_kind == DK_GAUSS_MARKOV) | (self.dist_kind == DK_GENERAL)).any())
        self._draws = self._any_gm or self._any_noise or self._any_user

    # -- reset --------------------------------------------------------------------------------
    def reset_vehicle(self, i: int, scenario: Scenario, rng: np.random.Generator, *, fresh: bool = True) -> None:
        """Put vehicle ``i`` at the start of ``scenario`` and take its first measurement.

        With ``fresh`` (the default) the report arrays are replaced, not written into, so views
        handed out earlier (an env's last ``info``) keep their values; a caller resetting many
        vehicles at once copies once itself and passes ``fresh=False``.
        """
        if fresh:
            self.obs = self.obs.copy()
            self.rep = self.rep.copy()
        self._pack(i, scenario)
        self.t[i] = 0.0
        self.k[i] = 0
        self.eta[i] = scenario.eta0
        self.nu[i] = scenario.nu0
        self.tau[i] = 0.0
        self.X[i] = 0.0  # per-step scratch (draws) carries nothing across a reset
        fill_state(scenario.disturbance, self.dist, i, rng, scenario.vessel, scenario.dt)
        self._refresh_flags(i)
        self.eta_m[i] = self.eta[i]
        self.nu_m[i] = self.nu[i]
        if scenario.noise.enabled:
            draw = rng.normal(0.0, 1.0, 6) * self.noise_std[i]
            self.eta_m[i] += draw[:3]
            self.nu_m[i] += draw[3:]
        self._user_references(np.array([i]), self.t)
        engine_report(self.t, self.eta, self.nu, self.eta_m, self.nu_m, self.ref_kind, self.ref_par, self.ref_ext,
                      self.bnd, np.array([i], dtype=np.int64), self.obs, self.rep)  # fmt: skip

    def _user_references(self, idx: np.ndarray, t: np.ndarray) -> None:
        for i in idx:
            if self.ref_kind[i] < 0:
                r = self.scenarios[i].reference.evaluate(t[i : i + 1])
                self.ref_ext[i] = np.concatenate([r.eta[0], r.deta[0], r.ddeta[0]])

    def controller_input(self) -> ControllerInput:
        """Copies (C-contiguous float64) of the measured ``t, η, ν`` and the applied ``τ``."""
        S = self.S
        if self.n == 1:
            # One vehicle (the single env, once per step): one copy of its row, four views of it,
            # each C-contiguous (a leading axis of length 1 is contiguous whatever its stride).
            m = S[:, :15].copy()
            return ControllerInput(m[:, 0], m[:, 7:10], m[:, 10:13], m[:, 13:15])
        return ControllerInput(S[:, 0].copy(), S[:, 7:10].copy(), S[:, 10:13].copy(), S[:, 13:15].copy())

    # -- step ---------------------------------------------------------------------------------
    def step(
        self, action: np.ndarray, rngs: list[np.random.Generator], active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance the vehicles (all, or those in ``active``) one period with actions ``(N, 2)``
        (float64, C-contiguous; clipped to [-1, 1]; any non-finite action raises
        ``ValueError`` and changes nothing).

        Returns ``(obs, rep)``: float32 observations (N, 21) and the report rows (N, 34) (see
        ``R_*``); both are fresh arrays (inactive rows keep their last values).
        """
        if active is None and not self._draws:
            # The common case (nothing to draw, every vehicle steps): fresh buffers, one call.
            # Without draws the kernel refuses a non-finite action before changing anything.
            act, obs, rep = self._all_active, np.empty_like(self.obs), np.empty_like(self.rep)
        else:
            # Refused before any draw: a refused action leaves every generator as it was.
            mask = slice(None) if active is None else np.asarray(active, dtype=np.bool_)
            if self._draws and not np.isfinite(action[mask]).all():
                raise ValueError(f"action must be finite, got {action!r}")
            act, obs, rep = self.prepare_step(rngs, active)
        if not engine_step_packed(action, self.S, self.F, self.I, self.W, self.G, self.bnd, self.X, self.misc, act,
                                  obs, rep):  # fmt: skip
            raise ValueError(f"action must be finite, got {action!r}")
        self.obs, self.rep = obs, rep
        return obs, rep

    def prepare_step(
        self, rngs: list[np.random.Generator], active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Everything of :meth:`step` before the compiled call: the random draws and user
        references of the coming period, and fresh ``(obs, rep)`` buffers.

        Returns ``(active mask, obs, rep)``.  A caller fusing the compiled step into its own
        kernel (``baselines.closed_loop``) calls this, then ``engine_step_packed`` on the packed
        arrays, then stores ``(obs, rep)`` as :attr:`obs`, :attr:`rep`.
        """
        act = self._all_active if active is None else np.asarray(active, dtype=np.bool_)
        d = self.dist
        # Random numbers in a fixed order per vehicle: the Gauss-Markov forcing (when due), then
        # the measurement noise, each from that vehicle's generator.  The flags skip the
        # bookkeeping entirely when no vehicle needs it (the common, fast case).
        X = self.X
        if self._any_gm:
            X[:, 15:18] = 0.0
            for i in np.flatnonzero(act & d.draws_due(self.dt)):
                X[i, 15:18] = rngs[i].normal(0.0, 1.0, 3)
        if self._any_noise:
            X[:, 9:15] = 0.0
            for i in np.flatnonzero(act & self.noise_on):
                X[i, 9:15] = rngs[i].normal(0.0, 1.0, 6)
        if self._any_user:
            for i in np.flatnonzero(act & (self.ref_kind < 0)):
                self._user_references(np.array([i]), (self.k + 1) * self.dt)
        if active is None:  # every row is written by the kernel
            obs = np.empty_like(self.obs)
            rep = np.empty_like(self.rep)
        else:  # inactive rows keep their last values
            obs = self.obs.copy()
            rep = self.rep.copy()
        return act, obs, rep

    def report(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(obs, rep)`` (as of the last reset or step)."""
        return self.obs, self.rep
