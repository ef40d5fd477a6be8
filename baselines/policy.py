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
vehicle's time is 0 or ``episode_start`` says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from usv_gym.core import ControllerInput, time_functions
from usv_gym.params import BatchParams
from usv_gym.scenarios import Scenario

__all__ = ["read_env", "Sample", "ReferenceController"]


def read_env(env: Any) -> tuple[ControllerInput, list[Scenario]]:
    """The measured state and scenarios of ``env``: a Gymnasium env (possibly wrapped), an SB3
    ``VecEnv`` of them, or any object with ``controller_input()`` and ``scenarios``/``scenario``."""
    if hasattr(env, "env_method") and hasattr(env, "get_attr"):  # SB3 VecEnv
        cis = env.env_method("controller_input")
        scenarios = env.get_attr("scenario")
        return ControllerInput(*(np.concatenate([getattr(c, f) for c in cis]) for f in ControllerInput._fields)), scenarios
    base = getattr(env, "unwrapped", env)
    ci = base.controller_input()
    scenarios = list(getattr(base, "scenarios", None) or [base.scenario])
    return ci, scenarios


@dataclass
class Sample:
    """What is frozen over one control period: the measurement and every state-free term."""

    t: np.ndarray
    terms: dict[str, np.ndarray]


class ReferenceController:
    """Base of the paper's controllers: sampling, RK4 state advance, and ``predict``.

    Subclasses define ``n_state``, :meth:`initial_state`, :meth:`sample_terms`, :meth:`control`
    and :meth:`derivative`.  ``env`` is what :func:`read_env` reads.
    """

    n_state: int = 0
    name: str = "controller"

    def __init__(self, env: Any, *, substeps: int = 4) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
        self.env = env
        self.substeps = substeps
        self.state: np.ndarray | None = None
        self._sample: Sample | None = None
        self._scenarios: list[Scenario] | None = None
        self.model: BatchParams | None = None
        self.diagnostics: dict[str, np.ndarray] = {}

    # -- subclass interface ----------------------------------------------------------------------
    def initial_state(self, n: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def sample_terms(self, ci: ControllerInput, scenarios: list[Scenario]) -> dict[str, np.ndarray]:
        raise NotImplementedError  # pragma: no cover

    def control(self, x: np.ndarray, terms: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """``(τ (N, 2), β̇ (N,))`` from controller state ``x`` and the sample's terms."""
        raise NotImplementedError  # pragma: no cover

    def derivative(self, x: np.ndarray, terms: dict[str, np.ndarray], tau: np.ndarray) -> np.ndarray:
        """``ẋ`` with the applied ``τ`` held."""
        raise NotImplementedError  # pragma: no cover

    # -- machinery -------------------------------------------------------------------------------
    def _check_scenarios(self, scenarios: list[Scenario]) -> None:
        if self._scenarios is None or len(scenarios) != len(self._scenarios) or any(
            a is not b for a, b in zip(scenarios, self._scenarios)
        ):
            self._scenarios = list(scenarios)
            models = [s.controller_model for s in scenarios]
            for m in models:
                if m.m23 <= 0:
                    raise ValueError(
                        f"{self.name}: the transverse function h_2 of (30) divides by m23; got m23 = {m.m23!r} "
                        "(the believed model needs x_g or Y_rdot giving m23 > 0)"
                    )
            self.model = BatchParams(models)
            self.scale = np.array([s.actuator.scale for s in scenarios])

    def time_functions(self, ci: ControllerInput, scenarios: list[Scenario]):
        return time_functions(scenarios, ci.t)

    def reset(self, mask: np.ndarray | None = None, n: int | None = None) -> None:
        """Re-initialise the state of the vehicles in ``mask`` (all when ``None``)."""
        n = n if n is not None else (0 if self.state is None else self.state.shape[0])
        x0 = self.initial_state(n)
        if self.state is None or mask is None or self.state.shape[0] != n:
            self.state = x0
        else:
            self.state[mask] = x0[mask]

    def _advance(self, x: np.ndarray, sample: Sample, tau: np.ndarray, h: np.ndarray) -> np.ndarray:
        dt = (h / self.substeps)[:, None]
        f = self.derivative
        terms = sample.terms
        for _ in range(self.substeps):
            k1 = f(x, terms, tau)
            k2 = f(x + 0.5 * dt * k1, terms, tau)
            k3 = f(x + 0.5 * dt * k2, terms, tau)
            k4 = f(x + dt * k3, terms, tau)
            x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def step(self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None) -> np.ndarray:
        """Physical ``τ`` (N, 2) for the measurement ``ci`` (advancing the state first).

        Never raises on the numbers and never returns NaN: a vehicle whose controller state
        overflows (``β`` escaping under a hostile scenario) is re-initialised and flagged in
        ``diagnostics["non_finite"]``; a measured error on or past its bound is saturated just
        inside the band and flagged in ``diagnostics["edge_saturated"]``.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._step(ci, scenarios, episode_start)

    def _step(self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None) -> np.ndarray:
        self._check_scenarios(scenarios)
        n = ci.t.shape[0]
        start = ci.t <= 0.0
        if episode_start is not None:
            start = start | np.asarray(episode_start, dtype=bool).reshape(n)
        if self.state is None or self.state.shape[0] != n or self._sample is None:
            self.reset(n=n)
            start = np.ones(n, dtype=bool)
        elif np.any(start):
            self.reset(start, n=n)
        if self._sample is not None and self._sample.t.shape[0] == n:
            h = np.where(start, 0.0, ci.t - self._sample.t)
            move = h > 0
            if np.any(move):
                x_new = self._advance(self.state, self._sample, ci.tau, np.where(move, h, 0.0))
                self.state = np.where(move[:, None], x_new, self.state)
        bad = ~np.all(np.isfinite(self.state), axis=1)
        if np.any(bad):  # never propagate NaN: restart the faulty vehicles' controller state
            self.reset(bad, n=n)
        terms = self.sample_terms(ci, scenarios)
        self._sample = Sample(ci.t.copy(), terms)
        tau, beta_dot = self.control(self.state, terms)
        finite = np.all(np.isfinite(tau), axis=1)
        tau = np.where(finite[:, None], tau, 0.0)
        self.diagnostics = {
            "tau": tau.copy(),
            "beta": self.state[:, 0].copy(),
            "beta_dot": beta_dot,
            "edge_saturated": terms["saturated"].copy(),
            "non_finite": ~finite | bad,
        }
        return tau

    def normalised(self, tau: np.ndarray) -> np.ndarray:
        """``τ / scale`` clipped to the action box, float32."""
        a = tau / self.scale
        self.diagnostics["clipped"] = np.any(np.abs(a) > 1.0, axis=1)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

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
        observation deliberately omits).
        """
        obs = np.asarray(observation)
        ci, scenarios = read_env(self.env)
        action = self.normalised(self.step(ci, scenarios, episode_start))
        if obs.ndim == 1:
            return action[0], state
        return action, state

    def __getstate__(self):
        return self.__dict__.copy()
