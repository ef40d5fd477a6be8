"""Any policy's actions through the predictive safety filter, as a VecEnv wrapper.

:class:`FilteredVecEnv` sits directly on a ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs: the
actions given to ``step`` are the proposal, and :class:`baselines.mpc.SafetyFilter` changes them
only where the bounds need it before the bare envs apply them.  Because it wraps the bare envs,
everything above it is unchanged: a residual agent's wrapper, its observation normalisation, a
recurrent policy's state; what it proposes is the action its own stack computes for the bare env.

Per episode it counts the MPC periods filtered, those where the filter changed the input beyond
its tolerance (an intervention) and the mean correction ``max |Δτ| / τ_cap`` over the periods;
:attr:`FilteredVecEnv.episodes` keeps them for each env, in episode order.  Needs CasADi
(``pip install 'usv-gym[mpc]'``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

__all__ = ["FILTER_METRICS", "FilteredVecEnv"]

#: Per-episode metrics of a filtered policy (NaN for an unfiltered one).
FILTER_METRICS = ("filter_periods", "intervention_rate", "mean_abs_dtau")


class _Held:
    """The proposal, as a policy the filter asks: it returns the actions the wrapper was given."""

    name = "policy"

    def __init__(self) -> None:
        self.actions: np.ndarray | None = None

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return self.actions, state


class FilteredVecEnv(VecEnvWrapper):
    """``venv`` with every action passed through a :class:`baselines.mpc.SafetyFilter` first.

    Parameters
    ----------
    venv : a ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs (the filter reads their measurement
        and scenarios as the NMPC does).
    oracle : the privileged filter (true model, state and load).
    **filter_kw : the other arguments of :class:`baselines.mpc.SafetyFilter` (``params``,
        ``proposal_weight``, ``tolerance``, ``terminal_lookahead``, ``terminal_margin``,
        ``sqp_iterations``).
    """

    def __init__(self, venv: VecEnv, *, oracle: bool = False, **filter_kw: Any) -> None:
        try:
            from baselines.mpc import SafetyFilter
        except ImportError as exc:  # casadi is the mpc extra
            raise ImportError(f"the safety filter needs CasADi: pip install 'usv-gym[mpc]' ({exc})") from None
        super().__init__(venv)
        self._held = _Held()
        self.filter = SafetyFilter(self._held, venv, oracle=oracle, **filter_kw)
        n = venv.num_envs
        self._obs: np.ndarray | None = None
        self._start = np.ones(n, dtype=bool)
        self._periods = np.zeros(n, dtype=np.int64)
        self._interventions = np.zeros(n, dtype=np.int64)
        self._dtau = np.zeros(n)
        #: Per env, one dict per finished episode: ``filter_periods``, ``intervention_rate``,
        #: ``mean_abs_dtau`` (:data:`FILTER_METRICS`).
        self.episodes: list[list[dict[str, float]]] = [[] for _ in range(n)]

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._obs = np.asarray(obs)
        self._start[:] = True
        self._periods[:] = 0
        self._interventions[:] = 0
        self._dtau[:] = 0.0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("FilteredVecEnv: call reset() before step()")
        self._held.actions = np.asarray(actions)
        safe, _ = self.filter.predict(self._obs, episode_start=self._start)
        d = self.filter.diagnostics
        solved = d["solved"]
        self._periods += solved
        self._interventions += solved & d["intervened"]
        self._dtau += np.where(solved, np.abs(d["delta_tau"]).max(axis=1), 0.0)
        self.venv.step_async(safe)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            p = int(self._periods[i])
            self.episodes[i].append({
                "filter_periods": p,
                "intervention_rate": float(self._interventions[i] / p) if p else float("nan"),
                "mean_abs_dtau": float(self._dtau[i] / p) if p else float("nan"),
            })  # fmt: skip
            self._periods[i] = self._interventions[i] = 0
            self._dtau[i] = 0.0
        self._obs = np.asarray(obs)
        self._start = np.asarray(dones, dtype=bool).copy()
        return obs, rewards, dones, infos
