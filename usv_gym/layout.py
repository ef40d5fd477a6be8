"""The columns of the engine's packed arrays, named once.

The engine keeps each vehicle's data in a few 2-D arrays (one row per vehicle), so one compiled
call steps every vehicle with a handful of arguments (numba's dispatch pays for every argument).
This module is the one place that says which columns hold what; the engine's named attributes
(``Engine.eta_m`` ...), its kernels and every other reader slice the arrays with these names.

Each field is declared in order with its width, and gets the next free columns: a field of
width 1 is one integer, its column (``S[:, S_T]`` is ``(N,)``); a wider field is its first
column and, with ``_END``, one past its last (``S[:, S_ETA_M:S_ETA_M_END]`` is ``(N, 3)``). They
are module-level integers, so numba folds them into the kernels as constants.  (numba's cache
keys a kernel on its own file, not on this one: after a change here, clear the ``__pycache__``
of the kernels that import it.)

``S`` (float64, ``S_COLS``)
    the dynamic state: time, true and measured ``η, ν``, the applied ``τ``, the Gauss-Markov state.
``F`` (float64, ``F_COLS``)
    the static per-vehicle parameters, packed at reset: period, vessel, actuator, noise,
    reference parameters, the disturbance's parameters.
``I`` (int64, ``I_COLS``)
    step count, RK4 substeps, reference kind, disturbance kind and its sinusoid slots.
``W`` (float64, ``(N, MAX_SINES, W_COLS)``)
    the disturbance's sinusoids, slot by slot: amplitude, frequency, phase per axis.
``X`` (float64, ``X_COLS``)
    the inputs of the coming period, set before each step: a user reference's values, the
    measurement noise and Gauss-Markov draws.
``misc`` (float64, ``MISC_COLS``)
    shared by every vehicle: the reward weights and the speed beyond which a vehicle diverged.
``rep`` (float64, ``N_REPORT``)
    the report row of each vehicle after a reset or step (``R_*``).
``obs`` (float32, ``OBS_DIM``)
    the observation (``OBS_*`` name its blocks; ``usv_gym.core.OBS_LAYOUT`` its elements).

The engine's other per-vehicle arrays have no packed columns: ``G`` (N, 3, 3) the disturbance's
gain and ``bnd`` (N, 6, 3) the bounds' parameters.

Examples
--------
>>> from usv_gym import layout as L
>>> L.S_ETA_M, L.S_ETA_M_END, L.S_COLS
(7, 10, 22)
>>> [f for f in L.S_FIELDS if f[0] == "eta_m"]
[('eta_m', 7, 3)]
"""

from __future__ import annotations

from usv_gym.kernels import N_REF_PARAMS
from usv_gym.params import N_PACKED

__all__ = ["Columns"]  # the column names themselves are the module's constants


class Columns:
    """The fields of one packed array, declared in order; each takes the next free columns.

    Parameters
    ----------
    array : the array's name, for messages.

    Examples
    --------
    >>> c = Columns("demo")
    >>> c.col("t"), c.cols("eta", 3), c.col("k"), c.width
    (0, (1, 4), 4, 5)
    >>> c.fields
    (('t', 0, 1), ('eta', 1, 3), ('k', 4, 1))
    """

    def __init__(self, array: str) -> None:
        self.array = array
        self._fields: list[tuple[str, int, int]] = []
        self.width = 0

    def _add(self, name: str, width: int) -> int:
        if any(f[0] == name for f in self._fields):
            raise ValueError(f"{self.array}: field {name!r} declared twice")
        if width < 1:
            raise ValueError(f"{self.array}.{name}: width must be >= 1, got {width!r}")
        start = self.width
        self._fields.append((name, start, width))
        self.width += width
        return start

    def col(self, name: str) -> int:
        """A field of one column: its index."""
        return self._add(name, 1)

    def cols(self, name: str, width: int) -> tuple[int, int]:
        """A field of ``width`` columns: ``(first, one past the last)``."""
        start = self._add(name, width)
        return start, start + width

    @property
    def fields(self) -> tuple[tuple[str, int, int], ...]:
        """``(name, first column, width)`` of every field, in column order."""
        return tuple(self._fields)


# -- S: the dynamic state ---------------------------------------------------------------------------
_S = Columns("S")
S_T = _S.col("t")  # s, k dt
S_ETA, S_ETA_END = _S.cols("eta", 3)  # true η: m, m, rad
S_NU, S_NU_END = _S.cols("nu", 3)  # true ν: m/s, m/s, rad/s
S_ETA_M, S_ETA_M_END = _S.cols("eta_m", 3)  # measured η
S_NU_M, S_NU_M_END = _S.cols("nu_m", 3)  # measured ν
S_TAU, S_TAU_END = _S.cols("tau", 2)  # τ applied over the last period: N, N·m
S_GM_B, S_GM_B_END = _S.cols("gm_b", 3)  # Gauss-Markov state at the start of the period
S_GM_W, S_GM_W_END = _S.cols("gm_w", 3)  # Gauss-Markov forcing held over the period
S_GM_ELAPSED = _S.col("gm_elapsed")  # s since the last forcing draw
S_COLS = _S.width
S_FIELDS = _S.fields

# -- F: the static per-vehicle parameters ----------------------------------------------------------
_F = Columns("F")
F_DT = _F.col("dt")  # s, the control period
F_P, F_P_END = _F.cols("P", N_PACKED)  # the vessel (VesselParams.packed)
F_ACT_SCALE, F_ACT_SCALE_END = _F.cols("act_scale", 2)  # N, N·m per unit action
F_ACT_LIMIT, F_ACT_LIMIT_END = _F.cols("act_limit", 2)  # N, N·m (inf: none)
F_NOISE_STD, F_NOISE_STD_END = _F.cols("noise_std", 6)  # std of the η, ν measurement noise
F_REF_PAR, F_REF_PAR_END = _F.cols("ref_par", N_REF_PARAMS)  # a built-in reference's parameters
F_C, F_C_END = _F.cols("c", 3)  # the disturbance's mean
F_GM_T, F_GM_T_END = _F.cols("gm_T", 3)  # s, Gauss-Markov time constants
F_GM_SIGMA_W, F_GM_SIGMA_W_END = _F.cols("gm_sigma_w", 3)  # std of the held forcing
F_GM_WMAX, F_GM_WMAX_END = _F.cols("gm_wmax", 3)  # bound of the held forcing
F_GM_HOLD = _F.col("gm_hold")  # s, how long a forcing draw is held
F_COLS = _F.width
F_FIELDS = _F.fields

# -- I: the integers --------------------------------------------------------------------------------
_I = Columns("I")
I_K = _I.col("k")  # steps since the reset
I_SUBSTEPS = _I.col("substeps")  # RK4 steps per period
I_REF_KIND = _I.col("ref_kind")  # usv_gym.kernels.REF_* (-1: a user reference, in X)
I_DIST_KIND = _I.col("dist_kind")  # usv_gym.disturbances.DK_*
I_DIST_SLOTS = _I.col("dist_slots")  # sinusoid slots in use
I_COLS = _I.width
I_FIELDS = _I.fields

# -- W: the sinusoids, last axis of (N, MAX_SINES, W_COLS) -----------------------------------------
_W = Columns("W")
W_AMP, W_AMP_END = _W.cols("amp", 3)
W_OMEGA, W_OMEGA_END = _W.cols("omega", 3)  # rad/s
W_PHASE, W_PHASE_END = _W.cols("phase", 3)  # rad
W_COLS = _W.width
W_FIELDS = _W.fields

# -- X: the inputs of the coming period -------------------------------------------------------------
_X = Columns("X")
X_REF_EXT, X_REF_EXT_END = _X.cols("ref_ext", 9)  # a user reference's η_d, η̇_d, η̈_d at the period's end
X_NOISE_DRAW, X_NOISE_DRAW_END = _X.cols("noise_draw", 6)  # standard normals of the measurement
X_GM_DRAW, X_GM_DRAW_END = _X.cols("gm_draw", 3)  # standard normals of the Gauss-Markov forcing
X_COLS = _X.width
X_FIELDS = _X.fields

# -- misc: shared by every vehicle ------------------------------------------------------------------
_MISC = Columns("misc")
MISC_WEIGHTS, MISC_WEIGHTS_END = _MISC.cols("weights", 3)  # RewardWeights: tracking, effort, violation
MISC_MAX_SPEED = _MISC.col("max_speed")
MISC_COLS = _MISC.width
MISC_FIELDS = _MISC.fields

# -- rep: the report row of each vehicle ------------------------------------------------------------
_R = Columns("rep")
R_E, R_E_END = _R.cols("e", 3)  # tracking error η - η_d (true state)
R_MARGIN, R_MARGIN_END = _R.cols("margin", 3)  # distance to the nearer bound over the half band
R_Z, R_Z_END = _R.cols("z", 3)  # transformed error (10), clipped
R_NE, R_NE_END = _R.cols("ne", 3)  # |e| over the bound on its side
R_LOW, R_LOW_END = _R.cols("low", 3)  # e_low(t)
R_UP, R_UP_END = _R.cols("up", 3)  # e_up(t)
R_REF, R_REF_END = _R.cols("ref", 9)  # η_d, η̇_d, η̈_d
R_VIOL = _R.col("viol")
R_COST = _R.col("cost")
R_TRACK = _R.col("track")  # the reward's terms and their sum
R_EFFORT = _R.col("effort")
R_VIOLPEN = _R.col("violpen")
R_REWARD = _R.col("reward")
R_FAULT = _R.col("fault")  # usv_gym.core.FAULTS code
# A copy of the state in the same fresh row, so an env's info can be views of it, never copies.
R_ETA, R_ETA_END = _R.cols("eta", 3)
R_NU, R_NU_END = _R.cols("nu", 3)
R_ETAM, R_ETAM_END = _R.cols("eta_m", 3)
R_NUM, R_NUM_END = _R.cols("nu_m", 3)
R_TAU, R_TAU_END = _R.cols("tau", 2)
R_T = _R.col("t")
N_REPORT = _R.width
R_FIELDS = _R.fields

# -- obs: the observation (its elements are documented in usv_gym.core.OBS_LAYOUT) ------------------
_OBS = Columns("obs")
OBS_NE, OBS_NE_END = _OBS.cols("ne", 3)  # errors over the bound on their side
OBS_Z, OBS_Z_END = _OBS.cols("z", 3)  # transformed errors (10)
OBS_NU, OBS_NU_END = _OBS.cols("nu", 3)  # measured ν
OBS_NU_D, OBS_NU_D_END = _OBS.cols("nu_d", 3)  # reference velocity in the body frame
OBS_LOW, OBS_LOW_END = _OBS.cols("low", 3)
OBS_UP, OBS_UP_END = _OBS.cols("up", 3)
OBS_E_B, OBS_E_B_END = _OBS.cols("e_b", 2)  # position error in the body frame
OBS_E3 = _OBS.col("e3")  # heading error
OBS_DIM = _OBS.width
OBS_FIELDS = _OBS.fields
