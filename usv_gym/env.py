"""``UnderactuatedUSV-v0``: the Gymnasium layer over :class:`usv_gym.core.Engine` (N = 1)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from usv_gym import validation as V
from usv_gym.bounds import Z_CLIP
from usv_gym.core import (
    FAULTS,
    OBS_CLIP,
    OBS_DIM,
    R_FAULT,
    R_REWARD,
    R_VIOL,
    ControllerInput,
    Engine,
    RewardWeights,
)
from usv_gym.info import row_info, step_info
from usv_gym.scenarios import Scenario, ScenarioSampler, get_scenario

if TYPE_CHECKING:  # imported where an env first renders (matplotlib)
    from usv_gym.rendering import Renderer

__all__ = ["UnderactuatedUSVEnv", "EpisodeGuard", "validate_action", "observation_bounds"]


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    high = np.full(OBS_DIM, OBS_CLIP, dtype=np.float32)
    high[0:3] = 10.0
    high[3:6] = Z_CLIP
    return -high, high


def validate_action(action: Any, shape: tuple[int, ...] = (2,)) -> np.ndarray:
    """The action as float64 of ``shape`` ((2,) or (N, 2)), clipped to [-1, 1]; NaN/inf, a wrong
    shape, booleans or complex numbers raise (:func:`usv_gym.validation.check_action`)."""
    if len(shape) == 1:
        if shape != (2,):
            raise ValueError(f"an action has shape (2,) or (N, 2), not {shape}")
        return V.check_action(action)
    if len(shape) != 2 or shape[1] != 2:
        raise ValueError(f"an action has shape (2,) or (N, 2), not {shape}")
    return V.check_action(action, shape[0])


class UnderactuatedUSVEnv(gym.Env):
    """Trajectory tracking of the underactuated CyberShip II under prescribed-performance bounds.

    Description
    -----------
    The plant is eq. (1) of Dai, He and Lin (2019): surge, sway and yaw with non-diagonal mass,
    Coriolis and nonlinear damping matrices, two actuators (surge force ``τ_u``, yaw moment
    ``τ_r``) for three degrees of freedom, under a time-varying disturbance ``τ_w(t)``.  Every
    control period ``dt`` (0.02 s by default) it integrates the plant with fixed-step RK4
    (``substeps`` per period, the disturbance evaluated in every stage).  Each tracking error
    ``e = η - η_d`` must stay inside the asymmetric, exponentially shrinking band
    ``-e_low(t) < e < e_up(t)`` of eqs. (3)-(4), (63).

    Action Space
    ------------
    ``Box(-1, 1, (2,), float32)``: ``[τ_u, τ_r] = sat(a ∘ scale)`` with the scenario's
    ``Actuator`` (``scale`` in N and N·m, optional saturation ``limit``).  Actions outside
    ``[-1, 1]`` are clipped; NaN/inf, a wrong shape, booleans or complex numbers raise
    ``ValueError`` and change nothing (the random generator included).

    Observation Space
    -----------------
    ``Box((21,), float32)``, built from the *measured* state (see ``usv_gym.core.OBS_LAYOUT``):

    ====  =============  =====  ==========================================================
    idx   name           unit   meaning
    ====  =============  =====  ==========================================================
    0-2   n_e1..n_e3     -      e_i/e_up_i (e_i >= 0) or e_i/e_low_i (e_i < 0), ±10 clip
    3-5   z_1..z_3       -      transformed errors (10), clipped to ±5
    6-8   u, v, r        SI     measured body velocities
    9-11  u_d, v_d, r_d  SI     reference velocity J(ψ)ᵀ η̇_d in the body frame
    12-14 e_low_i        m,rad  lower bound magnitudes
    15-17 e_up_i         m,rad  upper bounds
    18-20 e_b1, e_b2, e3 m,rad  position error in the body frame, heading error
    ====  =============  =====  ==========================================================

    Rewards
    -------
    ``r = -w_track · mean_i n_i² - w_effort · mean_j a_j² - w_violation · 1[violation]`` with
    ``n_i = |e_i|/e_up_i`` or ``|e_i|/e_low_i`` (true state, capped at 10); each term is in
    ``info["reward_tracking"]``, ``info["reward_effort"]``, ``info["reward_violation"]``.

    Starting State
    --------------
    The scenario's ``eta0``, ``nu0`` (the paper: ``η(0) = [0, 3, -2]``, ``ν(0) = [0.5, 2, -0.5]``),
    or a random draw of a ``ScenarioSampler`` from ``np_random`` at every reset.

    Episode End
    -----------
    Terminated when a true error leaves its band (``terminate_on_violation``, default True) or
    the state becomes non-finite or a body velocity exceeds ``max_speed`` (``info["fault"]``
    says which; the observation stays finite).  Truncated at the scenario's horizon
    (``round(horizon / dt)`` steps: 4000 for the paper's 80 s at 0.02 s, 8000 at ``dt=0.01``),
    or earlier by a ``max_episode_steps`` given to ``gym.make``.

    Info
    ----
    ``t``, ``state`` (true ``eta, nu``), ``measurement``, ``reference`` (``eta_d, deta_d,
    ddeta_d``), ``bounds`` (``low, up``), ``error``, ``margin`` (3: 1 mid-band, 0 on a bound, < 0
    outside), ``z``, ``violation``, ``cost`` (1.0 outside the bounds), ``fault``, ``tau`` (applied
    force and moment), and the ``reward_<term>`` entries, which sum exactly to the reward.

    Arguments
    ---------
    ``scenario`` (name or ``Scenario``), any ``Scenario`` field as an override (``dt=0.01``,
    ``disturbance=...``), ``sampler`` (``ScenarioSampler`` or True for random draws),
    ``terminate_on_violation``, ``reward_weights`` (``RewardWeights``), ``max_speed`` (m/s,
    rad/s), ``render_mode`` (``"rgb_array"`` or ``"human"``).

    Version History
    ---------------
    * v0: initial release.
    * v0, revised before any release: the episode ends at the scenario's own horizon (``horizon / dt`` steps,
      whatever ``dt``), and ``step`` after that truncation raises ``ResetNeeded``; ``reset``
      refuses unknown ``options`` keys; every action and argument goes through the shared checks
      of :mod:`usv_gym.validation` (a refused action changes nothing, random state included);
      ``render_fps`` is ``1 / dt``.
    * v0, revised before any release: ``reset(seed=...)`` takes numpy integers as ints and refuses
      bools, negatives, floats and strings with a ``ValueError`` naming the value, as the vector
      env does (rollouts for the same seeds unchanged).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: str | Scenario = "paper",
        *,
        sampler: ScenarioSampler | bool | None = None,
        terminate_on_violation: bool = True,
        reward_weights: RewardWeights | None = None,
        max_speed: float = 100.0,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.base_scenario = get_scenario(scenario, **overrides)
        self.sampler = V.check_sampler(sampler)
        self.terminate_on_violation = V.check_bool("terminate_on_violation", terminate_on_violation)
        reward_weights = V.check_reward_weights(reward_weights)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        # One frame per control period, so a recorded video plays in real time (50 fps at 0.02 s).
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.base_scenario.dt}
        self.engine = Engine([self.base_scenario], reward=reward_weights, max_speed=max_speed)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        low, high = observation_bounds()
        self.observation_space = spaces.Box(low, high, (OBS_DIM,), np.float32)
        self._needs_reset = True
        self._horizon_steps = self.base_scenario.horizon_steps
        self._was_reset = False
        self._history: list[dict] = []
        self._renderer: Renderer | None = None

    # -- the documented path for controllers -------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode."""
        return self.engine.scenarios[0]

    def controller_input(self) -> ControllerInput:
        """Measured ``t, η, ν`` and the last applied ``τ``, each with a leading axis of 1
        (``ResetNeeded`` before the first reset: there is no measurement yet)."""
        if not self._was_reset:
            raise ResetNeeded("call reset() before reading the env's measurement (controller_input)")
        return self.engine.controller_input()

    # -- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # Options are checked before the seed is taken: a refused reset changes nothing.
        options = V.check_reset_options(options)
        seed = V.check_seed(seed)
        chosen = get_scenario(options["scenario"]) if "scenario" in options else None
        super().reset(seed=seed)
        scenario = self.base_scenario
        if chosen is not None:
            scenario = chosen
        elif self.sampler is not None:
            scenario = self.sampler.sample(self.np_random)
        self.engine.reset_vehicle(0, scenario, self.np_random)
        self._horizon_steps = scenario.horizon_steps
        self._needs_reset = False
        self._was_reset = True
        obs, rep = self.engine.report()
        info = row_info(rep, 0, None)
        self._history = [info] if self.render_mode else []
        if self.render_mode == "human":
            self.render()
        return obs[0].copy(), info

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded("call reset() before step() (and again after an episode ends)")
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            # The common case: the engine checks finiteness and clips. One dtype for the compiled
            # kernel (numba dispatches its first signature fastest).
            a = np.array(action, dtype=np.float64, ndmin=2)
        else:
            a = validate_action(action)[None, :]
        obs, rep = self.engine.step(a, [self.np_random])
        fault = FAULTS[int(rep[0, R_FAULT])]
        info = step_info(rep, fault)  # the documented dict, built when first read
        terminated = fault is not None or (bool(rep[0, R_VIOL]) and self.terminate_on_violation)
        # The env ends its own episode at the scenario's horizon, whatever dt is (a registered
        # step count would cut a finer-period episode short).
        truncated = not terminated and int(self.engine.k[0]) >= self._horizon_steps
        self._needs_reset = terminated or truncated  # step() after any episode end raises
        if self.render_mode:
            self._history.append(info)
            if self.render_mode == "human":
                self.render()
        return obs[0], float(rep[0, R_REWARD]), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from usv_gym.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.scenario, human=self.render_mode == "human")
        return self._renderer.draw(self._history, self.scenario)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


class EpisodeGuard(gym.Wrapper):
    """Refuses ``step()`` after any episode end, truncation included, until ``reset()``.

    The env itself knows when it terminates and when it reaches its scenario's horizon, but not
    when a Gymnasium ``TimeLimit`` wrapped around it truncates, so :func:`usv_gym.make` puts this
    outermost.  It is not registered as an additional wrapper of the id: Gymnasium refuses
    ``make_vec`` in ``vector_entry_point`` mode for ids that have one.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._ended = True

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._ended = False
        return out

    def step(self, action):
        if self._ended:
            raise ResetNeeded("the episode has ended (terminated or truncated); call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ended = terminated or truncated
        return obs, reward, terminated, truncated, info
