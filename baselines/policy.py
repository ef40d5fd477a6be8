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
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from baselines import kernels as BK
from usv_gym.core import OBS_DIM, ControllerInput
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


def make_reader(env: Any) -> Callable[[], tuple[ControllerInput, list[Scenario]]]:
    """A callable returning :func:`read_env`'s answer for ``env`` (set up once, cheap per step)."""
    return _Reader(env)


def checked_read(
    read: Callable[[], tuple[ControllerInput, list[Scenario]]], observation: Any, episode_start: Any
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
    ``n1, n2, c1, c2`` (RBF layout; empty for MBC) in ``__init__``.
    """

    kind: int = 0
    name: str = "controller"
    n_terms: int = BK.N_TERMS

    def __init__(self, env: Any, *, substeps: int = 4) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        self.env = env
        self._read = make_reader(env)
        self.substeps = substeps
        self.state: np.ndarray | None = None
        self.terms: np.ndarray | None = None  # the frozen sample terms T (see baselines.kernels)
        self.t_prev: np.ndarray | None = None
        self._scenarios: list[Scenario] | None = None
        self._diag: tuple | None = None
        self.n1 = self.n2 = 0
        self.c1 = np.zeros((1, 1))
        self.c2 = np.zeros((1, 2))

    @property
    def n_state(self) -> int:
        return self.x0.shape[0]

    def initial_state(self, n: int) -> np.ndarray:
        return np.tile(self.x0, (n, 1))

    # -- machinery -------------------------------------------------------------------------------
    def _pack(self, scenarios: list[Scenario]) -> None:
        prev = self._scenarios
        if prev is not None and len(prev) == len(scenarios) and all(map(operator.is_, prev, scenarios)):
            return
        self._scenarios = list(scenarios)
        n = len(scenarios)
        self.M = np.zeros((n, 24))
        for i, s in enumerate(scenarios):
            m = s.controller_model
            if m.m23 <= 0:
                raise ValueError(
                    f"{self.name}: the transverse function h_2 of (30) divides by m23; got m23 = {m.m23!r} "
                    "(the believed model needs x_g or Y_rdot giving m23 > 0)"
                )
            self.M[i, :5] = (m.m11, m.m22, m.m23, m.m33, m.mbar33)
            self.M[i, 5:] = m.packed()
        # Packed for the compiled step: reference parameters, user-reference values, model, scale.
        self.C = np.zeros((n, 43))
        self.ref_par, self.ref_ext, self.scale = self.C[:, 0:8], self.C[:, 8:17], self.C[:, 41:43]
        self.C[:, 17:41] = self.M
        self.M = self.C[:, 17:41]
        self.scale[:] = [s.actuator.scale for s in scenarios]
        self.ref_kind = np.array([s.reference.kind for s in scenarios], dtype=np.int64)
        self.ref_par[:] = [s.reference.params() if s.reference.kind >= 0 else np.zeros(8) for s in scenarios]
        self.bnd = np.array([s.bounds.params() for s in scenarios])
        self._any_user = bool((self.ref_kind < 0).any())
        self._no_start = np.zeros(n, dtype=np.bool_)

    def _user_references(self, t: np.ndarray, scenarios: list[Scenario]) -> None:
        """``η_d, η̇_d, η̈_d`` of the user references at ``t`` (evaluated in Python)."""
        if self._any_user:
            for i in np.flatnonzero(self.ref_kind < 0):
                r = scenarios[i].reference.evaluate(t[i : i + 1])
                self.ref_ext[i] = np.concatenate([r.eta[0], r.deta[0], r.ddeta[0]])

    def reset(self, mask: np.ndarray | None = None, n: int | None = None) -> None:
        """Re-initialise the state of the vehicles in ``mask`` (all when ``None``)."""
        n = n if n is not None else (0 if self.state is None else self.state.shape[0])
        if self.state is None or mask is None or self.state.shape[0] != n:
            self.state = self.initial_state(n)
            self.terms = np.zeros((n, self.n_terms))
            self.t_prev = np.zeros(n)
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
        return self._step(ci, scenarios, episode_start)[0]

    def _step(self, ci: ControllerInput, scenarios: list[Scenario], episode_start) -> tuple[np.ndarray, np.ndarray]:
        # ``ci`` holds C-contiguous float64 arrays (the envs' controller_input() gives copies).
        self._pack(scenarios)
        n = ci.t.shape[0]
        if self.state is None or self.state.shape[0] != n:
            self.reset(n=n)
            start = np.ones(n, dtype=np.bool_)
        elif episode_start is None:
            start = self._no_start  # the kernel also restarts any vehicle whose time is 0
        else:
            start = np.asarray(episode_start, dtype=np.bool_).reshape(n)
        if self._any_user:
            self._user_references(ci.t, scenarios)
        out = np.empty((n, 6))
        action = np.empty((n, 2), dtype=np.float32)
        # Compiled code raises no floating-point warnings; overflow shows up as the flags in ``out``.
        BK.controller_step_packed(
            self.kind, ci.t, ci.eta, ci.nu, ci.tau, self.ref_kind, self.C, self.bnd,
            self.q, self.n1, self.n2, self.c1, self.c2, self.state, self.x0, self.terms, self.t_prev, start,
            self.substeps, out, action,
        )  # fmt: skip
        self._diag = out
        return out[:, 0:2], action

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """Of the last step: ``tau`` (N, 2) as computed, ``beta``, ``beta_dot``, ``edge_saturated``
        (N, 3), ``non_finite`` (state or output overflowed and was reset), ``clipped`` (the action
        box cut ``τ``).  Built on access, so the hot path pays nothing for it."""
        if self._diag is None:
            return {}
        out = self._diag
        return {
            "tau": out[:, 0:2],
            "beta": self.state[:, 0].copy(),
            "beta_dot": out[:, 2],
            "edge_saturated": self.terms[:, BK.T_SAT : BK.T_SAT + 3] > 0.5,
            "non_finite": (out[:, 3] > 0) | (out[:, 4] > 0),
            "clipped": out[:, 5] > 0,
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
        action = self._step(ci, scenarios, start)[1]
        if np.ndim(observation) == 1:
            return action[0], state
        return action, state
