"""Train an SB3 agent on a bare or residual env from the YAML hyperparameters.

    python -m agents.training.train --algo sac --env UnderactuatedUSV-ResidualMBC-v0 --timesteps N --seed S --out DIR
    python -m agents.training.train --resume DIR [--timesteps TOTAL]

``DIR`` receives the agent in the pickle-free format of :mod:`agents.format` (``manifest.json``,
``policy.npz``, ``vecnormalize.npz``, ``reference_actions.npz``, ``meta.json``: command lines,
seed, algo, env id, timesteps, wall time, package versions, the resolved config),
``monitor/<rank>.monitor.csv`` (the env's own return and episode cost, for learning curves),
``progress*.csv`` and ``tb/`` (TensorBoard), and ``checkpoints/`` (SB3's model zip,
``VecNormalize`` statistics and, off-policy, the latest replay buffer; each written to a
temporary file, fsynced and renamed, the model last).  ``--resume DIR`` continues from the newest
intact checkpoint (saying which it skipped and why) with the saved run settings, keeping
``num_timesteps`` (``reset_num_timesteps=False``); ``--timesteps`` is then the new total.
Checkpoints are SB3 pickles: ``--resume`` is for your own run directories only.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecNormalize

from agents.envs import VecShaping, make_vec
from agents.envs import seeds as seeding
from agents.format import ALGO_CLASSES, META_FILE, atomic_write, save_agent, versions
from agents.policies.registry import make_residual_vec_env
from agents.training.config import ON_POLICY, AgentConfig, load_config
from usv_gym.cli import run_cli

__all__ = ["build_env", "build_model", "train", "main", "latest_checkpoint", "intact_checkpoint"]

RUN_FILE = "run.json"


def build_env(
    cfg: AgentConfig, *, seed: int, out: Path | None = None, resume: bool = False, vecnormalize: Path | None = None
):
    """The training vec env of ``cfg``: bare envs (scenario draws, episode cost, Monitor) ->
    ``ResidualVecEnv`` (residual ids) -> ``VecShaping`` (if configured) -> ``VecNormalize``."""
    ek = cfg.env_kwargs
    monitor_dir = None
    if out is not None:
        monitor_dir = str(out / "monitor")
        Path(monitor_dir).mkdir(parents=True, exist_ok=True)
    venv = make_vec(
        cfg.n_envs, monitor_dir=monitor_dir, monitor_append=resume, scenario=ek.scenario, mix=ek.mix,
        max_episode_steps=ek.max_episode_steps, terminate_on_violation=ek.terminate_on_violation,
    )  # fmt: skip
    venv.seed(seed)
    if cfg.controller is not None:
        venv = make_residual_vec_env(venv, cfg.controller, **ek.residual_kwargs())
    if cfg.shaping is not None:
        s = cfg.shaping
        venv = VecShaping(venv, margin_threshold=s.margin_threshold, margin_weight=s.margin_weight,
                          action_weight=s.action_weight, alive_bonus=s.alive_bonus)  # fmt: skip
    if vecnormalize is not None:
        venv = VecNormalize.load(str(vecnormalize), venv)
        venv.training = True
    elif cfg.normalize is not None:
        n = cfg.normalize
        gamma = dict(cfg.hyperparams).get("gamma", 0.99)
        venv = VecNormalize(venv, norm_obs=n.norm_obs, norm_reward=n.norm_reward, clip_obs=n.clip_obs,
                            clip_reward=n.clip_reward, gamma=gamma)  # fmt: skip
    return venv


def build_model(
    cfg: AgentConfig, venv, *, seed: int, tensorboard_log: str | None = None, algo_class=None, algo_kwargs=None
):
    """The SB3 model of ``cfg``; ``algo_class`` (a subclass of the algo's class, e.g.
    ``agents.training.lagrangian.LagrangianPPO``) with its extra constructor ``algo_kwargs`` if given."""
    cls = algo_class or ALGO_CLASSES[cfg.algo]
    return cls(
        cfg.policy, venv, seed=seed, device="cpu", verbose=0, policy_kwargs=cfg.policy_kwargs.to_sb3(),
        tensorboard_log=tensorboard_log, **cfg.algo_kwargs(), **(algo_kwargs or {}),
    )  # fmt: skip


_CKPT = re.compile(r"^model_(\d+)_steps\.zip$")


def latest_checkpoint(out: Path) -> tuple[int, Path] | None:
    """``(num_timesteps, path)`` of the newest ``checkpoints/model_<n>_steps.zip`` in ``out``."""
    ck = out / "checkpoints"
    found = [(int(m.group(1)), p) for p in ck.glob("model_*_steps.zip") if (m := _CKPT.match(p.name))]
    return max(found) if found else None


def _logger(out: Path, session: int):
    from stable_baselines3.common.logger import CSVOutputFormat, Logger, TensorBoardOutputFormat

    name = "progress.csv" if session == 0 else f"progress_resume{session}.csv"
    (out / "tb").mkdir(parents=True, exist_ok=True)
    return Logger(str(out), [CSVOutputFormat(str(out / name)), TensorBoardOutputFormat(str(out / "tb"))])


class ProgressReport(BaseCallback):
    """Every ``every`` timesteps and at the end, one line: the timesteps done, and the mean env
    return and episode cost (steps outside the bounds) of the last 100 finished episodes (SB3's
    ``ep_info_buffer``, filled by the ``Monitor`` of each env)."""

    def __init__(self, every: int, total: int, write: Callable[[str], None] = print) -> None:
        super().__init__()
        self.every, self.total, self.write = max(int(every), 1), int(total), write
        self._next = self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.write(self.line())
        return True

    def _on_training_end(self) -> None:
        self.write(self.line())

    def line(self) -> str:
        eps = list(self.model.ep_info_buffer or [])
        head = f"train: {self.num_timesteps}/{self.total} steps"
        if not eps:
            return f"{head}, no episode finished yet"
        ret = np.mean([e.get("env_return", e["r"]) for e in eps])
        cost = np.mean([e.get("episode_cost", np.nan) for e in eps])
        return f"{head}; last {len(eps)} episodes: env return {ret:.1f}, cost {cost:.1f} steps outside the bounds"


def _checkpoint_callback(cfg: AgentConfig, out: Path):
    import pickle

    from stable_baselines3.common.callbacks import CheckpointCallback

    class AtomicCheckpoint(CheckpointCallback):
        """SB3's checkpoint names, each file written atomically (temporary file, fsync, rename),
        the statistics and replay buffer before the model (a model file marks a complete
        checkpoint), and only the newest replay buffer kept (they are large)."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq != 0:
                return True
            ck = Path(self.save_path)
            ck.mkdir(parents=True, exist_ok=True)
            n = self.num_timesteps
            vn = self.model.get_vec_normalize_env()
            if self.save_vecnormalize and vn is not None:
                atomic_write(ck / f"model_vecnormalize_{n}_steps.pkl", lambda fh: pickle.dump(vn, fh))
            buffer = getattr(self.model, "replay_buffer", None)
            if self.save_replay_buffer and buffer is not None:
                path = ck / f"model_replay_buffer_{n}_steps.pkl"
                atomic_write(path, lambda fh: pickle.dump(buffer, fh, protocol=pickle.HIGHEST_PROTOCOL))
                for old in ck.glob("model_replay_buffer_*_steps.pkl"):
                    if old != path:
                        old.unlink()
            atomic_write(ck / f"model_{n}_steps.zip", lambda fh: self.model.save(fh))
            return True

    return AtomicCheckpoint(
        save_freq=max(cfg.checkpoint_freq // cfg.n_envs, 1), save_path=str(out / "checkpoints"), name_prefix="model",
        save_replay_buffer=cfg.algo not in ON_POLICY, save_vecnormalize=cfg.normalize is not None,
    )  # fmt: skip


def _checkpoint_problem(out: Path, steps: int, path: Path, cfg: AgentConfig, cls) -> str | None:
    """Why the checkpoint at ``steps`` cannot be resumed from (None: it is intact)."""
    import pickle

    if cfg.normalize is not None:
        vn = out / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl"
        if not vn.exists():
            return f"{vn.name} is missing (the run normalises observations; fresh statistics would change the policy)"
        try:
            with open(vn, "rb") as fh:
                stats = pickle.load(fh)  # the run's own checkpoint (see the module docstring)
        except Exception as exc:  # any failure means unreadable
            return f"{vn.name} cannot be read ({type(exc).__name__}: {exc})"
        if not isinstance(stats, VecNormalize):
            return f"{vn.name} does not hold VecNormalize statistics"
    try:
        cls.load(path, device="cpu")
    except Exception as exc:
        return f"{path.name} cannot be read ({type(exc).__name__}: {exc or 'truncated or empty'})"
    return None


def intact_checkpoint(out: Path, cfg: AgentConfig, cls, *, report=None) -> tuple[int, Path]:
    """``(num_timesteps, path)`` of the newest checkpoint that can be resumed from; each skipped
    one is reported (``report``, default stderr) with the reason.  ``ValueError`` if none."""
    report = report or (lambda msg: print(msg, file=sys.stderr))
    ck = out / "checkpoints"
    found = sorted(((int(m.group(1)), p) for p in ck.glob("model_*_steps.zip") if (m := _CKPT.match(p.name))),
                   reverse=True)  # fmt: skip
    if not found:
        raise ValueError(f"{out}: --resume needs a checkpoint in {ck}, found none")
    for k, (steps, path) in enumerate(found):
        problem = _checkpoint_problem(out, steps, path, cfg, cls)
        if problem is None:
            if k:
                report(f"{out}: resuming from the checkpoint at {steps} steps, the newest intact one")
            return steps, path
        report(f"{out}: skipping the checkpoint at {steps} steps: {problem}")
    raise ValueError(f"{out}: none of the {len(found)} checkpoints in {ck} is intact (see above); "
                     "start a new run with another --out")  # fmt: skip


def train(
    cfg: AgentConfig,
    *,
    seed: int,
    out: str | Path,
    resume: bool = False,
    progress_bar: bool = True,
    argv: list[str] | None = None,
    name: str | None = None,
    config_path: str | None = None,
    algo_class=None,
    algo_kwargs: dict[str, Any] | None = None,
    report_every: int | None = None,
) -> Path:
    """Train (or, with ``resume``, continue) ``cfg`` into ``out``; returns ``out``.  ``algo_class``
    and ``algo_kwargs``: see :func:`build_model` (a resumed run loads with that class).
    ``report_every``: print a :class:`ProgressReport` line every so many timesteps."""
    import torch

    torch.set_num_threads(1)
    seeding.check_train_seed(seed, cfg.n_envs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run_path = out / RUN_FILE
    sessions: list[dict[str, Any]] = []
    cls = algo_class or ALGO_CLASSES[cfg.algo]
    if resume:
        run = _read_run(run_path)
        sessions = run["sessions"]
        steps, ck_path = intact_checkpoint(out, cfg, cls)
        vn = out / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl"
        venv = build_env(cfg, seed=seed, out=out, resume=True, vecnormalize=vn if cfg.normalize is not None else None)
        model = cls.load(ck_path, env=venv, device="cpu")
        rb = out / "checkpoints" / f"model_replay_buffer_{steps}_steps.pkl"
        if hasattr(model, "load_replay_buffer"):
            try:
                model.load_replay_buffer(rb)
            except Exception as exc:  # a missing or unreadable buffer: said, then an empty one
                print(f"{out}: no usable replay buffer for the checkpoint at {steps} steps ({type(exc).__name__}); "
                      "continuing with an empty buffer", file=sys.stderr)  # fmt: skip
    else:
        venv = build_env(cfg, seed=seed, out=out)
        model = build_model(cfg, venv, seed=seed, algo_class=algo_class, algo_kwargs=algo_kwargs)
    start_steps = int(model.num_timesteps)
    model.set_logger(_logger(out, len(sessions)))
    remaining = cfg.n_timesteps - start_steps
    session = {
        "argv": list(argv or sys.argv),
        "from_timesteps": start_steps,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    sessions.append(session)
    run_path.write_text(json.dumps({"algo": cfg.algo, "env_id": cfg.env_id, "seed": seed, "name": name,
                                    "config_path": config_path, "config": cfg.to_dict(), "sessions": sessions},
                                   indent=2, default=str))  # fmt: skip
    t0 = time.perf_counter()
    if remaining > 0:
        import warnings

        from tqdm import TqdmExperimentalWarning

        warnings.filterwarnings("ignore", category=TqdmExperimentalWarning)  # SB3's bar is tqdm.rich
        callbacks: list[BaseCallback] = [_checkpoint_callback(cfg, out)]
        if report_every:
            callbacks.append(ProgressReport(report_every, cfg.n_timesteps))
        model.learn(
            total_timesteps=remaining, callback=CallbackList(callbacks), progress_bar=progress_bar,
            reset_num_timesteps=not resume, tb_log_name=cfg.algo,
        )  # fmt: skip
    session["wall_time_s"] = time.perf_counter() - t0
    session["to_timesteps"] = int(model.num_timesteps)
    ek = cfg.env_kwargs
    meta = {
        "name": name or out.name,
        "algo": cfg.algo,
        "algo_class": f"{cls.__module__}.{cls.__qualname__}",
        "env_id": cfg.env_id,
        "controller": cfg.controller,
        "residual_kwargs": ek.residual_kwargs() if cfg.controller else {},
        "seed": seed,
        "train_seeds": [seed, seed + cfg.n_envs - 1],
        "eval_seed_range": [seeding.EVAL_SEEDS.start, seeding.EVAL_SEEDS.stop],
        "timesteps": cfg.n_timesteps,
        "num_timesteps": int(model.num_timesteps),
        "wall_time_s": sum(s.get("wall_time_s", 0.0) for s in sessions),
        "command": [shlex.join(s["argv"]) for s in sessions],
        "sessions": sessions,
        "versions": versions(),
        "config_path": config_path,
        "config": cfg.to_dict(),
        "training_distribution": ek.mix or ek.scenario,
        "torch_threads": 1,
    }
    save_agent(model, out, meta=meta)
    run_path.write_text(json.dumps({**json.loads(run_path.read_text()), "sessions": sessions}, indent=2, default=str))
    model.get_env().close()
    model.logger.close()  # flush and close progress.csv and the TensorBoard writer
    return out


def _parser() -> argparse.ArgumentParser:
    from agents.training.arguments import train_parser

    return train_parser()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    full_argv = ["python", "-m", "agents.training.train", *(sys.argv[1:] if argv is None else argv)]
    if args.resume is not None:
        run_file = args.resume / RUN_FILE
        if not run_file.exists():
            raise SystemExit(
                f"--resume {args.resume}: no {RUN_FILE} there (not a directory written by agents.training.train)"
            )
        run = _read_run(run_file)
        algo, env_id, seed = run["algo"], run["env_id"], run["seed"]
        for flag, given, saved in (("--algo", args.algo, algo), ("--env", args.env, env_id)):
            if given is not None and given != saved:
                raise SystemExit(f"--resume {args.resume}: {flag} {given} differs from the saved run's {saved}")
        cfg = load_config(algo, env_id, run.get("config_path"))
        target = args.timesteps or run["config"]["n_timesteps"]
        cfg = with_timesteps(cfg, target)
        out = args.out or args.resume
        if Path(out).resolve() != args.resume.resolve():
            raise SystemExit("--resume continues in place; omit --out or give the same directory")
        train(cfg, seed=seed, out=out, resume=True, progress_bar=not args.no_progress, argv=full_argv,
              name=run.get("name"), config_path=run.get("config_path"), report_every=_every(cfg))  # fmt: skip
        _saved(Path(out))
        return 0
    if args.algo is None or args.env is None or args.out is None:
        raise SystemExit("--algo, --env and --out are required (or --resume DIR)")
    cfg = load_config(args.algo, args.env, args.config)
    if args.timesteps is not None:
        cfg = with_timesteps(cfg, args.timesteps)
    if (args.out / META_FILE).exists() or (args.out / RUN_FILE).exists():
        raise SystemExit(f"{args.out} already holds a run; use --resume {args.out} or another --out")
    train(cfg, seed=args.seed, out=args.out, progress_bar=not args.no_progress, argv=full_argv, name=args.name,
          config_path=None if args.config is None else str(args.config), report_every=_every(cfg))  # fmt: skip
    _saved(args.out)
    return 0


def _every(cfg: AgentConfig) -> int:
    """Ten progress lines a run (and none more often than every 1000 steps)."""
    return max(cfg.n_timesteps // 10, 1000)


def _saved(out: Path) -> None:
    print(f"train: saved the agent to {out}; evaluate it with: usv-benchmark --out {out}/benchmark --agents {out} "
          "--suite tiny --episodes 3")  # fmt: skip


def _read_run(path: Path) -> dict[str, Any]:
    """``run.json``, or a ``ValueError`` naming the file and what is wrong with it."""
    try:
        run = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot be read as JSON ({exc})") from None
    missing = [k for k in ("algo", "env_id", "seed", "sessions", "config") if not isinstance(run, dict) or k not in run]
    if missing:
        raise ValueError(f"{path}: fields {missing} are missing (not a run written by agents.training.train?)")
    return run


def with_timesteps(cfg: AgentConfig, n: int) -> AgentConfig:
    import dataclasses

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"--timesteps must be a positive integer, got {n!r}")
    return dataclasses.replace(cfg, n_timesteps=n)


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.training.train")


if __name__ == "__main__":
    sys.exit(cli())
