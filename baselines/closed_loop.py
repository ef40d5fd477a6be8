"""The closed loop fused: the env's step and the reference controller's step in one compiled call.

Run separately, a closed loop pays Python and dispatch twice per period: the controller reads
the env (:func:`baselines.policy.read_env`), computes ``τ``, the env validates the action and
steps.  :class:`FusedLoop` binds a :class:`~baselines.policy.ReferenceController` to an
:class:`usv_gym.core.Engine` and does both in :func:`baselines.kernels.closed_loop_step`: the
period's action (the controller's own, or the residual composition ``sat(τ_ref + scale ∘ a)``
of ``agents.envs.residual``), the engine's step, then the controller's sample of the new measurement.
The numbers are those of the separate calls (tested equal, float for float).
:meth:`usv_gym.vector_env.UnderactuatedUSVVectorEnv.step_with` and
:meth:`usv_gym.sb3_vec.SB3VectorAdapter.finish_step` wrap the fused call in the envs' own
autoreset and info logic.  The controller re-packs the scenarios only when the engine has packed
one since (``Engine.scenario_epoch``, one count per vehicle per reset).

:class:`ClosedLoop` is the user-facing form over the native vector env: ``step()`` returns what
``venv.step(controller.predict(obs)[0])`` returns, autoresets included.

>>> import gymnasium as gym, usv_gym
>>> venv = gym.make_vec(usv_gym.ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
>>> loop = ClosedLoop(venv, "mbc")
>>> obs, info = loop.reset(seed=0)
>>> obs, reward, terminated, truncated, info = loop.step()
>>> obs.shape, loop.action.shape
((4, 21), (4, 2))
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines import kernels as BK
from baselines.policy import ReferenceController
from usv_gym.core import Engine
from usv_gym.vector_env import UnderactuatedUSVVectorEnv

__all__ = ["FusedLoop", "ClosedLoop"]

_EMPTY2 = np.zeros((0, 2))


class FusedLoop:
    """A reference controller and an engine stepped together, one compiled call per period.

    :attr:`tau_ref` (N, 2) and :attr:`action` (N, 2, float32) are the controller's force and
    normalised action at the engine's current measurement; :meth:`sample` sets them (after a
    reset), :meth:`step` advances the engine one period and sets them for the new measurement.
    """

    def __init__(self, controller: ReferenceController, engine: Engine) -> None:
        if not isinstance(controller, ReferenceController):
            raise ValueError(f"FusedLoop needs a ReferenceController, got {controller!r}")
        if not isinstance(engine, Engine):
            raise ValueError(f"FusedLoop needs a usv_gym Engine, got {engine!r}")
        self.controller = controller
        self.engine = engine
        self.tau_ref: np.ndarray | None = None
        self.action: np.ndarray | None = None
        self._packed: tuple[int, Any] | None = None  # (engine's scenario epoch, controller's packed list)

    def sample(self, start: np.ndarray | None = None) -> None:
        """The controller's sample of the engine's current measurement (its ordinary step,
        restarting the vehicles in ``start``), without stepping the engine."""
        e = self.engine
        self.tau_ref, self.action = self.controller.sample(e.controller_input(), e.scenarios, start)

    def step(
        self,
        rngs: list[np.random.Generator],
        active: np.ndarray | None = None,
        residual: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One period: returns the engine's fresh ``(obs, rep)`` (as :meth:`Engine.step`).

        Without ``residual`` each vehicle applies the controller's :attr:`action`; with
        ``residual = (a, scale, caps, actuator_scale, presaturate)`` (arrays (N, 2), ``a``
        finite in [-1, 1]) it applies the residual composition on :attr:`tau_ref`
        (``sat(τ_ref + scale ∘ a)``, or ``sat(sat(τ_ref) + scale ∘ a)`` with ``presaturate``).
        """
        if self.tau_ref is None or self.action is None:
            raise RuntimeError("FusedLoop.sample() must run before the first step (after the reset)")
        e, c = self.engine, self.controller
        n = e.n
        # Resets may have changed scenarios; comparing N of them costs more than it is worth when
        # the engine has packed none since the controller last packed them.
        packed = self._packed
        if packed is None or packed[0] != e.scenario_epoch or packed[1] is not c.packed_scenarios:
            c.pack(e.scenarios)
            self._packed = (e.scenario_epoch, c.packed_scenarios)
        if c.has_user_references:  # user references at each vehicle's time after this period
            c.user_references(e.times_after_step(active), e.scenarios)
        act, obs, rep = e.prepare_step(rngs, active)
        if residual is None:
            mode, agent, res_scale, caps, act_scale = BK.MODE_CONTROLLER, _EMPTY2, _EMPTY2, _EMPTY2, _EMPTY2
        else:
            mode = BK.MODE_RESIDUAL_PRESATURATED if residual[4] else BK.MODE_RESIDUAL
            agent, res_scale, caps, act_scale = (np.ascontiguousarray(x, dtype=np.float64) for x in residual[:4])
        out = np.empty((n, BK.O_COLS))
        act_out = np.empty((n, 2), dtype=np.float32)
        ok = BK.closed_loop_step(  # type: ignore[call-arg]  # numba's Dispatcher declares no parameters
            mode, self.action, self.tau_ref, agent, res_scale, caps, act_scale,
            *e.kernel_args(), act, obs, rep, *c.kernel_args(), out, act_out, e.pairing,
        )  # fmt: skip
        if not ok:
            raise ValueError("the residual action must be finite")
        e.obs, e.rep = obs, rep
        c.record_output(out)
        self.tau_ref, self.action = out[:, BK.O_TAU : BK.O_TAU_END], act_out
        return obs, rep


def _controller(controller: Any, env: Any) -> ReferenceController:
    if isinstance(controller, ReferenceController):
        return controller
    if isinstance(controller, str):
        from baselines import CONTROLLERS

        key = controller.lower()
        if key not in CONTROLLERS:
            raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, got {controller!r}")
        return CONTROLLERS[key](env)
    if isinstance(controller, type) and issubclass(controller, ReferenceController):
        return controller(env)
    raise ValueError(f"controller must be a name, a ReferenceController class or instance, got {controller!r}")


class ClosedLoop:
    """A reference controller driving the native vector env, fused into one compiled call.

    ``step()`` returns exactly what ``venv.step(controller.predict(obs)[0])`` returns (the
    same autoresets, rewards and infos); :attr:`action` is the action applied on the last step.
    ``controller`` is ``"mbc"``, ``"annc"``, a ``ReferenceController`` class (built on ``venv``)
    or an instance reading ``venv``.
    """

    def __init__(self, venv: Any, controller: Any = "mbc") -> None:
        base = getattr(venv, "unwrapped", venv)
        if not isinstance(base, UnderactuatedUSVVectorEnv):
            raise ValueError(f"ClosedLoop needs the native vector env (gym.make_vec(..., vectorization_mode="
                             f"'vector_entry_point')), got {type(venv).__name__}")  # fmt: skip
        self.venv = base
        self.controller = _controller(controller, base)
        self.loop = FusedLoop(self.controller, base.engine)
        self.action: np.ndarray | None = None

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        obs, info = self.venv.reset(seed=seed, options=options)
        self.loop.sample(np.ones(self.venv.num_envs, dtype=np.bool_))
        return obs, info

    def step(self):
        if self.loop.tau_ref is None:
            raise RuntimeError("call reset() before step()")
        self.action = self.loop.action
        rngs = self.venv.rngs
        assert rngs is not None  # set by reset(), which tau_ref being set shows has run
        return self.venv.step_with(lambda active: self.loop.step(rngs, active))
