"""What an agent acts in: the residual wrappers (:mod:`agents.envs.residual`), the observation
augmentations of the agent format (:mod:`agents.envs.augmentations`: held decisions, the load
observer, the reference preview), the training mixes and shaping (:mod:`agents.envs.mixes`,
:mod:`agents.envs.build`), scenario files (:mod:`agents.envs.custom`) and the seed ranges
(:mod:`agents.envs.seeds`).

Importing it registers every augmentation kind (one module each, imported here).
"""

from agents.envs import held, observer, preview  # noqa: F401  (each registers its augmentation)
from agents.envs.build import EpisodeCost, ScenarioMix, VecShaping, draw_degraded, make_base_env, make_vec

__all__ = ["EpisodeCost", "ScenarioMix", "VecShaping", "draw_degraded", "make_base_env", "make_vec"]
