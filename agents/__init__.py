"""Learned control of the underactuated USV: agents, from what they are on disk to how studies
run, in layers that import only downward:

====================  ===========================================================================
``agents.format``     the pickle-free agent files (manifest, hashes, weights, provenance)
``agents.envs``       what an agent acts in: residual wrappers, observation augmentations,
                      training mixes and shaping, scenario files, seed ranges
``agents.policies``   agents as policies and controllers: loading, agent-as-controller, the
                      controller registry
``agents.training``   SB3 training and its configuration, Lagrangian PPO, DAgger, SB3's own files
``agents.evaluation`` evaluation, statistics, the benchmark, the generalisation suite
``agents.lab``        experiment drivers: sweeps, targets, teacher timing
====================  ===========================================================================

``training`` and ``evaluation`` stand side by side (neither imports the other).

Importing the package registers the residual env ids (and ``UnderactuatedUSV-v0`` through
``usv_gym``):

* ``UnderactuatedUSV-ResidualMBC-v0``: :class:`agents.envs.residual.ResidualWrapper` around MBC;
* ``UnderactuatedUSV-ResidualANNC-v0``: the same around ANNC;
* ``UnderactuatedUSV-ResidualAgent-v0``: the same around a trained agent, given as
  ``controller_kwargs={"path": DIR}`` (:class:`agents.policies.AgentController`).

All take the keyword arguments of :func:`agents.policies.registry.make_residual_env` (``scenario``,
``scale``, ``saturation``, ``controller_kwargs`` and any env argument).
"""

from __future__ import annotations

import importlib.util

from gymnasium.envs.registration import register, registry

import usv_gym


def _missing(modules: tuple[str, ...]) -> list[str]:
    out = []
    for name in modules:
        try:
            if importlib.util.find_spec(name) is None:
                out.append(name)
        except ImportError:
            out.append(name)
    return out


_NEEDED = _missing(("torch", "stable_baselines3", "sb3_contrib", "pydantic", "yaml"))
if _NEEDED:  # say so at once, not as a ModuleNotFoundError deep in a CLI
    raise ImportError(
        f"agents needs the rl extra ({', '.join(_NEEDED)} not installed): pip install 'usv-gym[rl]' "
        "(the environment and the paper's controllers, usv_gym and baselines, need none of it)"
    )

RESIDUAL_MBC_ID = "UnderactuatedUSV-ResidualMBC-v0"
RESIDUAL_ANNC_ID = "UnderactuatedUSV-ResidualANNC-v0"
RESIDUAL_AGENT_ID = "UnderactuatedUSV-ResidualAgent-v0"
#: Env id -> reference controller of its residual wrapper (None: the bare env).
ENV_CONTROLLERS: dict[str, str | None] = {usv_gym.ENV_ID: None, RESIDUAL_MBC_ID: "mbc", RESIDUAL_ANNC_ID: "annc",
                                          RESIDUAL_AGENT_ID: "agent"}  # fmt: skip

for _id, _ctrl in ((RESIDUAL_MBC_ID, "mbc"), (RESIDUAL_ANNC_ID, "annc"), (RESIDUAL_AGENT_ID, "agent")):
    if _id not in registry:
        # No max_episode_steps here: the inner env carries the scenario's own time limit.
        register(id=_id, entry_point="agents.policies.registry:make_residual_env", kwargs={"controller": _ctrl})

__all__ = ["RESIDUAL_MBC_ID", "RESIDUAL_ANNC_ID", "RESIDUAL_AGENT_ID", "ENV_CONTROLLERS"]
