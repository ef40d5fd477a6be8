"""usv-gym: a Gymnasium environment for tracking control of the underactuated CyberShip II
under prescribed-performance constraints (Dai, He and Lin, 2019).

Importing the package registers ``UnderactuatedUSV-v0``.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from usv_gym._cache import NUMBA_CACHE_DIR  # first: before any kernel is decorated
from usv_gym.bounds import PAPER_BOUNDS, PerformanceBounds
from usv_gym.core import OBS_LAYOUT, ControllerInput, RewardWeights
from usv_gym.disturbances import (
    ConstantDisturbance,
    GaussMarkovDisturbance,
    NoDisturbance,
    PaperDisturbance,
    WaveDisturbance,
)
from usv_gym.params import PAPER_TABLE1, SKJETNE_2004, VesselParams
from usv_gym.references import Circle, FigureEight, FixedPoint, PaperLineEllipse, StraightLine, UserReference
from usv_gym.safety import SafetyGymnasiumEnv, SafetyGymnasiumVectorEnv
from usv_gym.scenarios import SCENARIOS, Actuator, Scenario, ScenarioSampler, SensorNoise, get_scenario

__version__ = "0.1.0"
ENV_ID = "UnderactuatedUSV-v0"
#: Episode length of the paper's scenario: 80 s at the default period of 0.02 s.  The
#: registration sets no step limit: every env truncates itself at its scenario's horizon
#: (``Scenario.horizon_steps``), so ``gym.make(ENV_ID, dt=0.01)`` runs the whole 80 s.
MAX_EPISODE_STEPS = 4000

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="usv_gym.env:UnderactuatedUSVEnv",
        vector_entry_point="usv_gym.vector_env:UnderactuatedUSVVectorEnv",
    )


def make(scenario: str | Scenario = "paper", **kwargs):
    """``gym.make(ENV_ID, ...)`` with ``max_episode_steps`` set to the scenario's horizon, and
    :class:`usv_gym.env.EpisodeGuard` outermost: ``step()`` after any episode end, a truncation
    by the time limit included, raises ``ResetNeeded``."""
    import gymnasium as gym

    from usv_gym.env import EpisodeGuard

    overrides = {k: v for k, v in kwargs.items() if k in Scenario.__dataclass_fields__}
    steps = get_scenario(scenario, **overrides).horizon_steps
    kwargs.setdefault("max_episode_steps", steps)
    return EpisodeGuard(gym.make(ENV_ID, scenario=scenario, **kwargs))


def make_sb3_vec(num_envs: int, *, seed: int | None = None, **kwargs):
    """The native vector env as a Stable-Baselines3 ``VecEnv`` (see :mod:`usv_gym.sb3_vec`)."""
    try:  # Stable-Baselines3 is an optional extra
        from usv_gym.sb3_vec import make_sb3_vec as _make
    except ModuleNotFoundError as exc:
        if exc.name is None or not exc.name.startswith("stable_baselines3"):
            raise
        from usv_gym.cli import MissingExtra

        raise MissingExtra("usv_gym.make_sb3_vec needs Stable-Baselines3: pip install 'usv-gym[rl]'") from None

    return _make(num_envs, seed=seed, **kwargs)


__all__ = [
    "NUMBA_CACHE_DIR",
    "make_sb3_vec",
    "ENV_ID", "MAX_EPISODE_STEPS", "make", "VesselParams", "PAPER_TABLE1", "SKJETNE_2004",
    "PerformanceBounds", "PAPER_BOUNDS", "Scenario", "ScenarioSampler", "SensorNoise", "Actuator",
    "get_scenario", "SCENARIOS", "RewardWeights", "ControllerInput", "OBS_LAYOUT",
    "NoDisturbance", "PaperDisturbance", "ConstantDisturbance", "GaussMarkovDisturbance",
    "WaveDisturbance", "PaperLineEllipse", "StraightLine", "Circle", "FigureEight", "FixedPoint",
    "UserReference", "SafetyGymnasiumEnv", "SafetyGymnasiumVectorEnv",
]  # fmt: skip
