"""Residual RL around the paper's reference controllers: ``τ = sat(τ_ref + scale · a)``.

The reference controller (MBC or ANNC of ``baselines``) reads the wrapped env exactly as when it
runs alone, through :func:`baselines.policy.read_env` (measured ``t, η, ν``, the force applied
over the last period, the scenario).  At every measurement the wrapper asks it for ``τ_ref`` and
shows the agent the env's observation followed by the normalised base action
``clip(τ_ref / actuator.scale, -1, 1)``; the agent's action ``a ∈ [-1, 1]²`` adds
``scale ∘ a`` (N, N·m), the sum is saturated, and the inner env receives
``clip(τ / actuator.scale, -1, 1)`` as float32.  With ``a = 0`` this is, float for float, the
action the controller's own ``predict`` gives, so a zero residual reproduces the controller's
rollout exactly (tested).

Two implementations of one composition (:class:`ResidualCore`):

* :class:`ResidualWrapper`: a ``gymnasium.Wrapper`` around one env;
* :class:`ResidualVecEnv`: an SB3 ``VecEnvWrapper`` around a ``DummyVecEnv``/``SubprocVecEnv``
  of bare envs, with one batched controller over the ``N`` envs, reset per env on ``dones``.

Examples
--------
>>> import usv_gym
>>> env = ResidualWrapper(usv_gym.make("paper"), controller="mbc", scale=(100.0, 100.0))
>>> obs, info = env.reset(seed=0)
>>> obs.shape, sorted(k for k in info if k in ("tau_ref", "residual"))
((23,), ['residual', 'tau_ref'])
"""

from __future__ import annotations

import copy
import operator
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from agents.envs.custom import load_object
from baselines import CONTROLLERS
from baselines.closed_loop import FusedLoop
from baselines.policy import ReferenceController, make_reader
from usv_gym.core import ControllerInput
from usv_gym.env import validate_action
from usv_gym.sb3_vec import SB3VectorAdapter
from usv_gym.scenarios import Scenario

__all__ = [
    "DEFAULT_SCALE_FRACTION",
    "ResidualCore",
    "ResidualWrapper",
    "ResidualVecEnv",
    "residual_observation_space",
]

#: Residual scale when none is given: this fraction of the actuator's ``scale`` (100 N and
#: 100 N·m for the paper family, whose action scale is 2000 N / 2000 N·m).
DEFAULT_SCALE_FRACTION = 0.05


def _pair(name: str, value: Any) -> tuple[float, float]:
    """``value`` as two finite positive floats, or a ValueError naming ``name`` and the value."""
    if isinstance(value, str):
        raise ValueError(f"{name} must be two positive numbers (N, N·m), got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be two positive numbers (N, N·m), got {value!r}") from exc
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be two finite positive numbers (N, N·m), got {value!r}")
    return float(arr[0]), float(arr[1])


class _CheckedController:
    """A user controller behind the wrapper: its ``τ`` is checked (shape ``(N, 2)``, finite)
    before it reaches the plant, so a faulty controller fails with its name, not as NaN."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", type(inner).__name__)

    def step(self, ci: ControllerInput, scenarios: list[Scenario], episode_start: np.ndarray | None = None):
        tau = np.asarray(self.inner.step(ci, scenarios, episode_start), dtype=float)
        n = ci.t.shape[0]
        if tau.shape != (n, 2) or not np.isfinite(tau).all():
            raise ValueError(f"controller {self.name}: step() must return finite τ of shape ({n}, 2) in N, N·m, "
                             f"got {tau!r}")  # fmt: skip
        return tau


def _controller(controller: Any, env: Any, kwargs: dict | None) -> Any:
    """The base controller of ``env``: a name of :data:`baselines.CONTROLLERS` (``"mbc"``,
    ``"annc"``, ``"nmpc"``, ``"nmpc-oracle"``), ``"package.module:Factory"``, a class or factory
    called as ``controller(env, **kwargs)``, or a controller object; anything but the paper's
    controllers must follow the reference-controller protocol (``step(ci, scenarios,
    episode_start=None)`` returning ``τ`` of shape ``(N, 2)``, reading the env only through
    ``baselines.read_env``).  A trained agent as the base is a factory of
    :mod:`agents.policies` (its name ``"agent"`` is resolved there, above this module)."""
    if isinstance(controller, str):
        key = controller.lower()
        if key in CONTROLLERS:
            return CONTROLLERS[key](env, **(kwargs or {}))
        if key == "agent":
            raise ValueError("controller 'agent' (a trained agent as the base) is resolved by agents.policies: pass "
                             "controller=agents.policies.AgentController with controller_kwargs={'path': DIR}, "
                             "or use agents.policies.make_residual_vec_env")  # fmt: skip
        if ":" not in controller:
            raise ValueError(
                f"controller must be one of {sorted(CONTROLLERS)} or 'package.module:Factory', got {controller!r}"
            )
        controller = load_object(controller, what="controller")
    if isinstance(controller, type) and issubclass(controller, ReferenceController):
        return controller(env, **(kwargs or {}))
    build = isinstance(controller, type) or (callable(controller) and not hasattr(controller, "step"))
    obj = controller(env, **(kwargs or {})) if build else controller
    if not callable(getattr(obj, "step", None)):
        raise ValueError(
            f"controller must be a name in {sorted(CONTROLLERS)}, a ReferenceController, or follow its protocol "
            f"(a step(ci, scenarios, episode_start=None) method returning τ (N, 2)); got {controller!r}"
        )
    if kwargs and obj is controller:
        raise ValueError(f"controller_kwargs {kwargs!r} given with a controller object {controller!r}")
    return _CheckedController(obj)


def residual_observation_space(base: spaces.Box) -> spaces.Box:
    """``base`` extended by the two elements of the normalised base action, in [-1, 1]."""
    if not isinstance(base, spaces.Box) or len(base.shape) != 1:
        raise ValueError(f"the residual wrapper needs a flat Box observation space, got {base!r}")
    low = np.concatenate([base.low, -np.ones(2, np.float32)]).astype(np.float32)
    high = np.concatenate([base.high, np.ones(2, np.float32)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class ResidualCore:
    """The composition shared by the single and the vectorised wrapper, over ``N`` vehicles.

    ``scale`` (N, N·m) multiplies the agent's action; ``None`` takes ``scale_fraction``
    (default :data:`DEFAULT_SCALE_FRACTION`) of each scenario's actuator scale.  ``saturation`` (N, N·m)
    caps ``|τ|``; ``None`` takes what each scenario's actuator can produce (its ``scale``, then
    its ``limit``).  Both are read per vehicle from the scenario of the current episode.

    ``presaturate``: ``τ = sat(sat(τ_ref) + scale · a)`` and, with ``scale=None``, the residual
    scale is ``scale_fraction`` of the cap instead of the actuator scale.  Without it, a controller
    asking for far more than the actuator gives (MBC's barrier after a violation) leaves the
    residual no authority; with it (``scale_fraction=1``) the residual reaches every force the
    actuator can produce whatever the base asks.
    """

    def __init__(
        self,
        *,
        scale: Sequence[float] | None = None,
        saturation: Sequence[float] | None = None,
        scale_fraction: float = DEFAULT_SCALE_FRACTION,
        presaturate: bool = False,
    ) -> None:
        if not isinstance(presaturate, bool):
            raise ValueError(f"presaturate must be true or false, got {presaturate!r}")
        self.presaturate = presaturate
        self.scale = None if scale is None else _pair("scale", scale)
        self.saturation = None if saturation is None else _pair("saturation", saturation)
        f = scale_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not np.isfinite(f) or f <= 0:
            raise ValueError(f"scale_fraction must be a finite positive number, got {scale_fraction!r}")
        self.scale_fraction = float(f)

    def arrays(self, scenarios: list[Scenario]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(residual scale, caps, action scale)``, each (N, 2), recomputed only when the
        scenarios change (they change at resets, the arrays are needed every step)."""
        cached = getattr(self, "_cache", None)
        if cached is not None and len(cached[0]) == len(scenarios) and all(map(operator.is_, cached[0], scenarios)):
            return cached[1]
        act = np.array([s.actuator.scale for s in scenarios])
        if self.saturation is not None:
            caps = np.tile(np.asarray(self.saturation), (len(scenarios), 1))
        else:  # what each actuator can produce
            caps = np.array([s.actuator.cap for s in scenarios])
        if self.scale is not None:
            res = np.tile(np.asarray(self.scale), (len(scenarios), 1))
        else:
            res = self.scale_fraction * (caps if self.presaturate else act)
        self._cache = (list(scenarios), (res, caps, act))
        return res, caps, act

    def residual_scale(self, scenarios: list[Scenario]) -> np.ndarray:
        return self.arrays(scenarios)[0]

    def caps(self, scenarios: list[Scenario]) -> np.ndarray:
        return self.arrays(scenarios)[1]

    def action_scale(self, scenarios: list[Scenario]) -> np.ndarray:
        return self.arrays(scenarios)[2]

    def base_action(self, tau_ref: np.ndarray, scenarios: list[Scenario]) -> np.ndarray:
        """The observed base action ``clip(τ_ref / actuator.scale, -1, 1)``, float32 (N, 2)."""
        return np.clip(tau_ref / self.action_scale(scenarios), -1.0, 1.0).astype(np.float32)

    def compose(self, tau_ref: np.ndarray, action: np.ndarray, scenarios: list[Scenario]):
        """``(τ, residual, inner action)`` for ``τ_ref`` (N, 2) and agent actions (N, 2) in [-1, 1]."""
        res, cap, act = self.arrays(scenarios)
        residual = res * action
        base = np.clip(tau_ref, -cap, cap) if self.presaturate else tau_ref
        tau = np.clip(base + residual, -cap, cap)
        inner = np.clip(tau / act, -1.0, 1.0).astype(np.float32)
        return tau, residual, inner


class ResidualWrapper(gym.Wrapper):
    """``τ = sat(τ_ref + scale · a)`` around one ``UnderactuatedUSV-v0`` (possibly wrapped).

    Observation: the env's observation (21 elements, see ``usv_gym.core.OBS_LAYOUT``) followed by
    ``τ_ref,u / scale_u`` and ``τ_ref,r / scale_r`` clipped to [-1, 1] (the base action the
    controller would send alone), float32.  Action: ``Box(-1, 1, (2,), float32)``, the residual in
    units of ``scale``.  Reward, termination, truncation and every info key are the env's,
    untouched; ``info["tau_ref"]`` is the controller's force for the period just taken (at reset:
    for the first period) and ``info["residual"]`` the requested correction ``scale ∘ a``
    (N, N·m; zeros at reset).  ``controller`` is ``"mbc"``, ``"annc"``, a ``ReferenceController``
    class, or your own controller following its protocol: a class or factory (or
    ``"package.module:Factory"``) called as ``controller(env, **controller_kwargs)``, or an object,
    with ``step(ci, scenarios, episode_start=None) -> τ`` (N, 2) in N, N·m, where
    ``ci, scenarios = baselines.read_env(env)``.
    """

    def __init__(
        self,
        env: gym.Env,
        controller: Any = "mbc",
        *,
        scale: Sequence[float] | None = None,
        saturation: Sequence[float] | None = None,
        scale_fraction: float = DEFAULT_SCALE_FRACTION,
        controller_kwargs: dict | None = None,
        presaturate: bool = False,
    ) -> None:
        super().__init__(env)
        self.core = ResidualCore(scale=scale, saturation=saturation, scale_fraction=scale_fraction,
                                 presaturate=presaturate)  # fmt: skip
        self.controller = _controller(controller, env, controller_kwargs)
        self._read = make_reader(env)  # read_env's path, set up once
        self.observation_space = residual_observation_space(env.observation_space)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._tau_ref: np.ndarray | None = None
        self._scenarios: list[Scenario] | None = None

    @property
    def tau_ref(self) -> np.ndarray:
        """The controller's force for the coming period (N, N·m), shape (2,)."""
        if self._tau_ref is None:
            raise gym.error.ResetNeeded("call reset() first")
        return self._tau_ref[0].copy()

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        ci, self._scenarios = self._read()
        self._tau_ref = self.controller.step(ci, self._scenarios)
        base = self.core.base_action(self._tau_ref, self._scenarios)[0]
        return np.concatenate([np.asarray(obs, dtype=np.float32), base])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        # The measurement at t = 0 resets the controller's state (as in the controller's predict).
        obs = self._observe(obs)
        return obs, {**info, "tau_ref": self._tau_ref[0].copy(), "residual": np.zeros(2)}

    def step(self, action):
        if self._tau_ref is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = validate_action(action)[None, :]
        tau_ref = self._tau_ref
        _, residual, inner = self.core.compose(tau_ref, a, self._scenarios)
        obs, reward, terminated, truncated, info = self.env.step(inner[0])
        info = {**info, "tau_ref": tau_ref[0].copy(), "residual": residual[0]}
        return self._observe(obs), reward, terminated, truncated, info


class ResidualVecEnv(VecEnvWrapper):
    """The residual composition over an SB3 ``VecEnv`` of bare ``UnderactuatedUSV-v0`` envs.

    One controller serves all ``N`` envs as a batch (it reads ``read_env(venv)``); a row is reset
    when its env starts an episode (``dones``, or the env's time being 0).  ``terminal_observation``
    in the info of a finished env is extended with the base action the controller computes from
    the terminal measurement (``info["measurement"]``, on a copy of the controller, so the live one
    is not advanced twice), so trajectories equal those of ``N`` single :class:`ResidualWrapper`
    envs.  A VecEnv whose infos carry no measurement gets the last period's base action there.
    """

    def __init__(
        self,
        venv: VecEnv,
        controller: Any = "mbc",
        *,
        scale: Sequence[float] | None = None,
        saturation: Sequence[float] | None = None,
        scale_fraction: float = DEFAULT_SCALE_FRACTION,
        controller_kwargs: dict | None = None,
        presaturate: bool = False,
        fused: bool = True,
    ) -> None:
        if not isinstance(venv, VecEnv):
            raise ValueError(f"ResidualVecEnv needs an SB3 VecEnv, got {venv!r}")
        super().__init__(
            venv,
            observation_space=residual_observation_space(venv.observation_space),
            action_space=spaces.Box(-1.0, 1.0, (2,), np.float32),
        )
        self.core = ResidualCore(scale=scale, saturation=saturation, scale_fraction=scale_fraction,
                                 presaturate=presaturate)  # fmt: skip
        self.controller = _controller(controller, venv, controller_kwargs)
        self._read = make_reader(venv)  # read_env's path, set up once
        self._tau_ref: np.ndarray | None = None
        self._scenarios: list[Scenario] | None = None
        self._pending: tuple[np.ndarray, np.ndarray] | None = None
        # On usv_gym's own vector env, the env step, the composition and the controller's sample
        # run as one compiled call (baselines.closed_loop), with the same numbers.
        # (The paper's controllers only: the fused call runs their compiled step.)
        fusable = isinstance(venv, SB3VectorAdapter) and isinstance(self.controller, ReferenceController)
        self._fused = FusedLoop(self.controller, venv.venv.engine) if fused and fusable else None
        self._agent: np.ndarray | None = None
        # wall time of the base controller's steps outside the fused call: with a trained agent as
        # the base, part of the residual policy's inference (agents.training.imitation bench)
        self.spent_s = 0.0

    def _base_step(self, ci: ControllerInput, scenarios: list[Scenario], start: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        tau = self.controller.step(ci, scenarios, start)
        self.spent_s += time.perf_counter() - t0
        return tau

    def _augment(self, obs: np.ndarray, tau_ref: np.ndarray, scenarios: list[Scenario]) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32), self.core.base_action(tau_ref, scenarios)], axis=1)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        if self._fused is not None:
            self._scenarios = list(self.venv.scenarios)
            self._fused.sample(np.ones(self.num_envs, dtype=bool))
            self._tau_ref = self._fused.tau_ref
        else:
            ci, self._scenarios = self._read()
            self._tau_ref = self._base_step(ci, self._scenarios, np.ones(self.num_envs, dtype=bool))
        self.reset_infos = [
            {**info, "tau_ref": self._tau_ref[i].copy(), "residual": np.zeros(2)}
            for i, info in enumerate(getattr(self.venv, "reset_infos", [{}] * self.num_envs))
        ]
        return self._augment(obs, self._tau_ref, self._scenarios)

    def step_async(self, actions: np.ndarray) -> None:
        if self._tau_ref is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = validate_action(actions, (self.num_envs, 2))  # the shared check, before anything changes
        if self._fused is not None:  # the composition runs inside the fused step
            self._agent = a
            self._pending = (self._tau_ref, self.core.residual_scale(self._scenarios) * a)
            return
        _, residual, inner = self.core.compose(self._tau_ref, a, self._scenarios)
        self._pending = (self._tau_ref, residual)
        self.venv.step_async(inner)

    def _terminal_tau_ref(self, ci: ControllerInput, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
        """``τ_ref`` at each finished env's terminal measurement (from its info), computed on a
        copy of the controller so the live one is not advanced twice."""
        t, eta, nu, tau = (x.copy() for x in ci)
        scen = list(self._scenarios)  # the finished episodes' scenarios
        done_idx = np.flatnonzero(dones)
        if any("measurement" not in infos[i] for i in done_idx):
            # A VecEnv whose infos lack the terminal measurement (usv_gym's SB3 adapter before it
            # carried one): the base action of the last period stands in for the terminal one.
            return self._pending[0].copy()
        for i in done_idx:
            info = infos[i]
            t[i] = info["t"]
            eta[i] = info["measurement"]["eta"]
            nu[i] = info["measurement"]["nu"]
            tau[i] = info["tau"]
        peek = copy.deepcopy(self.controller, memo={id(self.venv): self.venv})
        return peek.step(ControllerInput(t, eta, nu, tau), scen)

    def _fused_step(self):
        """The env step, the composition and the controller's sample in one compiled call; then,
        for the envs the adapter has just reset, the controller restarts on their new
        measurement (for the others that sample is the one already taken: no time has passed,
        so it changes nothing)."""
        fl, adapter = self._fused, self.venv
        res, caps, act = self.core.arrays(self._scenarios)
        residual = (self._agent, res, caps, act, self.core.presaturate)
        tau_used, res_used = self._pending  # fresh arrays of this step: their rows go in as views
        obs, rewards, dones, infos = adapter.finish_step(
            adapter.venv.step_with(lambda active: fl.step(adapter.venv.rngs, active, residual=residual)),
            {"tau_ref": tau_used, "residual": res_used},
        )
        terminal = fl.tau_ref.copy()  # sampled at each env's last measurement, before any reset
        dones = np.asarray(dones, dtype=bool)
        if dones.any():
            fl.sample(dones)
        return obs, rewards, dones, infos, terminal

    def step_wait(self):
        tau_used, residual = self._pending
        old_scenarios = self._scenarios
        if self._fused is not None:
            obs, rewards, dones, infos, terminal = self._fused_step()
            self._tau_ref = self._fused.tau_ref
            scenarios = self._scenarios = list(self.venv.scenarios)
        else:
            obs, rewards, dones, infos = self.venv.step_wait()
            ci, scenarios = self._read()
            dones = np.asarray(dones, dtype=bool)
            terminal = self._terminal_tau_ref(ci, dones, infos) if np.any(dones) else None
            self._scenarios = scenarios
            self._tau_ref = self._base_step(ci, scenarios, dones)
        out = []
        for i, info in enumerate(infos):
            if self._fused is None:
                info = {**info, "tau_ref": tau_used[i].copy(), "residual": residual[i].copy()}
            elif not dones[i]:  # the adapter's fresh dicts already hold both keys
                out.append(info)
                continue
            if dones[i] and "terminal_observation" in info:
                base = self.core.base_action(terminal[i : i + 1], [old_scenarios[i]])[0]
                info["terminal_observation"] = np.concatenate(
                    [np.asarray(info["terminal_observation"], dtype=np.float32), base]
                )
            out.append(info)
        if self._fused is not None:  # the controller's own action is the base action, float for float
            return np.concatenate([obs, self._fused.action], axis=1), rewards, dones, out
        return self._augment(obs, self._tau_ref, scenarios), rewards, dones, out
