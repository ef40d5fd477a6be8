"""Offline datasets: a policy's episodes on the bare ``UnderactuatedUSV-v0`` as a Minari dataset.

Each episode is recorded on the bare env, under every wrapper a trained agent adds (residual
composition, augmentations, normalisation): the observations are the env's own, the actions are
what the env was given (for a residual agent, the composed action), and the rewards,
terminations and truncations are the env's.  The env never terminates on a violation (as in the
evaluation), so an episode runs to its horizon (or ``max_steps``) and its constraint record is
whole.  Every ``info`` key of the env is kept per step, the reset's first (as Minari does: one
entry more than the actions): ``margin``, ``violation``, ``cost``, ``error``, ``z``, ``tau``,
``bounds``, ``state``, ``measurement``, ``reference``, the reward terms, ``t`` and ``fault``
(empty when there is none).  The dataset's metadata holds the env spec (the scenario by name),
each episode's seed, and a ``usv_gym`` record: policy, scenario, seeds, step cap and versions.

.. code-block:: bash

    usv-dataset --policy mbc --scenario paper --episodes 20 --out usv/paper/mbc-v0

.. code-block:: python

    import minari
    ds = minari.load_dataset("usv/paper/mbc-v0")
    ep = ds[0]; ep.observations, ep.actions, ep.infos["margin"], ep.infos["violation"]
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import usv_gym
from agents.evaluation.arguments import check_episode_args, dataset_parser
from agents.evaluation.enjoy import policy_and_scenario
from agents.evaluation.evaluate import as_policy_spec, run_episodes
from usv_gym.cli import MissingExtra, run_cli
from usv_gym.scenarios import SCENARIOS, Scenario, get_scenario

__all__ = ["EpisodeRecorder", "collect_episodes", "write_dataset", "dataset_target", "main", "cli"]

#: Minari's dataset ids: ``(namespace/)(env_name/)dataset_name-v(version)``.
_ID = re.compile(r"^[A-Za-z0-9_.\-]+(/[A-Za-z0-9_.\-]+)*-v\d+$")


def _need_minari() -> Any:
    try:
        import minari
    except ImportError:
        raise MissingExtra("offline datasets need Minari: pip install 'usv-gym[data]'") from None
    return minari


def _plain(value: Any) -> Any:
    """An info value as Minari stores it: arrays copied (the env's are views of its report row),
    a missing fault as ``""`` so that the column is all strings."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return np.array(value, copy=True)
    return "" if value is None else value


class EpisodeRecorder(gym.Wrapper):
    """Records the first episode of the bare env it wraps: its seed, observations, actions,
    rewards, terminations, truncations and infos.  What the env does after that episode (the vec
    env resets a finished env while the others run on) is not recorded."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seed: int | None = None
        self.observations: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.terminations: list[bool] = []
        self.truncations: list[bool] = []
        self.infos: list[dict[str, Any]] = []
        self.done = False
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        if not self._started:
            self._started = True
            self.seed = seed
            self.observations.append(np.array(obs, copy=True))
            self.infos.append(_plain(dict(info)))
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._started and not self.done:
            self.actions.append(np.array(action, copy=True))
            self.observations.append(np.array(obs, copy=True))
            self.rewards.append(float(reward))
            self.terminations.append(bool(terminated))
            self.truncations.append(bool(truncated))
            self.infos.append(_plain(dict(info)))
            self.done = terminated or truncated
        return obs, reward, terminated, truncated, info

    def buffer(self, episode_id: int) -> Any:
        """The episode as Minari's ``EpisodeBuffer`` (infos as one array per key)."""
        from minari.data_collector import EpisodeBuffer

        if not self.done:
            raise RuntimeError("the episode has not ended")

        def stack(rows: list[Any]) -> Any:
            if isinstance(rows[0], dict):
                return {k: stack([r[k] for r in rows]) for k in rows[0]}
            return rows if isinstance(rows[0], str) else np.asarray(rows)

        return EpisodeBuffer(
            id=episode_id,
            seed=self.seed,
            observations=np.asarray(self.observations),
            actions=np.asarray(self.actions),
            rewards=list(self.rewards),
            terminations=list(self.terminations),
            truncations=list(self.truncations),
            infos=stack(self.infos),
        )


def collect_episodes(
    policy: Any, scenario: str | Scenario, seeds: Sequence[int], *, max_steps: int | None = None
) -> list[EpisodeRecorder]:
    """One recorded episode of ``policy`` per seed (consecutive) on ``scenario``, as one batch
    (:func:`agents.evaluation.evaluate.run_episodes`): the episodes of
    :func:`agents.evaluation.evaluate.evaluate`, step for step."""
    recorders: list[EpisodeRecorder] = []

    def wrap(i: int, env: gym.Env) -> gym.Env:
        recorders.append(EpisodeRecorder(env))
        return recorders[-1]

    seeds = [int(s) for s in seeds]
    run_episodes(policy, [scenario] * len(seeds), seeds, max_steps=max_steps, wrap=wrap)
    return recorders


def env_spec(scenario: str | Scenario, max_steps: int | None = None) -> gym.envs.registration.EnvSpec:
    """The spec of the bare env the episodes ran in: ``gym.make(spec)`` rebuilds it (the scenario
    by name, no termination on a violation, the episode's step cap)."""
    scen = get_scenario(scenario)
    if scen.name not in SCENARIOS or get_scenario(scen.name) != scen:
        raise ValueError(f"scenario {scen.name!r} is not a registered scenario: a dataset's env spec names its "
                         "scenario, so that the env can be rebuilt from it; choose one of "
                         f"{sorted(SCENARIOS)}")  # fmt: skip
    steps = scen.horizon_steps if max_steps is None else min(int(max_steps), scen.horizon_steps)
    return dataclasses.replace(gym.spec(usv_gym.ENV_ID), kwargs={"scenario": scen.name,
                               "terminate_on_violation": False}, max_episode_steps=steps)  # fmt: skip


def dataset_target(out: str | Path) -> tuple[Path | None, str]:
    """``(datasets_path, dataset_id)`` of ``--out``: a dataset id (``usv/paper/mbc-v0``, under
    Minari's own datasets path: ``None``), or a path (absolute, ``./``, ``../`` or ``~``) whose
    parent is the datasets path and whose name is the id."""
    text = str(out)
    if isinstance(out, Path) or text.startswith(("/", "./", "../", "~")):
        path = Path(text).expanduser().absolute()
        dataset_id, root = path.name, path.parent
    else:
        dataset_id, root = text, None
    if not _ID.match(dataset_id):
        raise ValueError(f"--out {text}: {dataset_id!r} is not a Minari dataset id; it must end in -v<version>, "
                         "e.g. usv/paper/mbc-v0 or ./datasets/mbc-paper-v0")  # fmt: skip
    return root, dataset_id


@contextlib.contextmanager
def _datasets_path(root: Path | None) -> Iterator[None]:
    """Minari reads where its datasets live from ``MINARI_DATASETS_PATH`` at each call."""
    if root is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def write_dataset(
    policy: Any,
    scenario: str | Scenario,
    seeds: Sequence[int],
    out: str | Path,
    *,
    max_steps: int | None = None,
    author: str | None = None,
) -> Any:
    """The episodes of ``policy`` on ``scenario``, one per seed (consecutive), as the Minari
    dataset ``out`` (see :func:`dataset_target`); returns the ``minari.MinariDataset``.

    Parameters
    ----------
    policy
        ``"mbc"``, ``"annc"``, ``"nmpc"``, an agent directory, a shipped agent's name, or anything
        :func:`agents.evaluation.evaluate.as_policy_spec` takes.
    scenario
        A registered scenario (by name, or its ``Scenario``): the env spec names it.
    seeds
        Consecutive seeds, one episode each.
    out
        A dataset id, or a path whose name is the id.
    max_steps
        Cap on the steps per episode.
    author
        The dataset's author (Minari metadata).

    Raises
    ------
    usv_gym.cli.MissingExtra
        Minari is not installed (``pip install 'usv-gym[data]'``).
    ValueError
        A bad id, an existing dataset, an unregistered scenario, bad seeds.
    """
    minari = _need_minari()
    spec = as_policy_spec(policy)
    scen = get_scenario(scenario)
    seeds = [int(s) for s in seeds]
    root, dataset_id = dataset_target(out)
    env = env_spec(scen, max_steps)
    with _datasets_path(root):
        from minari.storage import get_dataset_path

        if get_dataset_path(dataset_id).exists():  # before the episodes, not after them
            raise ValueError(f"--out {out}: a Minari dataset {dataset_id!r} already exists at "
                             f"{get_dataset_path(dataset_id)}; choose another id or version")  # fmt: skip
    recorders = collect_episodes(spec, scen, seeds, max_steps=max_steps)
    buffers = [r.buffer(k) for k, r in enumerate(recorders)]
    record = {
        "policy": spec.name,
        "policy_kind": spec.kind,
        "policy_path": spec.path,  # a trained agent's directory (None for a controller)
        "controller": spec.controller,  # the controller, or a residual agent's base
        "scenario": scen.name,
        "seeds": seeds,
        "max_steps": max_steps,
        "terminate_on_violation": False,
        "info_keys": sorted(recorders[0].infos[0]),
        "versions": _versions(minari),
    }
    with _datasets_path(root), warnings.catch_warnings():
        # Minari warns about every metadata field left empty (e-mail, permalink): noise for a dataset made here
        warnings.filterwarnings("ignore", message=r"`\w+` is set to None", category=UserWarning)
        dataset = minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env,
            eval_env=env,
            algorithm_name=spec.name,
            author=author,
            description=f"{spec.name} on the {scen.name} scenario of {usv_gym.ENV_ID}: {len(seeds)} episode(s), "
            f"seeds {seeds[0]}..{seeds[-1]}, never terminated on a violation; infos hold every info key of the "
            "env per step (margin, violation, cost, ...), the reset's first",
            requirements=["usv-gym"],
        )
        dataset.storage.update_metadata({"usv_gym": record})
    return dataset


def _versions(minari: Any) -> dict[str, str]:
    return {"usv_gym": usv_gym.__version__, "gymnasium": gym.__version__, "numpy": np.__version__,
            "minari": minari.__version__}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = dataset_parser().parse_args(argv)
    check_episode_args(args)
    _need_minari()  # before the episodes, not after them
    spec, scenario = policy_and_scenario(args.policy, args.scenario)
    seeds = list(range(args.seed, args.seed + args.episodes))
    dataset = write_dataset(spec, scenario, seeds, args.out, max_steps=args.max_steps, author=args.author)
    root, dataset_id = dataset_target(args.out)
    where = "" if root is None else f"MINARI_DATASETS_PATH={root} "
    print(f"{dataset_id}: {dataset.total_episodes} episode(s), {dataset.total_steps} steps of {spec.name} on "
          f"{scenario.name} (seeds {seeds[0]}..{seeds[-1]}); load it with "
          f"{where}minari.load_dataset({dataset_id!r})")  # fmt: skip
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="usv-dataset")


if __name__ == "__main__":
    sys.exit(cli())
