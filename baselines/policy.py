"""The reference-policy layer: SB3's ``predict`` over a controller with internal state.

A controller reads the env through one documented path, :func:`read_env`: the *measured*
``t, η, ν`` and the force and moment applied over the last period
(``usv_gym.core.ControllerInput``), plus each vehicle's scenario (reference, bounds, the model
the controller believes, the actuator scale).  The residual wrapper of ``agents`` uses the same
path.

Sampled-data implementation.  At each sample ``t_k`` the controller (i) advances its own state
(``β``, observer states, NN weights) from ``t_{k-1}`` to ``t_k`` with the plant measurement of
``t_{k-1}`` and the force actually applied over that period held, by ``substeps`` classical RK4
steps (forward Euler is unstable there at coarse periods because of the ``(1 + β²)`` gain of
(39)/(57)); then (ii) computes ``τ`` from the new measurement.  The state is reset whenever a
vehicle's time is 0 or ``episode_start`` says so.  Both steps run in one compiled call for all
vehicles (:func:`baselines.kernels.controller_step`).
"""

from __future__ import annotations

import operator
from typing import Any

import gymnasium as gym
import numpy as np

from baselines import kernels as BK
from usv_gym.core import OBS_DIM, ControllerInput, pairing_for
from usv_gym.env import UnderactuatedUSVEnv
from usv_gym.scenarios import Scenario
from usv_gym.validation import check_episode_start, check_observation
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

__all__ = ["NO_ENV", "read_env", "make_reader", "checked_read", "ReferenceController"]


def _f64(a: np.ndarray) -> np.ndarray:
    """``a`` itself when it is already C-contiguous float64 (the common case), else a copy."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


class _NoEnv:
    """The explicit "no env" of a controller used only as a law, through ``step(ci, scenarios)``."""

    def __repr__(self) -> str:
        return "NO_ENV"

    def __reduce__(self):
        return "NO_ENV"


#: Pass as ``env`` to use a controller only through :meth:`ReferenceController.step` (its
#: ``predict`` then refuses); anything else that is not an env is refused at construction.
NO_ENV = _NoEnv()


class _Reader:
    """``read_env`` for one env, with the kind of env worked out once (picklable)."""

    mode: str  # "none", "one", "many", "sb3" or "gym-vector"
    target: Any  # what is read: the env, its unwrapped env, or a vector env
    n: int  # vehicles
    trusted: bool  # hands out C-contiguous float64 copies already

    def __init__(self, env: Any) -> None:
        if env is NO_ENV:
            self.mode, self.target, self.n, self.trusted = "none", None, 0, True
            return
        direct = getattr(env, "controller_input", None)  # the native vector env and its SB3 adapter
        if hasattr(env, "env_method") and hasattr(env, "get_attr") and direct is None:  # SB3 VecEnv
            self.mode, self.target = "sb3", env
        elif isinstance(env, gym.vector.VectorEnv) and direct is None:  # Gymnasium's Sync/AsyncVectorEnv
            if not (hasattr(env, "call") and hasattr(env, "get_attr")):
                raise ValueError(
                    f"{type(env).__name__} gives no access to its envs (call, get_attr); use the native vector "
                    "env: gym.make_vec('UnderactuatedUSV-v0', num_envs=N, vectorization_mode='vector_entry_point')"
                )
            self.mode, self.target = "gym-vector", env
        elif direct is not None and hasattr(env, "scenarios"):
            self.mode, self.target = "many", env
        else:
            base = getattr(env, "unwrapped", env)
            self.mode = "many" if hasattr(base, "scenarios") else "one"
            self.target = base
        self.n = self._check(env)
        # The project's own envs hand out fresh C-contiguous float64 copies; others are converted.
        own = (UnderactuatedUSVEnv, UnderactuatedUSVVectorEnv)
        self.trusted = self.mode in ("sb3", "gym-vector") or isinstance(self.target, own)

    def _check(self, env: Any) -> int:
        """The number of vehicles of ``env``, or a ``ValueError`` when ``env`` does not speak the
        protocol (checked at construction, so a wrong env never reaches a step)."""
        what = (
            "a controller needs an UnderactuatedUSV-v0 env (possibly wrapped), an SB3 VecEnv or a Gymnasium "
            "Sync/AsyncVectorEnv of them, or the native vector env"
        )
        target = self.target
        try:
            if self.mode in ("sb3", "gym-vector"):
                scenarios = list(target.get_attr("scenario"))
                n = int(target.num_envs)
            elif self.mode == "many":
                scenarios = list(target.scenarios)
                n = len(scenarios)
            else:
                scenarios = [target.scenario]
                n = 1
                if not callable(getattr(target, "controller_input", None)):
                    raise AttributeError("controller_input")
        except (AttributeError, TypeError) as exc:
            raise ValueError(f"{what}; got {_describe(env)} (it has no {exc})") from None
        if len(scenarios) != n or not all(isinstance(s, Scenario) for s in scenarios):
            raise ValueError(f"{what}; got {_describe(env)}, whose scenarios are {scenarios!r:.200}")
        return n

    def __call__(self) -> tuple[ControllerInput, list[Scenario]]:
        env = self.target
        if self.mode == "none":
            raise ValueError("this controller was built with env=NO_ENV: use step(ci, scenarios), not predict()")
        if self.mode == "one":
            ci, scenarios = env.controller_input(), [env.scenario]
        elif self.mode == "many":
            # A copy: the native env's list changes in place when an env resets, and a caller
            # holding the scenarios of the episode that just ended must keep them.
            ci, scenarios = env.controller_input(), list(env.scenarios)
        elif self.mode == "sb3":
            cis = env.env_method("controller_input")
            fields = (np.concatenate([getattr(c, f) for c in cis]) for f in ControllerInput._fields)
            ci, scenarios = ControllerInput(*fields), env.get_attr("scenario")
        else:  # each sub-env answers through Gymnasium's call / get_attr (over pipes when async)
            cis = env.call("controller_input")
            fields = (np.concatenate([getattr(c, f) for c in cis]) for f in ControllerInput._fields)
            ci, scenarios = ControllerInput(*fields), list(env.get_attr("scenario"))
        if not self.trusted:  # another implementation of the protocol: make the arrays kernel-ready
            ci = ControllerInput(*(_f64(a) for a in ci))
        return ci, scenarios


def _describe(env: Any) -> str:
    spec = getattr(env, "spec", None)
    name = getattr(spec, "id", None)
    return f"{type(env).__name__}" + (f" ({name})" if name else "") if env is not None else "None"


def make_reader(env: Any) -> _Reader:
    """A callable returning :func:`read_env`'s answer for ``env`` (set up once, cheap per step)."""
    return _Reader(env)


def checked_read(
    read: _Reader, observation: Any, episode_start: Any
) -> tuple[ControllerInput, list[Scenario], np.ndarray | None]:
    """What every reference policy's ``predict`` does first: check ``observation`` (the env's
    shape, real and finite) and ``episode_start`` against the env behind ``read`` (a
    :func:`make_reader`), before anything is read or advanced, so a refused call changes
    nothing; then read the measurement (``ResetNeeded`` before the env's first reset)."""
    n = read.n
    if read.mode == "none":
        read()  # the clear refusal
    check_observation(observation, n, OBS_DIM)
    start = check_episode_start(episode_start, n)
    ci, scenarios = read()
    return ci, scenarios, start


def read_env(env: Any) -> tuple[ControllerInput, list[Scenario]]:
    """The measured state and scenarios of ``env``: a Gymnasium env (possibly wrapped), an SB3
    ``VecEnv`` of them, Gymnasium's ``SyncVectorEnv``/``AsyncVectorEnv`` of them, or the native
    vector env (anything with ``controller_input()`` and ``scenario`` or ``scenarios``).  This is
    the one path by which controllers see an env."""
    return make_reader(env)()


class ReferenceController:
    """Base of the paper's controllers: packing, the compiled sampled-data step, and ``predict``.

    Subclasses set ``kind`` (0 MBC, 1 ANNC) and fill ``q`` (gains), ``x0`` (initial state),
    ``n1, n2, c1, c2`` (RBF layout; none for MBC) in ``__init__``.

    The compiled step reads the controller's packed arrays (their columns are named in
    :mod:`baselines.kernels`): ``C``, per vehicle from its scenario (reference, bounds are
    ``bnd``, the believed model, the actuator scale), and ``Z``, per vehicle its state (the last
    sample's time, the state, the frozen sample terms).  The named attributes (``state``,
    ``terms``, ``t_prev``, ``M``, ``ref_par``, ``ref_ext``, ``scale``) are views of them.
    """

    kind: int = 0
    name: str = "controller"
    n_terms: int = BK.N_TERMS
    # Set by each controller's __init__: its gains and initial state (the compiled step's q, x0).
    q: np.ndarray
    x0: np.ndarray

    def __init__(self, env: Any, *, substeps: int = 4) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        self.env = env
        self._read = make_reader(env)
        self.substeps = substeps
        self.Z: np.ndarray | None = None  # per vehicle: last sample's time, state, sample terms
        self._scenarios: list[Scenario] | None = None
        self._diag: np.ndarray | None = None
        self.n1 = self.n2 = 0
        self.c1 = np.zeros((0, 1))  # no RBF centres (the compiled step reads n1, n2 off these)
        self.c2 = np.zeros((0, 2))

    def __setstate__(self, state: dict) -> None:
        # A controller pickled before the state was packed into Z held the state, the sample
        # terms and the last sample's times as arrays of their own (now views of Z).
        if "Z" not in state:
            t_prev, x, terms = state.get("t_prev"), state.get("state"), state.get("terms")
            state["Z"] = None if x is None else np.concatenate([np.asarray(t_prev)[:, None], x, terms], axis=1)
        for name in ("state", "terms", "t_prev", "M", "ref_par", "ref_ext", "scale"):
            state.pop(name, None)
        self.__dict__.update(state)

    @property
    def n_state(self) -> int:
        return self.x0.shape[0]

    # -- views of the packed arrays ---------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """(N, n_state) the controller state of each vehicle (``β``, observer states, NN weights);
        (0, n_state) before the first reset."""
        return self._z[:, BK.Z_STATE : BK.Z_STATE + self.n_state]

    @property
    def terms(self) -> np.ndarray:
        """(N, n_terms) the sample terms ``T`` frozen over the period (``baselines.kernels.T_*``)."""
        return self._z[:, BK.Z_STATE + self.n_state :]

    @property
    def t_prev(self) -> np.ndarray:
        """(N,) s, the time of each vehicle's last sample."""
        return self._z[:, BK.Z_T_PREV]

    @property
    def _z(self) -> np.ndarray:
        """``Z``, or no rows before the first reset (so the views above are always arrays)."""
        return self.Z if self.Z is not None else np.zeros((0, BK.Z_STATE + self.n_state + self.n_terms))

    @property
    def M(self) -> np.ndarray:
        """(N, M_COLS) the model rows the controller believes (``baselines.kernels.M_*``)."""
        return self.C[:, BK.C_M : BK.C_M_END]

    @property
    def ref_par(self) -> np.ndarray:
        return self.C[:, BK.C_REF_PAR : BK.C_REF_PAR_END]

    @property
    def ref_ext(self) -> np.ndarray:
        return self.C[:, BK.C_REF_EXT : BK.C_REF_EXT_END]

    @property
    def scale(self) -> np.ndarray:
        return self.C[:, BK.C_SCALE : BK.C_SCALE_END]

    def initial_state(self, n: int) -> np.ndarray:
        return np.tile(self.x0, (n, 1))

    def kernel_args(self) -> tuple:
        """The controller's packed data, in the order :func:`baselines.kernels.controller_step`
        (and the fused :func:`~baselines.kernels.closed_loop_step`) take it:
        ``(mbc, annc, substeps, q, x0, c1, c2, ref_kind, C, bnd, Z)`` (the arrays themselves), where
        ``(mbc, annc)`` is ``(True, None)`` for MBC and ``(None, True)`` for ANNC (types the compiler
        reads: neither controller's kernel holds the other's code).  Valid once scenarios are
        packed (:meth:`pack`) and the state allocated (:meth:`reset`)."""
        mbc, annc = (True, None) if self.kind == 0 else (None, True)
        return (mbc, annc, self.substeps, self.q, self.x0, self.c1, self.c2, self.ref_kind, self.C, self.bnd, self.Z)

    # -- machinery -------------------------------------------------------------------------------
    @property
    def packed_scenarios(self) -> list[Scenario] | None:
        """The list of scenarios last packed (a new list object whenever :meth:`pack` packs)."""
        return self._scenarios

    @property
    def has_user_references(self) -> bool:
        """Whether a packed scenario's reference is a user reference (evaluated in Python)."""
        return self._any_user

    def pack(self, scenarios: list[Scenario]) -> None:
        """Pack ``scenarios`` (one per vehicle) into ``C``, ``ref_kind`` and ``bnd`` for the
        compiled step; nothing to do when they are the very scenarios packed last."""
        prev = self._scenarios
        if prev is not None and len(prev) == len(scenarios) and all(map(operator.is_, prev, scenarios)):
            return
        self._scenarios = list(scenarios)
        n = len(scenarios)
        self.C = np.zeros((n, BK.C_COLS))
        M = self.M
        for i, s in enumerate(scenarios):
            m = s.controller_model
            if m.m23 <= 0:
                raise ValueError(
                    f"{self.name}: the transverse function h_2 of (30) divides by m23; got m23 = {m.m23!r} "
                    "(the believed model needs x_g or Y_rdot giving m23 > 0)"
                )
            M[i, [BK.M_M11, BK.M_M22, BK.M_M23, BK.M_M33, BK.M_MB33]] = (m.m11, m.m22, m.m23, m.m33, m.mbar33)
            M[i, BK.M_P : BK.M_P_END] = m.packed()
        self.scale[:] = [s.actuator.scale for s in scenarios]
        self.ref_kind = np.array([s.reference.kind for s in scenarios], dtype=np.int64)
        self.ref_par[:] = [s.reference.params() if s.reference.kind >= 0 else np.zeros(8) for s in scenarios]
        self.bnd = np.array([s.bounds.params() for s in scenarios])
        self._any_user = bool((self.ref_kind < 0).any())
        self._no_start = np.zeros(n, dtype=np.bool_)

    def user_references(self, t: np.ndarray, scenarios: list[Scenario]) -> None:
        """``η_d, η̇_d, η̈_d`` of the user references at ``t`` (evaluated in Python) into
        ``ref_ext``, where the compiled step reads them."""
        if self._any_user:
            for i in np.flatnonzero(self.ref_kind < 0):
                r = scenarios[i].reference.evaluate(t[i : i + 1])
                self.ref_ext[i] = np.concatenate([r.eta[0], r.deta[0], r.ddeta[0]])

    def reset(self, mask: np.ndarray | None = None, n: int | None = None) -> None:
        """Re-initialise the state of the vehicles in ``mask`` (all when ``None``)."""
        n = n if n is not None else (0 if self.Z is None else self.Z.shape[0])
        if self.Z is None or mask is None or self.Z.shape[0] != n:
            self.Z = np.zeros((n, BK.Z_STATE + self.n_state + self.n_terms))
            self.state[:] = self.initial_state(n)
        else:
            self.state[mask] = self.x0

    def step(
        self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None
    ) -> np.ndarray:
        """Physical ``τ`` (N, 2) for the measurement ``ci`` (advancing the state first).

        Never raises on the numbers and never returns NaN: a vehicle whose controller state
        overflows (``β`` escaping under a hostile scenario) is re-initialised and flagged in
        ``diagnostics["non_finite"]``; a measured error on or past its bound is saturated just
        inside the band and flagged in ``diagnostics["edge_saturated"]``.
        """
        ci = ControllerInput(_f64(ci.t), _f64(ci.eta), _f64(ci.nu), _f64(ci.tau))
        return self.sample(ci, scenarios, episode_start)[0]

    def sample(
        self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` for a measurement ``ci`` of C-contiguous float64 arrays (as the envs'
        ``controller_input()`` hands them out, unchecked): ``(τ, normalised action)``, the
        action (N, 2) float32."""
        self.pack(scenarios)
        n = ci.t.shape[0]
        if self.Z is None or self.Z.shape[0] != n:
            self.reset(n=n)
            start = np.ones(n, dtype=np.bool_)
        elif episode_start is None:
            start = self._no_start  # the kernel also restarts any vehicle whose time is 0
        else:
            start = np.asarray(episode_start, dtype=np.bool_).reshape(n)
        if self._any_user:
            self.user_references(ci.t, scenarios)
        out = np.empty((n, BK.O_COLS))
        action = np.empty((n, 2), dtype=np.float32)
        # Compiled code raises no floating-point warnings; overflow shows up as the flags in ``out``.
        # (numba's Dispatcher declares no parameters of the compiled function; mypy sees too many)
        BK.controller_step(*self.kernel_args(), ci.t, ci.eta, ci.nu, ci.tau, start, out, action, pairing_for(n))  # type: ignore[call-arg]
        self._diag = out
        return out[:, BK.O_TAU : BK.O_TAU_END], action

    def record_output(self, out: np.ndarray) -> None:
        """Keep ``out`` (``O`` of a sample taken outside :meth:`sample`, by the fused loop) as the
        last step's, for :attr:`diagnostics`."""
        self._diag = out

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """Of the last step: ``tau`` (N, 2) as computed, ``beta``, ``beta_dot``, ``edge_saturated``
        (N, 3), ``non_finite`` (state or output overflowed and was reset), ``clipped`` (the action
        box cut ``τ``).  Built on access, so the hot path pays nothing for it."""
        if self._diag is None:
            return {}
        out = self._diag
        return {
            "tau": out[:, BK.O_TAU : BK.O_TAU_END],
            "beta": self.state[:, 0].copy(),
            "beta_dot": out[:, BK.O_BETA_DOT],
            "edge_saturated": self.terms[:, BK.T_SAT : BK.T_SAT_END] > 0.5,
            "non_finite": (out[:, BK.O_STATE_NON_FINITE] > 0) | (out[:, BK.O_TAU_NON_FINITE] > 0),
            "clipped": out[:, BK.O_CLIPPED] > 0,
        }

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's policy interface: the normalised action for the env's current measurement.

        ``observation`` only fixes the batch shape: the controller reads the measured state and
        time through :func:`read_env` (a model-based controller needs ``η`` and ``t``, which the
        observation deliberately omits).  It must still be the env's: ``(21,)`` on a single env,
        ``(N, 21)`` on ``N`` envs, real and finite (``ValueError`` otherwise, before anything
        changes); ``episode_start`` is ``N`` booleans.  Before the env's first reset there is no
        measurement: ``gymnasium.error.ResetNeeded``.
        """
        ci, scenarios, start = checked_read(self._read, observation, episode_start)
        action = self.sample(ci, scenarios, start)[1]
        if np.ndim(observation) == 1:
            return action[0], state
        return action, state
