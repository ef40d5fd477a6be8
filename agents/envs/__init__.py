"""What an agent acts in: the residual wrappers (:mod:`agents.envs.residual`), the observation
augmentations of the agent format (:mod:`agents.envs.augmentations`: held decisions, the load
observer, the reference preview), the training mixes and shaping (:mod:`agents.envs.mixes`,
:mod:`agents.envs.build`), scenario files (:mod:`agents.envs.custom`) and the seed ranges
(:mod:`agents.envs.seeds`).

The names below come from :mod:`agents.envs.build` on first use, and the augmentation kinds
register where one is first looked up (:func:`agents.envs.augmentations.kinds`): both wrap
Stable-Baselines3 envs, and importing the package (for its seeds or mixes, as every command
line's ``--help`` does) must not import Stable-Baselines3 and torch.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["EpisodeCost", "ScenarioMix", "VecShaping", "draw_degraded", "make_base_env", "make_eval_venv", "make_vec"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("agents.envs.build"), name)
    raise AttributeError(f"module 'agents.envs' has no attribute {name!r}")
