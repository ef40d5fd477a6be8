"""Sweeps: training over seeds x configurations and their evaluation, as Ray tasks, resumable.

    python -m agents.lab.sweep experiments/sweeps/main.yml --out runs/main [--address ADDR] [--workers N]
                           [--only-train | --only-eval] [--families F ...] [--results DIR]
    python -m agents.lab.sweep experiments/sweeps/main.yml --out runs/main --collect results/sweep-main
    python -m agents.lab.sweep experiments/sweeps/main.yml --out runs/main --ship agents/trained

A sweep file (YAML, read by :func:`agents.envs.yaml_files.load_yaml` into :class:`SweepSpec`)::

    name: main
    seeds: [1000, 2000, 3000, 4000, 5000]      # training seeds (run s seeds its envs s, s+1, ...)
    families:
      - name: ppo-residual-mbc-mix
        kind: sb3                               # sb3 | lagppo | dagger (agents.training.imitation)
        algo: ppo
        env: UnderactuatedUSV-ResidualMBC-v0
        config: ppo-lab.yml                     # rl-zoo layout, relative to this file; default
                                                # agents/training/hyperparams/<algo>.yml
        timesteps: 1000000                      # optional override of n_timesteps
        options: {}                             # lagppo: cost_budget, lambda_lr, ...; dagger: expert, ...
        scenarios: [cybership-lab, lab-fast]    # optional: this family's evaluation scenarios
    evaluation:
      scenarios: [paper, paper-saturated, cybership-lab]   # benchmark scenarios or suite cases
      episodes: 10                              # evaluation seeds 10^9 + k, the same for every run
      baselines: [mbc, annc]
      max_steps: null

Layout under ``--out``: ``runs/<family>/seed-<s>/`` (what ``agents.training.train`` writes, plus ``DONE``
once finished), ``eval/<family>/seed-<s>/<scenario>.csv`` (one row per episode),
``aggregate.json`` and ``aggregate.png`` (:mod:`agents.evaluation.stats`).

Resuming: a run whose directory holds ``DONE`` is skipped; one with a checkpoint continues from
it (``agents.training.train``'s resume: same settings, the step count kept); one with neither starts
afresh.  An evaluation cell whose CSV exists is skipped if it was written for what it would run
now: beside each CSV, ``<scenario>.key.json`` records the SHA-256 of the agent's ``manifest.json``
and of the scenario's full definition, and a cell whose agent was replaced or whose scenario was
redefined under the same name is deleted (one line says which and why) and runs again.  So the
same command, stopped at any point, continues where it was.

Every run and cell is one Ray task of one CPU (``ray.init()`` locally, ``--address`` for a
cluster); ``--workers`` caps how many run at once on a local cluster.  ``--no-ray`` runs the same
tasks in this process, one after another.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.envs import seeds as seeding
from agents.envs.digest import agent_digest, scenario_digest
from agents.envs.yaml_files import load_yaml
from agents.evaluation import stats
from agents.evaluation.evaluate import baseline_policy, evaluate, trained_policy
from agents.evaluation.suites import get_case
from agents.training.config import load_config
from agents.training.imitation import train_dagger
from agents.training.lagrangian import train_lagrangian
from agents.training.train import RUN_FILE, latest_checkpoint, train, with_timesteps
from usv_gym.cli import run_cli
from usv_gym.scenarios import get_scenario

__all__ = [
    "KINDS",
    "FamilySpec",
    "EvalSpec",
    "SweepSpec",
    "RunTask",
    "EvalTask",
    "load_sweep",
    "parse_sweep",
    "plan",
    "run_training",
    "run_evaluation",
    "aggregate",
    "run_sweep",
    "main",
]

KINDS = ("sb3", "lagppo", "dagger")
DONE_FILE = "DONE"
EPISODE_FIELDS = ("family", "train_seed", "scenario", "seed")


@dataclass(frozen=True)
class FamilySpec:
    """One configuration trained with every seed of the sweep."""

    name: str
    kind: str
    algo: str
    env: str
    config: str | None = None
    timesteps: int | None = None
    options: tuple[tuple[str, Any], ...] = ()
    scenarios: tuple[str, ...] | None = None  # evaluation scenarios of this family (default: the sweep's)
    ship: bool = False  # its median seed goes into the shipped agents (``--ship``)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ValueError(f"family name = {self.name!r} is invalid: expected a non-empty name without '/'")
        if self.kind not in KINDS:
            raise ValueError(f"family {self.name}: kind = {self.kind!r} is invalid: expected one of {list(KINDS)}")
        if self.timesteps is not None and (
            isinstance(self.timesteps, bool) or not isinstance(self.timesteps, int) or self.timesteps < 1
        ):
            raise ValueError(f"family {self.name}: timesteps = {self.timesteps!r} is invalid: expected a positive int")
        if not isinstance(self.ship, bool):
            raise ValueError(f"family {self.name}: ship = {self.ship!r} is invalid: expected true or false")


@dataclass(frozen=True)
class EvalSpec:
    scenarios: tuple[str, ...]
    episodes: int = 10
    baselines: tuple[str, ...] = ("mbc",)
    max_steps: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise ValueError(f"evaluation.episodes = {self.episodes!r} is invalid: expected a positive int")
        if self.max_steps is not None and (
            isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1
        ):
            raise ValueError(f"evaluation.max_steps = {self.max_steps!r} is invalid: expected a positive int or null")


@dataclass(frozen=True)
class SweepSpec:
    name: str
    seeds: tuple[int, ...]
    families: tuple[FamilySpec, ...]
    evaluation: EvalSpec
    source: str = "<sweep>"

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"{self.source}: seeds = {list(self.seeds)!r} is invalid: expected distinct seeds")
        for s in self.seeds:
            seeding.check_train_seed(s)
        names = [f.name for f in self.families]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.source}: family names must be distinct, got {names}")


def parse_sweep(raw: Any, *, source: str = "<sweep>", base_dir: Path | None = None) -> SweepSpec:
    """Validate a sweep mapping (see the module docstring) into a :class:`SweepSpec`; relative
    ``config`` paths are taken relative to ``base_dir`` (the sweep file's directory)."""
    if not isinstance(raw, dict):
        raise ValueError(f"{source}: a sweep must be a mapping, got {type(raw).__name__}")
    unknown = set(raw) - {"name", "seeds", "families", "evaluation"}
    if unknown:
        raise ValueError(f"{source}: unknown keys {sorted(unknown)}; allowed: name, seeds, families, evaluation")
    fams = []
    for i, f in enumerate(raw.get("families") or []):
        if not isinstance(f, dict):
            raise ValueError(f"{source}: families[{i}] must be a mapping, got {f!r}")
        bad = set(f) - {"name", "kind", "algo", "env", "config", "timesteps", "options", "scenarios", "ship"}
        if bad:
            raise ValueError(f"{source}: families[{i}]: unknown keys {sorted(bad)}")
        opts = f.get("options") or {}
        if not isinstance(opts, dict):
            raise ValueError(f"{source}: families[{i}].options = {opts!r} is invalid: expected a mapping")
        config = f.get("config")
        if config is not None and base_dir is not None and not Path(config).is_absolute():
            config = str((base_dir / config).resolve())  # relative to the sweep file
        scen = f.get("scenarios")
        if scen is not None and (not isinstance(scen, list) or not scen):
            raise ValueError(f"{source}: families[{i}].scenarios = {scen!r} is invalid: expected a non-empty list")
        fams.append(
            FamilySpec(name=f.get("name"), kind=f.get("kind", "sb3"), algo=f.get("algo", "ppo"), env=f.get("env"),
                       config=config, timesteps=f.get("timesteps"), options=tuple(sorted(opts.items())),
                       scenarios=None if scen is None else tuple(scen), ship=f.get("ship", False))
        )  # fmt: skip
    if not fams:
        raise ValueError(f"{source}: families must list at least one family")
    ev = raw.get("evaluation") or {}
    if not isinstance(ev, dict) or not ev.get("scenarios"):
        raise ValueError(f"{source}: evaluation.scenarios must list at least one scenario")
    bad = set(ev) - {"scenarios", "episodes", "baselines", "max_steps"}
    if bad:
        raise ValueError(f"{source}: evaluation: unknown keys {sorted(bad)}")
    evaluation = EvalSpec(scenarios=tuple(ev["scenarios"]), episodes=ev.get("episodes", 10),
                          baselines=tuple(ev.get("baselines", ("mbc",))), max_steps=ev.get("max_steps"))  # fmt: skip
    seeds = raw.get("seeds")
    if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise ValueError(f"{source}: seeds = {seeds!r} is invalid: expected a list of integers")
    return SweepSpec(name=str(raw.get("name", Path(source).stem)), seeds=tuple(seeds), families=tuple(fams),
                     evaluation=evaluation, source=source)  # fmt: skip


def load_sweep(path: str | Path) -> SweepSpec:
    return parse_sweep(load_yaml(path, "sweep file"), source=str(path), base_dir=Path(path).resolve().parent)


# -- tasks ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunTask:
    family: FamilySpec
    seed: int
    out: str

    @property
    def key(self) -> str:
        return f"{self.family.name}/seed-{self.seed}"


@dataclass(frozen=True)
class EvalTask:
    family: str
    seed: int | None  # None: a baseline (no training seed)
    policy: str  # the run directory, or the baseline's name
    scenario: str
    episodes: int
    max_steps: int | None
    out: str

    @property
    def key(self) -> str:
        return f"{self.family}/{'-' if self.seed is None else self.seed}/{self.scenario}"


def _run_dir(out: Path, fam: str, seed: int) -> Path:
    return out / "runs" / fam / f"seed-{seed}"


def _eval_file(out: Path, fam: str, seed: int | None, scenario: str) -> Path:
    return out / "eval" / fam / ("baseline" if seed is None else f"seed-{seed}") / f"{scenario}.csv"


def is_done(run_dir: Path) -> bool:
    return (run_dir / DONE_FILE).exists()


def plan(spec: SweepSpec, out: str | Path, families: Sequence[str] | None = None) -> list[RunTask]:
    """The sweep's training runs, family by family (so a family's seeds finish together)."""
    out = Path(out)
    fams = [f for f in spec.families if families is None or f.name in families]
    if families is not None:
        unknown = set(families) - {f.name for f in spec.families}
        if unknown:
            raise ValueError(f"--families: unknown {sorted(unknown)}; the sweep has {[f.name for f in spec.families]}")
    return [RunTask(f, s, str(_run_dir(out, f.name, s))) for f in fams for s in spec.seeds]


def _load_cfg(fam: FamilySpec):

    cfg = load_config(fam.algo, fam.env, fam.config)
    return cfg if fam.timesteps is None else with_timesteps(cfg, fam.timesteps)


def _trainer(kind: str) -> Callable[..., Any]:
    if kind == "lagppo":
        return train_lagrangian
    if kind == "dagger":
        return train_dagger
    return _train_sb3


def _train_sb3(fam: FamilySpec, cfg, *, seed: int, out: Path, resume: bool) -> None:
    if fam.options:
        raise ValueError(f"family {fam.name}: kind sb3 takes no options, got {dict(fam.options)}")
    argv = ["python", "-m", "agents.lab.sweep", f"family={fam.name}", f"seed={seed}"]
    train(cfg, seed=seed, out=out, resume=resume, progress_bar=False, argv=argv, name=fam.name,
          config_path=fam.config)  # fmt: skip


def run_training(task: RunTask) -> dict[str, Any]:
    """Train one run unless it is done; resume it from its checkpoint if it has one."""
    import torch

    torch.set_num_threads(1)
    out = Path(task.out)
    if is_done(out):
        return {"key": task.key, "status": "skipped", **json.loads((out / DONE_FILE).read_text())}
    resume = (out / RUN_FILE).exists() and latest_checkpoint(out) is not None
    if out.exists() and not resume:
        shutil.rmtree(out)  # started but nothing to continue from: start afresh
    fam = task.family
    cfg = _load_cfg(fam)
    t0, c0 = time.perf_counter(), time.process_time()
    _trainer(fam.kind)(fam, cfg, seed=task.seed, out=out, resume=resume)
    cpu = time.process_time() - c0  # this process's CPU time: the one-core budget, whatever the load
    meta = json.loads((out / "meta.json").read_text())
    done = {
        "family": fam.name,
        "seed": task.seed,
        "wall_time_s": meta.get("wall_time_s", time.perf_counter() - t0),
        "cpu_time_s": cpu,  # of this session only (an interrupted session's is lost with it)
        "num_timesteps": meta.get("num_timesteps"),
        "resumed": resume,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    (out / DONE_FILE).write_text(json.dumps(done, indent=2) + "\n")
    return {"key": task.key, "status": "resumed" if resume else "trained", **done}


def eval_tasks(spec: SweepSpec, out: str | Path, families: Sequence[str] | None = None) -> list[EvalTask]:
    """Evaluation cells not yet written: every scenario of every finished run, and the baselines
    on the scenarios of the families that have a finished run."""
    out = Path(out)
    ev = spec.evaluation
    runs: list[EvalTask] = []
    needed: list[str] = []
    scenario_digests: dict[str, str] = {}
    for run in plan(spec, out, families):
        if not is_done(Path(run.out)):
            continue
        for scen in run.family.scenarios or ev.scenarios:
            needed.append(scen)
            task = EvalTask(run.family.name, run.seed, run.out, scen, ev.episodes, ev.max_steps,
                            str(_eval_file(out, run.family.name, run.seed, scen)))  # fmt: skip
            if not _is_current(task, scenario_digests):
                runs.append(task)
    base = []
    for b in ev.baselines:
        for scen in dict.fromkeys(needed):
            task = EvalTask(
                b.upper(), None, b, scen, ev.episodes, ev.max_steps, str(_eval_file(out, b.upper(), None, scen))
            )
            if not _is_current(task, scenario_digests):
                base.append(task)
    return base + runs


def _cell_key(task: EvalTask, scenario_digests: dict[str, str] | None = None) -> dict[str, str]:
    """What a cell runs, by content: its agent's manifest SHA-256 (a baseline by name) and the
    SHA-256 of its scenario's full definition (``scenario_digests`` caches them by name)."""

    cache = {} if scenario_digests is None else scenario_digests
    if task.scenario not in cache:
        cache[task.scenario] = scenario_digest(resolve_scenario(task.scenario))
    policy = f"baseline:{task.policy}" if task.seed is None else agent_digest(task.policy)
    return {"policy_digest": policy, "scenario_digest": cache[task.scenario]}


def _key_file(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.stem + ".key.json")


def _is_current(task: EvalTask, scenario_digests: dict[str, str]) -> bool:
    """Whether the cell's CSV exists and was written for what the task would run now; a stale one
    (its agent replaced, its scenario redefined under the same name, or written without a key) is
    deleted, with one line saying which and why, so it is run again and never aggregated."""
    path = Path(task.out)
    if not path.exists():
        return False
    key = _cell_key(task, scenario_digests)
    try:
        recorded = json.loads(_key_file(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        recorded = None
    if recorded == key:
        return True
    if not isinstance(recorded, dict):
        why = "it was written without a content key"
    else:
        why = "; ".join(
            problem
            for field, problem in (("policy_digest", f"the agent in {task.policy} was replaced"),
                                   ("scenario_digest", f"scenario {task.scenario!r} has another definition"))
            if recorded.get(field) != key[field]
        )  # fmt: skip
    print(f"sweep: cell {task.key} runs again: {why}", file=sys.stderr)
    path.unlink()
    _key_file(path).unlink(missing_ok=True)
    return False


def resolve_scenario(name: str):
    """A benchmark scenario or a case of the generalisation suite (:mod:`agents.evaluation.suites`)."""
    case = get_case(name, missing_ok=True)
    return case if case is not None else get_scenario(name)


def run_evaluation(task: EvalTask) -> dict[str, Any]:
    """One (policy, scenario) cell over the sweep's evaluation seeds; rows written to its CSV."""
    import torch

    torch.set_num_threads(1)
    spec = baseline_policy(task.policy) if task.seed is None else trained_policy(task.policy)
    scen = resolve_scenario(task.scenario)
    t0 = time.perf_counter()
    rows = evaluate(spec, scen, seeding.eval_seeds(task.episodes), max_steps=task.max_steps)
    for r in rows:
        r["family"] = task.family
        r["train_seed"] = -1 if task.seed is None else task.seed
        r["scenario"] = task.scenario
    path = Path(task.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    # the key first: a crash between the two leaves a key without a CSV, which is simply run again
    key_tmp = _key_file(path).with_suffix(".json.tmp")
    key_tmp.write_text(json.dumps(_cell_key(task)) + "\n", encoding="utf-8")
    key_tmp.replace(_key_file(path))
    tmp = path.with_suffix(".csv.tmp")
    fields = [*EPISODE_FIELDS, *[k for k in rows[0] if k not in EPISODE_FIELDS]]
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)  # a cell is either complete or absent
    return {"key": task.key, "status": "evaluated", "wall_time_s": time.perf_counter() - t0}


def aggregate(out: str | Path, *, results: str | Path | None = None, reps: int | None = None) -> Path | None:
    """``aggregate.json`` and ``aggregate.png`` from every evaluation CSV under ``out/eval``."""

    out = Path(out)
    rows = [r for p in sorted((out / "eval").glob("*/*/*.csv")) for r in stats.read_episodes(p)]
    if not rows:
        return None
    agg = stats.aggregate_rows(rows, **({} if reps is None else {"reps": reps}))
    agg["sweep"] = {"wall_times_s": _wall_times(out)}
    dests = [out] + ([Path(results)] if results is not None else [])
    for d in dests:
        stats.write_aggregate(agg, d)
        stats.plot_intervals(agg, Path(d) / "aggregate.png")
    return out / "aggregate.json"


def _wall_times(out: Path) -> dict[str, dict[str, float]]:
    times: dict[str, dict[str, Any]] = {}
    for d in sorted((out / "runs").glob(f"*/*/{DONE_FILE}")):
        done = json.loads(d.read_text())
        times.setdefault(done["family"], {})[str(done["seed"])] = float(done["wall_time_s"])
    return times


#: What :func:`collect` copies of a finished run (small: no checkpoints, no TensorBoard logs).
SHIPPED = (
    "manifest.json",
    "policy.npz",
    "vecnormalize.npz",
    "reference_actions.npz",
    "meta.json",
    "run.json",
    DONE_FILE,
    "progress*.csv",
    "monitor/*.csv",
    "base/*",
)  # the pickle-free agent of agents.format (with the base of a residual around an agent), and its records


def collect(out: str | Path, dest: str | Path) -> list[Path]:
    """Copy the shipped artefacts of every finished run (:data:`SHIPPED`), every evaluation CSV
    and the aggregate from the sweep directory ``out`` into ``dest`` (same layout); returns the
    run directories copied.  Safe while the sweep runs: it only reads finished runs."""
    out, dest = Path(out), Path(dest)
    runs = []
    for done in sorted((out / "runs").glob(f"*/*/{DONE_FILE}")):
        src = done.parent
        tgt = dest / src.relative_to(out)
        for pattern in SHIPPED:
            for f in src.glob(pattern):
                (tgt / f.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, tgt / f.relative_to(src))
        runs.append(tgt)
    cells = [*(out / "eval").glob("*/*/*.csv"), *(out / "eval").glob("*/*/*.key.json")]  # a cell and its key
    for f in [*cells, *out.glob("aggregate.*"), *out.glob("sweep.json")]:
        (dest / f.relative_to(out)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, dest / f.relative_to(out))
    return runs


#: What :func:`ship` copies of a family's representative run: the pickle-free agent and its records.
AGENT_FILES = ("manifest.json", "policy.npz", "vecnormalize.npz", "reference_actions.npz", "meta.json",
               "progress*.csv", "monitor/*.csv")  # fmt: skip
SHIP_FILE = "shipped.json"


def ship(out: str | Path, dest: str | Path, families: Sequence[str] | None = None) -> list[Path]:
    """Copy each family's median training seed (:func:`agents.evaluation.stats.median_seed`: the seed whose
    mean episode cost over every evaluated episode of the family is the median of its seeds') from
    the sweep directory ``out`` to ``dest/<family>/``, the agent's files with its normalisation
    and its monitor logs (flat: ``<rank>.monitor.csv``), and ``shipped.json`` saying which seed it
    is, out of which, with each seed's mean cost.

    A family is shipped only once every seed of the sweep has a finished run and evaluation rows
    (a median of a partial set would change as the sweep goes on); ``dest/<family>`` is replaced.
    Returns the directories written."""

    out, dest = Path(out), Path(dest)
    spec = json.loads((out / "sweep.json").read_text()) if (out / "sweep.json").exists() else None
    rows = [r for p in sorted((out / "eval").glob("*/seed-*/*.csv")) for r in stats.read_episodes(p)]
    names = sorted({str(r["family"]) for r in rows}) if families is None else list(families)
    written = []
    for fam in names:
        fam_rows = [r for r in rows if r["family"] == fam]
        seeds = sorted({int(r["train_seed"]) for r in fam_rows})
        want = None if spec is None else sorted(int(s) for s in spec.get("seeds", []))
        done = [s for s in seeds if is_done(_run_dir(out, fam, s))]
        if not fam_rows or (want is not None and (done != want or seeds != want)):
            if families is not None:
                raise ValueError(f"family {fam!r}: finished and evaluated seeds {done}, the sweep has {want}; "
                                 "finish the sweep before shipping")  # fmt: skip
            continue
        pick = stats.median_seed(fam_rows, fam)
        src, tgt = _run_dir(out, fam, pick), dest / fam
        if tgt.exists():
            shutil.rmtree(tgt)
        tgt.mkdir(parents=True)
        for pattern in AGENT_FILES:
            for f in src.glob(pattern):
                shutil.copy2(f, tgt / f.name)  # flat: the package data pattern is trained/*/*
        if (src / "base").is_dir():  # a residual around a trained agent carries its base (trained/*/base/*)
            shutil.copytree(src / "base", tgt / "base")
        means = {str(s): float(np.mean([float(r["episode_cost"]) for r in fam_rows if int(r["train_seed"]) == s]))
                 for s in seeds}  # fmt: skip
        info = {
            "family": fam,
            "train_seed": pick,
            "seeds": seeds,
            "mean_episode_cost": means,
            "rule": "median of the seeds' mean episode cost over every evaluated episode (the lower median)",
        }
        (tgt / SHIP_FILE).write_text(json.dumps(info, indent=1) + "\n")
        written.append(tgt)
    return written


# -- driver --------------------------------------------------------------------------------------
def _schedule(
    spec: SweepSpec,
    out: Path,
    families: Sequence[str] | None,
    *,
    use_ray: bool,
    capacity: int,
    train: bool,
    evaluate: bool,
    report: Callable[[str], None],
    on_evaluated: Callable[[], None],
) -> tuple[list, list]:
    """Run the training tasks and the evaluation cells, at most ``capacity`` at once; a run's cells
    are queued as soon as it finishes and go before any training still waiting, so finished runs
    are evaluated (and aggregated, through ``on_evaluated``) while the sweep goes on."""
    from collections import deque

    from tqdm import tqdm

    train_q = deque(plan(spec, out, families) if train else [])
    eval_q: deque = deque()
    known: set[str] = set()

    def refill() -> None:
        if evaluate:
            for t in eval_tasks(spec, out, families):
                if t.out not in known:
                    known.add(t.out)
                    eval_q.append(t)
                    bar.total += 1

    bar = tqdm(total=len(train_q), desc="sweep", unit="task", file=sys.stderr, dynamic_ncols=True)
    trained: list[dict] = []
    evaluated: list[dict] = []
    failures: list[tuple[str, BaseException]] = []
    refill()

    def done(task, result) -> None:
        bar.update(1)
        report(_line(result))
        if isinstance(task, RunTask):
            trained.append(result)
            refill()
        else:
            evaluated.append(result)

    def next_task():
        return eval_q.popleft() if eval_q else train_q.popleft()

    if not use_ray:
        while eval_q or train_q:
            task = next_task()
            done(task, (run_training if isinstance(task, RunTask) else run_evaluation)(task))
            if isinstance(task, EvalTask) and not eval_q:
                on_evaluated()
        bar.close()
        return trained, evaluated
    import ray

    remote_train = ray.remote(num_cpus=1, max_retries=0)(run_training)
    remote_eval = ray.remote(num_cpus=1, max_retries=0)(run_evaluation)
    pending: dict[Any, Any] = {}
    while eval_q or train_q or pending:
        while len(pending) < capacity and (eval_q or train_q):
            task = next_task()
            pending[(remote_train if isinstance(task, RunTask) else remote_eval).remote(task)] = task
        ready, _ = ray.wait(list(pending), num_returns=1)
        task = pending.pop(ready[0])
        try:
            done(task, ray.get(ready[0]))
        except Exception as exc:  # one failed task must not lose the others: report, continue
            failures.append((task.key, exc))
            bar.update(1)
            report(f"FAILED {task.key}: {type(exc).__name__}: {exc}")
        if isinstance(task, EvalTask) and not eval_q and not any(isinstance(t, EvalTask) for t in pending.values()):
            on_evaluated()
    bar.close()
    if failures:
        raise RuntimeError(f"{len(failures)} task(s) failed: {[k for k, _ in failures]}")
    return trained, evaluated


def _line(r: dict[str, Any]) -> str:
    wall = r.get("wall_time_s")
    return f"{r['status']:9s} {r['key']}" + ("" if wall is None else f"  ({wall:.0f} s)")


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    use_ray: bool = True,
    address: str | None = None,
    workers: int | None = None,
    train: bool = True,
    evaluate: bool = True,
    families: Sequence[str] | None = None,
    results: str | Path | None = None,
    report: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train every run not done, evaluate every cell not written (a run's cells as soon as it
    finishes), aggregate after each batch of cells and at the end; returns a summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(dataclasses.asdict(spec), indent=2, default=str) + "\n")
    started = False
    if use_ray:
        import ray

        if not ray.is_initialized():
            kw: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False}
            if address is None and workers is not None:
                kw["num_cpus"] = int(workers)
            ray.init(**kw)
            started = True
    t0 = time.perf_counter()
    try:
        capacity = 1
        if use_ray:
            import ray

            capacity = int(workers) if workers is not None else max(int(ray.cluster_resources().get("CPU", 1)), 1)
        trained, evaluated = _schedule(
            spec, out, families, use_ray=use_ray, capacity=capacity, train=train, evaluate=evaluate, report=report,
            on_evaluated=lambda: aggregate(out, results=results),
        )  # fmt: skip
    finally:
        if started:
            import ray

            ray.shutdown()
    agg = aggregate(out, results=results) if evaluate else None
    return {"trained": trained, "evaluated": evaluated, "aggregate": None if agg is None else str(agg),
            "wall_time_s": time.perf_counter() - t0}  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    from agents.lab.arguments import sweep_parser

    return sweep_parser()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        raise SystemExit(f"--workers must be >= 1, got {args.workers}")
    if args.no_ray and args.address:
        raise SystemExit("--address needs Ray; drop --no-ray")
    if args.collect is not None:
        runs = collect(args.out, args.collect)
        print(f"copied {len(runs)} finished run(s) from {args.out} to {args.collect}")
        return 0
    if args.ship is not None:
        families = args.families
        if families is None:  # the families the sweep file marks ``ship: true``
            families = [f.name for f in load_sweep(args.sweep).families if f.ship]  # errors name the file
        for d in ship(args.out, args.ship, families):
            info = json.loads((d / SHIP_FILE).read_text())
            print(f"{info['family']}: seed {info['train_seed']} of {info['seeds']} -> {d}")
        return 0
    spec = load_sweep(args.sweep)  # its errors name the file (and the line): one line through run_cli
    summary = run_sweep(spec, args.out, use_ray=not args.no_ray, address=args.address, workers=args.workers,
                        train=not args.only_eval, evaluate=not args.only_train, families=args.families,
                        results=args.results)  # fmt: skip
    print(f"sweep {spec.name}: {len(summary['trained'])} run(s), {len(summary['evaluated'])} cell(s) in "
          f"{summary['wall_time_s']:.0f} s; aggregate: {summary['aggregate']}")  # fmt: skip
    return 0


def cli() -> int:
    """The console entry point: user errors as one line and exit status 2 (``--debug``: traceback)."""
    return run_cli(main, prog="python -m agents.lab.sweep")


if __name__ == "__main__":
    sys.exit(cli())
