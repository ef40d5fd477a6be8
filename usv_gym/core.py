"""The batched engine: ``N`` vehicles stepped together; the single env is ``N = 1`` of it.

Everything here is plain arrays; Gymnasium lives one layer up (:mod:`usv_gym.env`).  One step
follows ARCHITECTURE's data flow: saturate ``τ``, integrate the plant over the control period
(RK4, disturbance inside every stage), advance the disturbance state, measure, then evaluate the
reference and bounds at the new time and report the constraint check and the reward terms.

How it is built: each vehicle's scenario data is packed into a few arrays at reset (``S`` the
state, ``F`` the float parameters, ``I`` the integer ones, ``W`` the wave slots, ``X`` the
reference and bounds, ...), their columns named once in :mod:`usv_gym.layout`; the named
attributes (``eta``, ``nu``, ``t``, ...) are views of them, and :meth:`Engine.kernel_args`
hands the arrays to the compiled step (:func:`engine_step`), which binds the fields by name.
The engine owns no random generator: the caller draws the numbers from each env's
``np_random`` and passes them in.  The step runs in two passes over the vehicles: first the
plant of every stepping vehicle (each RK4 reads only its own row), then the checks, the
Gauss-Markov update, the measurement, the report and the reward.  Vehicles under the paper's
load are integrated two at a time, stage by stage (:func:`usv_gym.dynamics.rk4_sine1_pair`): one
RK4 stage is a chain of dependent operations around library calls (sine and cosine of the
heading) that the compiler keeps in program order, so the two vehicles' calls are written side
by side and the processor overlaps the two chains, with every number the same as one vehicle at
a time (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from usv_gym import _validate as _v
from usv_gym import kernels as K
from usv_gym import layout as L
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
from usv_gym.layout import (  # the report's columns, importable from here as before
    N_REPORT,
    OBS_DIM,
    R_COST,
    R_E,
    R_EFFORT,
    R_ETA,
    R_ETAM,
    R_FAULT,
    R_LOW,
    R_MARGIN,
    R_NE,
    R_NU,
    R_NUM,
    R_REF,
    R_REWARD,
    R_T,
    R_TAU,
    R_TRACK,
    R_UP,
    R_VIOL,
    R_VIOLPEN,
    R_Z,
)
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
# OBS_DIM and the blocks' columns (OBS_*) are in usv_gym.layout; a test ties them to these rows.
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


# The report row's columns (R_*, N_REPORT) are named in usv_gym.layout and importable from here.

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
        obs[L.OBS_NE + a] = _oclip(n, -10.0, 10.0)
        if exact:
            z = z_true[a]
        elif -low[a] < e < up[a]:
            z = 0.5 * math.log((low[a] + e) * up[a] / (low[a] * (up[a] - e)))
        else:
            z = Z_CLIP if e >= up[a] else -Z_CLIP
        obs[L.OBS_Z + a] = _oclip(z, -Z_CLIP, Z_CLIP)
        obs[L.OBS_NU + a] = _oclip(nu_m[a], -OBS_CLIP, OBS_CLIP)
        obs[L.OBS_LOW + a] = _oclip(low[a], -OBS_CLIP, OBS_CLIP)
        obs[L.OBS_UP + a] = _oclip(up[a], -OBS_CLIP, OBS_CLIP)
    e0 = eta_m[0] - ref[0]
    e1 = eta_m[1] - ref[1]
    obs[L.OBS_NU_D] = _oclip(c * ref[3] + s * ref[4], -OBS_CLIP, OBS_CLIP)
    obs[L.OBS_NU_D + 1] = _oclip(-s * ref[3] + c * ref[4], -OBS_CLIP, OBS_CLIP)
    obs[L.OBS_NU_D + 2] = _oclip(ref[5], -OBS_CLIP, OBS_CLIP)
    obs[L.OBS_E_B] = _oclip(c * e0 + s * e1, -OBS_CLIP, OBS_CLIP)
    obs[L.OBS_E_B + 1] = _oclip(-s * e0 + c * e1, -OBS_CLIP, OBS_CLIP)
    obs[L.OBS_E3] = _oclip(eta_m[2] - ref[2], -OBS_CLIP, OBS_CLIP)


@numba.njit(cache=True)
def _report_into(rep, obs, i, S, F, I, X, bnd):
    """Vehicle ``i``'s reference, bounds, constraint check (true state) and observation
    (measured) at its time, into its report row ``rep`` and observation ``obs``."""
    t = S[i, L.S_T]
    eta = S[i, L.S_ETA : L.S_ETA_END]
    eta_m = S[i, L.S_ETA_M : L.S_ETA_M_END]
    nu_m = S[i, L.S_NU_M : L.S_NU_M_END]
    ref = rep[R_REF : L.R_REF_END]
    if I[i, L.I_REF_KIND] >= 0:
        K.ref_eval(I[i, L.I_REF_KIND], F[i, L.F_REF_PAR : L.F_REF_PAR_END], t, ref)
    else:  # a user reference, evaluated in Python before the step
        for j in range(L.X_REF_EXT_END - L.X_REF_EXT):
            ref[j] = X[i, L.X_REF_EXT + j]
    lows = rep[R_LOW : L.R_LOW_END]
    ups = rep[R_UP : L.R_UP_END]
    K.bound_low_up(bnd[i], t, lows, ups)
    viol = 0.0
    for a in range(3):
        low = lows[a]
        up = ups[a]
        e = eta[a] - ref[a]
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
        rep[R_ETA + a] = eta[a]
        rep[R_ETAM + a] = eta_m[a]
        rep[R_NUM + a] = nu_m[a]
    rep[R_T] = t
    exact = eta_m[0] == eta[0] and eta_m[1] == eta[1] and eta_m[2] == eta[2]
    _observe_into(obs, eta_m, nu_m, ref, lows, ups, rep[R_Z : L.R_Z_END], exact)


@numba.njit(cache=True, inline="always")
def _disturbance_params(i, S, F, W, G):
    """:func:`~usv_gym.disturbances.disturbance_params` of vehicle ``i`` from the packed arrays."""
    return disturbance_params(
        i,
        G,
        F[:, L.F_C : L.F_C_END],
        W[:, :, L.W_AMP : L.W_AMP_END],
        W[:, :, L.W_OMEGA : L.W_OMEGA_END],
        W[:, :, L.W_PHASE : L.W_PHASE_END],
        F[:, L.F_GM_T : L.F_GM_T_END],
        S[:, L.S_GM_B : L.S_GM_B_END],
        S[:, L.S_GM_W : L.S_GM_W_END],
    )


@numba.njit(cache=True)
def _plant_one(i, xs, S, F, I, W, G):
    """Vehicle ``i``'s state after the period (:func:`usv_gym.dynamics.rk4_vehicle`) into ``xs[i]``."""
    dk = I[i, L.I_DIST_KIND]
    dp = _disturbance_params(i, S, F, W, G)
    wv = wave_params(
        dk, i, W[:, :, L.W_AMP : L.W_AMP_END], W[:, :, L.W_OMEGA : L.W_OMEGA_END], W[:, :, L.W_PHASE : L.W_PHASE_END]
    )
    x = rk4_vehicle(
        (S[i, L.S_ETA], S[i, L.S_ETA + 1], S[i, L.S_ETA + 2], S[i, L.S_NU], S[i, L.S_NU + 1], S[i, L.S_NU + 2]),
        (S[i, L.S_TAU], S[i, L.S_TAU + 1]),
        S[i, L.S_T],
        F[i, L.F_DT],
        I[i, L.I_SUBSTEPS],
        F[i, L.F_P : L.F_P_END],
        dk,
        I[i, L.I_DIST_SLOTS],
        dp,
        wv,
    )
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
def engine_step(action, S, F, I, W, G, bnd, X, misc, active, obs, rep, pairing=None):
    """One control period for ``N`` vehicles (ARCHITECTURE's data flow, steps 5 then 1-2).

    Parameters
    ----------
    action : (N, 2) float64, in [-1, 1] (clipped).
    S, F, I, W, G, bnd, X, misc : the engine's packed arrays (:meth:`Engine.kernel_args`; their
        columns are named in :mod:`usv_gym.layout`).  ``X`` holds the period's standard normals
        (noise, Gauss-Markov), drawn by the caller from each env's ``np_random``, and a user
        reference's values at the period's end.
    active : (N,) bool; vehicles with ``active[i]`` false are left untouched (the vector env
        resets them instead of stepping them).
    obs, rep : (N, OBS_DIM) float32 and (N, :data:`N_REPORT`) float64, written for the active
        vehicles.
    pairing : None (the default) integrates every vehicle alone; True integrates the paper's
        load two vehicles at a time (:func:`~usv_gym.dynamics.rk4_sine1_pair`, faster for many
        vehicles).  The numbers are the same.  The test is on the argument's type, which numba
        settles before compiling, so a process that never pairs (the single env) never compiles
        the paired integrator.

    Returns
    -------
    False, having changed nothing, if an active vehicle's action is not finite; else True, with
    the state columns of ``S`` and ``I`` advanced in place.
    """
    # The fields the step reads and writes, as views of the packed arrays.
    t = S[:, L.S_T]
    eta = S[:, L.S_ETA : L.S_ETA_END]
    nu = S[:, L.S_NU : L.S_NU_END]
    eta_m = S[:, L.S_ETA_M : L.S_ETA_M_END]
    nu_m = S[:, L.S_NU_M : L.S_NU_M_END]
    tau = S[:, L.S_TAU : L.S_TAU_END]
    gm_b = S[:, L.S_GM_B : L.S_GM_B_END]
    gm_w = S[:, L.S_GM_W : L.S_GM_W_END]
    gm_elapsed = S[:, L.S_GM_ELAPSED]
    dt = F[:, L.F_DT]
    P = F[:, L.F_P : L.F_P_END]
    act_scale = F[:, L.F_ACT_SCALE : L.F_ACT_SCALE_END]
    act_limit = F[:, L.F_ACT_LIMIT : L.F_ACT_LIMIT_END]
    noise_std = F[:, L.F_NOISE_STD : L.F_NOISE_STD_END]
    gm_T = F[:, L.F_GM_T : L.F_GM_T_END]
    gm_sigma_w = F[:, L.F_GM_SIGMA_W : L.F_GM_SIGMA_W_END]
    gm_wmax = F[:, L.F_GM_WMAX : L.F_GM_WMAX_END]
    gm_hold = F[:, L.F_GM_HOLD]
    k = I[:, L.I_K]
    substeps = I[:, L.I_SUBSTEPS]
    dk = I[:, L.I_DIST_KIND]
    noise_draw = X[:, L.X_NOISE_DRAW : L.X_NOISE_DRAW_END]
    gm_draw = X[:, L.X_GM_DRAW : L.X_GM_DRAW_END]
    weights = misc[L.MISC_WEIGHTS : L.MISC_WEIGHTS_END]
    max_speed = misc[L.MISC_MAX_SPEED]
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
        if pairing is None:  # a test of the argument's type: with None, numba prunes the rest before compiling
            _plant_one(i, xs, S, F, I, W, G)
        elif dk[i] != DK_SINE1:
            _plant_one(i, xs, S, F, I, W, G)
        elif waiting >= 0 and substeps[waiting] == substeps[i]:
            w = waiting
            waiting = -1
            xw, xi = rk4_sine1_pair(
                (eta[w, 0], eta[w, 1], eta[w, 2], nu[w, 0], nu[w, 1], nu[w, 2]),
                (eta[i, 0], eta[i, 1], eta[i, 2], nu[i, 0], nu[i, 1], nu[i, 2]),
                (tau[w, 0], tau[w, 1]), (tau[i, 0], tau[i, 1]), t[w], t[i], dt[w], dt[i], substeps[i], P[w], P[i],
                _disturbance_params(w, S, F, W, G), _disturbance_params(i, S, F, W, G),
            )  # fmt: skip
            for j in range(6):
                xs[w, j] = xw[j]
                xs[i, j] = xi[j]
        else:
            if waiting >= 0:  # a different number of substeps: the waiting vehicle goes alone
                _plant_one(waiting, xs, S, F, I, W, G)
            waiting = i
    if waiting >= 0:
        _plant_one(waiting, xs, S, F, I, W, G)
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
        _report_into(r, obs[i], i, S, F, I, X, bnd)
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


#: The name the fused loop called the packed step by before :func:`engine_step` took the packed
#: arrays itself.
engine_step_packed = engine_step


@numba.njit(cache=True)
def engine_report(S, F, I, X, bnd, idx, obs, rep):
    """Report and observation of the vehicles ``idx`` at their current time (after a reset)."""
    for i in idx:
        _report_into(rep[i], obs[i], i, S, F, I, X, bnd)
        for j in range(R_TRACK, R_FAULT + 1):
            rep[i, j] = 0.0
        for a in range(3):
            rep[i, R_NU + a] = S[i, L.S_NU + a]
        rep[i, R_TAU] = 0.0
        rep[i, R_TAU + 1] = 0.0


def pairing_for(n: int) -> bool | None:
    """:func:`engine_step`'s (and the controllers' step's) ``pairing`` for ``n`` vehicles: None for
    one, which has no partner, so the single env never compiles the paired integrators."""
    return True if n > 1 else None


# What a controller reads of S (t, η_m, ν_m, τ) lies in its first _MEASURED_COLS columns.
_MEASURED_COLS = max(L.S_T + 1, L.S_ETA_M_END, L.S_NU_M_END, L.S_TAU_END)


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
        # Their columns are named in usv_gym.layout.
        self.S = np.zeros((n, L.S_COLS))  # dynamic state
        self.F = np.zeros((n, L.F_COLS))  # static per-vehicle parameters
        self.I = np.zeros((n, L.I_COLS), dtype=np.int64)
        self.W = np.zeros((n, MAX_SINES, L.W_COLS))  # the sinusoids
        self.G = np.zeros((n, 3, 3))
        self.bnd = np.zeros((n, 6, 3))
        self.X = np.zeros((n, L.X_COLS))  # the coming period's inputs
        self._bind_views()
        self.dist.gm_T[:] = 1.0
        self.dist.gm_hold[:] = 1.0
        self.substeps[:] = 1
        self.act_limit[:] = np.inf
        self.act_scale[:] = 1.0
        self.noise_on = np.zeros(n, dtype=bool)
        self.misc = np.zeros(L.MISC_COLS)
        self.misc[L.MISC_WEIGHTS : L.MISC_WEIGHTS_END] = reward.tracking, reward.effort, reward.violation
        self.misc[L.MISC_MAX_SPEED] = self.max_speed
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
        S, F, I, W, X = self.S, self.F, self.I, self.W, self.X
        self.t = S[:, L.S_T]
        self.eta = S[:, L.S_ETA : L.S_ETA_END]
        self.nu = S[:, L.S_NU : L.S_NU_END]
        self.eta_m = S[:, L.S_ETA_M : L.S_ETA_M_END]
        self.nu_m = S[:, L.S_NU_M : L.S_NU_M_END]
        self.tau = S[:, L.S_TAU : L.S_TAU_END]
        self.k = I[:, L.I_K]
        self.substeps = I[:, L.I_SUBSTEPS]
        self.ref_kind = I[:, L.I_REF_KIND]
        self.dist_kind = I[:, L.I_DIST_KIND]
        self.dist_slots = I[:, L.I_DIST_SLOTS]
        self.dt = F[:, L.F_DT]
        self.P = F[:, L.F_P : L.F_P_END]
        self.act_scale = F[:, L.F_ACT_SCALE : L.F_ACT_SCALE_END]
        self.act_limit = F[:, L.F_ACT_LIMIT : L.F_ACT_LIMIT_END]
        self.noise_std = F[:, L.F_NOISE_STD : L.F_NOISE_STD_END]
        self.ref_par = F[:, L.F_REF_PAR : L.F_REF_PAR_END]
        self.ref_ext = X[:, L.X_REF_EXT : L.X_REF_EXT_END]
        self.dist = DisturbanceState(
            G=self.G, c=F[:, L.F_C : L.F_C_END], amp=W[:, :, L.W_AMP : L.W_AMP_END],
            omega=W[:, :, L.W_OMEGA : L.W_OMEGA_END], phase=W[:, :, L.W_PHASE : L.W_PHASE_END],
            gm_T=F[:, L.F_GM_T : L.F_GM_T_END], gm_sigma_w=F[:, L.F_GM_SIGMA_W : L.F_GM_SIGMA_W_END],
            gm_wmax=F[:, L.F_GM_WMAX : L.F_GM_WMAX_END], gm_b=S[:, L.S_GM_B : L.S_GM_B_END],
            gm_w=S[:, L.S_GM_W : L.S_GM_W_END], gm_hold=F[:, L.F_GM_HOLD], gm_elapsed=S[:, L.S_GM_ELAPSED],
        )  # fmt: skip

    @property
    def pairing(self) -> bool | None:
        """:func:`pairing_for` this engine's number of vehicles."""
        return pairing_for(self.n)

    def kernel_args(self) -> tuple[np.ndarray, ...]:
        """The packed arrays, in the order the compiled step takes them after the action:
        ``(S, F, I, W, G, bnd, X, misc)`` (the arrays themselves; their columns are named in
        :mod:`usv_gym.layout`).

        A caller fusing the step into its own kernel (``baselines.closed_loop``) passes these to
        :func:`engine_step` with the buffers of :meth:`prepare_step`.
        """
        return self.S, self.F, self.I, self.W, self.G, self.bnd, self.X, self.misc

    def times_after_step(self, active: np.ndarray | None = None) -> np.ndarray:
        """Each vehicle's time after the coming step: ``(k + 1) dt`` for the vehicles that step
        (all, or those in ``active``), its current time for the others."""
        if active is None:
            return (self.k + 1) * self.dt
        return np.where(active, (self.k + 1) * self.dt, self.t)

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
        engine_report(self.S, self.F, self.I, self.X, self.bnd, np.array([i], dtype=np.int64), self.obs, self.rep)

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
            m = S[:, :_MEASURED_COLS].copy()
            return ControllerInput(
                m[:, L.S_T], m[:, L.S_ETA_M : L.S_ETA_M_END], m[:, L.S_NU_M : L.S_NU_M_END], m[:, L.S_TAU : L.S_TAU_END]
            )
        return ControllerInput(
            S[:, L.S_T].copy(),
            S[:, L.S_ETA_M : L.S_ETA_M_END].copy(),
            S[:, L.S_NU_M : L.S_NU_M_END].copy(),
            S[:, L.S_TAU : L.S_TAU_END].copy(),
        )

    # -- step ---------------------------------------------------------------------------------
    def step(
        self, action: np.ndarray, rngs: list[np.random.Generator], active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance the vehicles (all, or those in ``active``) one period with actions ``(N, 2)``
        (float64, C-contiguous; clipped to [-1, 1]; any non-finite action raises
        ``ValueError`` and changes nothing).

        Returns ``(obs, rep)``: float32 observations (N, OBS_DIM) and the report rows
        (N, N_REPORT) (see ``R_*`` in :mod:`usv_gym.layout`); both are fresh arrays (inactive rows
        keep their last values).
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
        # (numba's Dispatcher declares no parameters of the compiled function; mypy sees too many)
        if not engine_step(action, *self.kernel_args(), act, obs, rep, self.pairing):  # type: ignore[call-arg]
            raise ValueError(f"action must be finite, got {action!r}")
        self.obs, self.rep = obs, rep
        return obs, rep

    def prepare_step(
        self, rngs: list[np.random.Generator], active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Everything of :meth:`step` before the compiled call: the random draws and user
        references of the coming period, and fresh ``(obs, rep)`` buffers.

        Returns ``(active mask, obs, rep)``.  A caller fusing the compiled step into its own
        kernel (``baselines.closed_loop``) calls this, then :func:`engine_step` on
        :meth:`kernel_args`, then stores ``(obs, rep)`` as :attr:`obs`, :attr:`rep`.
        """
        act = self._all_active if active is None else np.asarray(active, dtype=np.bool_)
        d = self.dist
        # Random numbers in a fixed order per vehicle: the Gauss-Markov forcing (when due), then
        # the measurement noise, each from that vehicle's generator.  The flags skip the
        # bookkeeping entirely when no vehicle needs it (the common, fast case).
        gm_draw = self.X[:, L.X_GM_DRAW : L.X_GM_DRAW_END]
        noise_draw = self.X[:, L.X_NOISE_DRAW : L.X_NOISE_DRAW_END]
        if self._any_gm:
            gm_draw[:] = 0.0
            for i in np.flatnonzero(act & d.draws_due(self.dt)):
                gm_draw[i] = rngs[i].normal(0.0, 1.0, 3)
        if self._any_noise:
            noise_draw[:] = 0.0
            for i in np.flatnonzero(act & self.noise_on):
                noise_draw[i] = rngs[i].normal(0.0, 1.0, 6)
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
