"""A predictive safety filter: any policy's input, changed only where the bounds need it.

Wabersich and Zeilinger's predictive safety filter, on the NMPC's model, band constraint and
real-time solver.  At the start of every MPC period the filter takes the input the wrapped
policy proposes, ``τ_prop``, and solves::

    min   w_p ‖(τ_0 - τ_prop)/τ_cap‖² + Σ_{k≥1} r_u ‖τ_k/τ_cap‖² + r_du ‖(τ_k - τ_{k-1})/τ_cap‖²
            + ρ_1 Σ s_k + ρ_2 Σ s_k²
    s.t.  the NMPC's constraints: the model (eq. (1), RK4), the actuator's limits (hard), and every
          error inside its band with margin δ (the bounds (3)-(4), softened by s, exact penalty)

(:class:`baselines.mpc.problem.Problem` with ``proposal_weight``: no tracking term, the first
input's distance to the proposal instead of its effort and rate).  The plan after ``τ_0`` is a
*backup*: inputs that keep the ship inside the band for the horizon after the filtered input.
Where the proposal itself admits such a backup, the optimum is ``τ_0 = τ_prop`` (nothing else in
the cost depends on ``τ_0`` alone: ``τ_1 = τ_0`` zeroes the next rate term), so a safe proposal
passes unchanged, to the solver's tolerance.  Where none keeps the band, the slack's exact penalty
makes the solve return the least-violation plan, and ``diagnostics["feasible"]`` says so.

Between two solves the correction found at the period's start, ``τ_0 - τ_prop``, is added to
each new proposal (then clipped to the actuator): a policy that acts every env step keeps its own
variation within the period, and where the filter did not intervene its actions pass through
exactly.  The real-time iteration solves by default (``NMPCParams(solver="rti")``), warm-started
from the shifted backup plan; an episode's first calls are its cold start (``NMPCParams.rti_cold_guess``).

Variants as the NMPC's: honest (the believed model, the measured state, the observer's load
estimate) and privileged (``oracle=True``, named ``"<policy> + filter†"``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from baselines.mpc.policy import NMPC
from baselines.mpc.problem import SLACK_TOL, NMPCParams
from baselines.policy import checked_read

__all__ = ["SafetyFilter", "filter_params"]


#: The slack penalties of the filter's problem over the NMPC's: the proposal's weight is 100 times
#: the NMPC's rate weight, and the band's exact penalty must stay above the multipliers it gives.
SLACK_SCALE = 100.0


def filter_params(params: NMPCParams | None = None) -> NMPCParams:
    """The filter's solver settings: ``params`` (default: the real-time mode) with no tracking
    terms and the slack penalties raised by :data:`SLACK_SCALE`."""
    base = NMPCParams(solver="rti") if params is None else params
    if not isinstance(base, NMPCParams):
        raise ValueError(f"params must be an NMPCParams, got {base!r}")
    return dataclasses.replace(base, q_position=0.0, q_heading=0.0, q_course=0.0,
                               slack_l1=SLACK_SCALE * base.slack_l1, slack_l2=SLACK_SCALE * base.slack_l2)  # fmt: skip


class SafetyFilter(NMPC):
    """``policy``'s inputs passed through a predictive safety filter on ``env``.

    An SB3-style reference policy (``predict``) like :class:`baselines.MBC`, :class:`baselines.ANNC`
    and :class:`baselines.mpc.NMPC`, on the single env, an SB3 ``VecEnv`` of them and the native
    vector env.

    Parameters
    ----------
    policy : anything with SB3's ``predict(obs, state, episode_start, deterministic)`` returning
        normalised actions for ``env`` (a controller, an agent, a trained SB3 model).
    env : the env ``policy`` acts on (read for the measurement and the scenarios, as the NMPC).
    params : the filter's :class:`NMPCParams` (tracking weights are zeroed: :func:`filter_params`);
        ``tighten`` is the margin the backup plan keeps.  Default: the real-time mode.
    oracle : the privileged filter (true model, state and future disturbance).
    proposal_weight : ``w_p``, the weight of the first input's distance to the proposal.  Large
        beside the real-time iteration's damping (0.1), so that one step reaches a safe proposal
        (measured with the honest NMPC as the proposer: w_p = 1 changed 80-100 % of the periods'
        inputs, by up to 0.65 of the cap; w_p = 100 changed 1.3 %, by at most 0.03).
    tolerance : a period's correction counts as an intervention where ``|τ_0 - τ_prop|``
        exceeds this share of the actuator's cap on either axis.
    terminal_lookahead : ``None``, or the backup plan's last node held to the band as it will be
        this many seconds after the horizon (``math.inf``: the final band), a terminal set that
        anticipates the bounds' shrinking.  Without it a plan that keeps the band for the horizon
        may end where no later plan can (measured on ``cybership-lab`` from a zero proposal: 501 of
        2000 steps outside, 0 with ``math.inf``; on ``paper`` MBC's early errors cannot reach the
        final band within the horizon and the filter fights it: leave it ``None`` there).
    terminal_margin : ``None`` (the margin of ``params``), or ``δ_N``, the margin the backup plan's
        last node keeps (``NMPCParams.terminal_tighten``; the margins ramp from ``tighten`` to it
        over the horizon).  The terminal node's margin is all that stands for a terminal set: a plan
        that ends on the band's edge, still moving outward, leaves no room for the next one, while
        one that ends deep inside does (the shifted plan plus one interval is again a plan).  On
        ``cybership-lab`` with MBC proposing (its inputs mostly at the limit) and the look-ahead at
        ``math.inf``: 486-933 of 4000 steps outside on 5 episodes at the default (the margin 0.05
        throughout), 0 on each with 0.4; on ``paper`` 0.4 makes the filter fight MBC's transient
        (1455 steps outside where the default has 0): leave it ``None`` there.
    sqp_iterations : ``None`` (the ``rti_max_iter`` of ``params``, 3 by default), or the SQP steps a
        real-time call may take at most (``NMPCParams.rti_max_iter``).  Where the load is large the
        plan rides the band's edge and three steps leave gaps that IPOPT must close: on
        ``paper-4x`` with MBC proposing, 6 steps with ``terminal_margin=0.2`` gave 181 of 4000
        steps outside and 41 IPOPT rescues, against 820 and 227 with neither.

    Examples
    --------
    >>> import gymnasium as gym, usv_gym
    >>> from baselines import MBC
    >>> env = gym.make("UnderactuatedUSV-v0", scenario="paper")
    >>> obs, info = env.reset(seed=0)
    >>> safe = SafetyFilter(MBC(env), env)
    >>> action, _ = safe.predict(obs)
    >>> sorted(safe.diagnostics)[:4]
    ['d_hat', 'delta_tau', 'fallback', 'feasible']
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        params: NMPCParams | None = None,
        *,
        oracle: bool = False,
        proposal_weight: float = 100.0,
        tolerance: float = 1e-3,
        terminal_lookahead: float | None = None,
        terminal_margin: float | None = None,
        sqp_iterations: int | None = None,
    ) -> None:
        if not callable(getattr(policy, "predict", None)):
            raise ValueError(f"policy must have SB3's predict(obs, ...), got {type(policy).__name__}")
        for name, v in (("proposal_weight", proposal_weight), ("tolerance", tolerance)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"SafetyFilter.{name} must be a number > 0, got {v!r}")
        look = terminal_lookahead
        if look is not None and (isinstance(look, bool) or not isinstance(look, (int, float)) or math.isnan(look)
                                 or look < 0):  # fmt: skip
            raise ValueError(f"SafetyFilter.terminal_lookahead must be None or a number >= 0 (s), got {look!r}")
        self.terminal_lookahead = None if look is None else float(look)
        self._proposal_weight = float(proposal_weight)
        fp = filter_params(params)
        if terminal_margin is not None:
            m = terminal_margin
            if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0.0 <= m < 1.0:  # NaN fails too
                raise ValueError(f"SafetyFilter.terminal_margin must be None or a number in [0, 1), got {m!r}")
            fp = dataclasses.replace(fp, terminal_tighten=float(m))
        if sqp_iterations is not None:
            k = sqp_iterations
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
                raise ValueError(f"SafetyFilter.sqp_iterations must be None or an int >= 1, got {k!r}")
            fp = dataclasses.replace(fp, rti_max_iter=int(k))
        super().__init__(env, fp, oracle=oracle)
        self.policy = policy
        self.tolerance = float(tolerance)
        base = getattr(policy, "name", type(policy).__name__)
        self.name = f"{base} + filter" + ("†" if oracle else "")
        self.n_periods = 0  # MPC periods filtered so far
        self.n_interventions = 0  # of which the input was changed beyond the tolerance
        self.filter_times: list[float] = []  # wall time of every filtering solve (s)

    def _setup(self, scenarios):
        n_before = self._n
        super()._setup(scenarios)
        if self._n != n_before or not hasattr(self, "proposal"):
            self.proposal = np.zeros((self._n, 2))
            self.correction = np.zeros((self._n, 2))
            self.intervened = np.zeros(self._n, dtype=bool)
            self.solved = np.zeros(self._n, dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        super().reset(mask)
        if hasattr(self, "correction"):
            rows = slice(None) if mask is None else np.flatnonzero(mask)
            self.correction[rows] = 0.0
            self.intervened[rows] = False

    def _u_last(self, i: int) -> np.ndarray:
        return self.proposal[i]  # the first interval is measured from the proposal

    def _horizon_data(self, i, t0, s, prob, h):
        ref, chi, low, up, tw = super()._horizon_data(i, t0, s, prob, h)
        if self.terminal_lookahead is not None:  # the last node against a later (narrower) band
            t_end = t0 + h * prob.N + self.terminal_lookahead
            b = s.bounds.evaluate(np.array([min(t_end, 1e9)]))
            low, up = low.copy(), up.copy()
            low[-1], up[-1] = b.low[0], b.up[0]
        return ref, chi, low, up, tw

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The proposal of the wrapped policy for ``observation``, filtered (normalised actions)."""
        ci, scenarios, start = checked_read(self._read, observation, episode_start)
        proposed, state = self.policy.predict(observation, state=state, episode_start=episode_start,
                                              deterministic=deterministic)  # fmt: skip
        self._setup(scenarios)
        n = self._n
        a = np.asarray(proposed, dtype=float).reshape(n, 2)
        if not np.isfinite(a).all():
            raise ValueError(f"{self.name}: the wrapped policy proposed a non-finite action {a.tolist()}")
        self.proposal[:] = np.clip(np.clip(a, -1.0, 1.0) * self.scale, -self.cap, self.cap)
        n_solves = self.n_solves
        times = len(self.solve_times)
        tau_safe = self.step(ci, scenarios, start)  # solves where a period starts (from the proposal)
        solved = np.zeros(n, dtype=bool)
        if self.n_solves > n_solves:
            k = np.array([int(round(ci.t[i] / s.dt)) for i, s in enumerate(scenarios)])
            solved = k % self.hold == 0
            self.correction[solved] = tau_safe[solved] - self.proposal[solved]
            self.intervened[solved] = (np.abs(self.correction[solved]) > self.tolerance * self.cap[solved]).any(axis=1)
            self.n_periods += int(solved.sum())
            self.n_interventions += int(self.intervened[solved].sum())
            self.filter_times.extend(self.solve_times[times:])
        self.solved[:] = solved  # which vehicles started a period (were filtered) at this call
        tau = np.clip(self.proposal + self.correction, -self.cap, self.cap)
        self.tau[:] = tau  # what is applied (the observer's and the next rate term's input)
        action = np.clip(tau / self.scale, -1.0, 1.0).astype(np.float32)
        if np.asarray(observation).ndim == 1:
            return action[0], state
        return action, state

    @property
    def diagnostics(self) -> dict[str, Any]:
        """Of the last period's filtering: ``intervened`` (N,), ``delta_tau`` (N, 2) the correction
        over the actuator's cap, ``feasible`` (N,) whether the backup plan keeps the tightened band
        (else the least-violation plan is applied), ``fallback``, ``solve_time`` (s), ``status``,
        ``proposal`` (N, 2) the last proposed force (N, N·m), ``solved`` (N,) which vehicles started
        a period (were filtered) at the last call, and the NMPC's ``tau``, ``d_hat``."""
        if self._n == 0:
            return {}
        d = super().diagnostics
        d.update(intervened=self.intervened.copy(), delta_tau=self.correction / self.cap,
                 feasible=self.slack <= SLACK_TOL, proposal=self.proposal.copy(),
                 solved=self.solved.copy())  # fmt: skip
        return d

    def intervention_rate(self) -> float:
        """The share of filtered MPC periods whose input was changed beyond the tolerance."""
        return self.n_interventions / self.n_periods if self.n_periods else float("nan")
