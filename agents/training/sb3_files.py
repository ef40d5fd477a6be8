"""Stable-Baselines3's own files, for files you made yourself: ``model.zip`` and
``vecnormalize.pkl`` are pickles, and reading one runs whatever code it contains.

:func:`load_sb3_agent` loads such a directory (training checkpoints, a run's own save),
:func:`convert_sb3_agent` rewrites it in the pickle-free format of :mod:`agents.format`, and the
command line checks or converts agent directories::

    usv-agent verify DIR [DIR ...]
    usv-agent convert SRC [--out DIR] --trust
"""

from __future__ import annotations

import pickle
import shutil
import sys
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from agents.envs import augmentations as aug
from agents.format import (
    ALGO_CLASSES,
    BASE_DIR,
    CONTROLLER_OF,
    MANIFEST_FILE,
    META_FILE,
    SB3_MODEL_FILE,
    SB3_VECNORM_FILE,
    AgentFileError,
    read_meta,
    write_agent,
)
from agents.format.manifest import V1_AUGMENTATION_FIELDS, _Reader
from agents.policies.load import check_spaces, verify_agent, wrap_env
from agents.training.lagrangian import LagrangianPPO
from usv_gym.cli import run_cli

__all__ = ["EXTENDED_CLASSES", "model_class", "load_sb3_agent", "convert_sb3_agent", "main", "cli"]

#: Algorithm classes built on SB3's, recorded in ``meta.json`` as ``algo_class`` by
#: :mod:`agents.training.train` (their policies are the base algorithm's, so the pickle-free
#: format stores them as that algo).  ``agents.lagrangian.LagrangianPPO`` is the name runs
#: recorded before the class moved.
EXTENDED_CLASSES: dict[str, type[BaseAlgorithm]] = {
    "agents.training.lagrangian.LagrangianPPO": LagrangianPPO,
    "agents.lagrangian.LagrangianPPO": LagrangianPPO,
}


def model_class(meta: dict[str, Any]) -> type[BaseAlgorithm]:
    """The class that loads the SB3 model of ``meta``: an extended class (``algo_class``) or the algo's."""
    return EXTENDED_CLASSES.get(meta.get("algo_class", "")) or ALGO_CLASSES[meta["algo"]]


def _meta_augmentations(meta: dict[str, Any], where: Path) -> list[aug.Augmentation]:
    """A run's augmentations from its ``meta.json`` (``augmentations``, or version 1's fields)."""
    items = list(meta.get("augmentations") or [])
    fields = [f"augmentations[{i}]" for i in range(len(items))]
    for field, (kind, key) in V1_AUGMENTATION_FIELDS.items():
        if meta.get(field) is not None and not (field == "action_hold" and meta[field] == 1):
            items.append({"kind": kind, key: meta[field]})
            fields.append(field)
    try:
        return aug.parse(items, fields)
    except ValueError as exc:
        raise AgentFileError(f"{where}: field {exc}") from None


def load_sb3_agent(
    path: str | Path, venv: VecEnv, *, training: bool = False, attach: bool = False
) -> tuple[BaseAlgorithm, VecEnv]:
    """**Trusted files only**: an agent saved in Stable-Baselines3's own format (``model.zip``,
    ``vecnormalize.pkl``, ``meta.json``).  Both files are pickles: loading them executes whatever
    code they contain.  A missing ``vecnormalize.pkl`` is an error when ``meta.json``'s config
    says the agent was trained with normalisation."""
    path = Path(path)
    meta = read_meta(path)
    r = _Reader(path / META_FILE, meta)
    algo = r.get("algo", str)
    if algo not in ALGO_CLASSES:
        r.fail("algo", f"must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    env_id = r.get("env_id", str, optional=True)
    controller = r.get("controller", str, optional=True)
    if env_id is not None and (env_id not in CONTROLLER_OF or CONTROLLER_OF[env_id] != controller):
        r.fail("env_id", f"= {env_id!r} with controller {controller!r} is not one of the project's agents")
    model_file = path / SB3_MODEL_FILE  # a fixed name inside the directory, never a path from a file
    if not model_file.is_file():
        raise AgentFileError(f"{model_file}: file is missing")
    cls = model_class(meta)
    try:
        model = cls.load(model_file, device="cpu")
    except Exception as exc:  # any failure of SB3's reader is a bad file here
        raise AgentFileError(
            f"{model_file}: cannot be loaded by Stable-Baselines3 ({type(exc).__name__}: {exc})"
        ) from None
    augmentations = _meta_augmentations(meta, path / META_FILE)
    env = wrap_env(path, {"controller": controller, "residual_kwargs": meta.get("residual_kwargs") or {}}, venv,
                   augmentations)  # fmt: skip
    check_spaces(str(path), model.observation_space, model.action_space, env)
    vn_file = path / SB3_VECNORM_FILE
    normalized = (meta.get("config") or {}).get("normalize") is not None
    if vn_file.exists():
        try:
            env = VecNormalize.load(str(vn_file), env)
        except Exception as exc:
            raise AgentFileError(f"{vn_file}: cannot be loaded ({type(exc).__name__}: {exc})") from None
        env.training = training
        if not training:
            env.norm_reward = False
    elif normalized:
        raise AgentFileError(
            f"{vn_file}: file is missing, but {META_FILE} field 'config.normalize' says the agent "
            "was trained with normalisation (without it the policy would see other inputs)"
        )
    if attach:
        return cls.load(model_file, env=env, device="cpu"), env
    return aug.wrap_policy(model, augmentations), env


def convert_sb3_agent(src: str | Path, out: str | Path | None = None, *, trust: bool = False) -> Path:
    """Rewrite a trusted Stable-Baselines3 agent directory in the pickle-free format (into ``out``,
    default ``src`` itself, whose ``model.zip`` and ``vecnormalize.pkl`` are then removed).
    ``trust=True`` is required: reading the SB3 files executes whatever code they contain."""
    if not trust:
        raise ValueError(
            "converting reads Stable-Baselines3 pickles, which run code: pass trust=True (only for "
            "files you made yourself)"
        )
    src = Path(src)
    out = src if out is None else Path(out)
    meta = read_meta(src)
    algo = meta.get("algo")
    if algo not in ALGO_CLASSES:
        raise AgentFileError(f"{src / META_FILE}: field 'algo' must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    model = model_class(meta).load(src / SB3_MODEL_FILE, device="cpu")
    vn = None
    if (src / SB3_VECNORM_FILE).exists():
        with open(src / SB3_VECNORM_FILE, "rb") as fh:
            vn = pickle.load(fh)  # trusted by the caller, said above
    elif (meta.get("config") or {}).get("normalize") is not None:
        raise AgentFileError(f"{src / SB3_VECNORM_FILE}: file is missing, but the agent was trained with normalisation")
    if out != src:
        out.mkdir(parents=True, exist_ok=True)
        for f in src.iterdir():
            if f.is_file() and f.name not in (SB3_MODEL_FILE, SB3_VECNORM_FILE, MANIFEST_FILE):
                shutil.copy2(f, out / f.name)
        if (src / BASE_DIR).is_dir():  # a residual agent's base travels with it
            shutil.copytree(src / BASE_DIR, out / BASE_DIR, dirs_exist_ok=True)
    write_agent(out, algo=algo, policy=model.policy, vecnormalize=vn, meta=meta)
    if out == src:
        (src / SB3_MODEL_FILE).unlink()
        (src / SB3_VECNORM_FILE).unlink(missing_ok=True)
    return out


def main(argv: list[str] | None = None) -> int:
    from agents.training.arguments import agent_parser

    p = agent_parser()
    args = p.parse_args(argv)
    if args.cmd == "verify":
        for d in args.dirs:
            m = verify_agent(d)
            print(f"{d}: ok ({m['algo']} on {m['env_id']}, {len(m['files'])} files verified)")
        return 0
    if not args.trust:
        raise SystemExit("convert reads pickles, which run code: add --trust if you made these files yourself")
    print(f"wrote {convert_sb3_agent(args.src, args.out, trust=True)}")
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="usv-agent")


if __name__ == "__main__":
    sys.exit(cli())
