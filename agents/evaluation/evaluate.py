"""Episode metrics and batched evaluation of a policy on a scenario over several seeds.

A policy is evaluated on a ``DummyVecEnv`` with one env per seed (``terminate_on_violation=False``:
the cost counts every step outside the bounds), so the reference controller runs once per step
for the whole batch.  Metrics of one episode (:func:`episode_metrics`) come only from the env's own
``info``: ``cost``, ``violation``, ``margin``, ``error`` (true state), ``tau`` (applied), and the
reward terms.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

import usv_gym
from agents.envs.build import make_eval_venv
from agents.envs.filtered import FILTER_METRICS, FilteredVecEnv
from agents.format import META_FILE, read_meta, resolve_agent_dir
from agents.policies import load_agent, policy_factory
from baselines import CONTROLLERS
from baselines.closed_loop import ClosedLoop
from usv_gym.scenarios import Scenario, get_scenario

__all__ = [
    "METRICS",
    "SOLVE_METRICS",
    "FILTER_METRICS",
    "EpisodeRecord",
    "episode_metrics",
    "PolicySpec",
    "as_policy_spec",
    "custom_policy",
    "baseline_policy",
    "trained_policy",
    "filtered_policy",
    "evaluate",
    "make_eval_venv",
    "bind_policy",
    "run_episodes",
]

#: Per-episode metrics, in CSV column order.
METRICS = (
    "steps", "duration_s", "episode_cost", "violated", "first_violation_s", "rms_e1", "rms_e2", "rms_e3",
    "effort", "min_margin", "min_margin_1", "min_margin_2", "min_margin_3", "env_return", "fault",
)  # fmt: skip
#: The baselines with a compiled closed loop (env step and controller step in one call).
FUSED = ("mbc", "annc")
#: Per-cell solve times of an optimisation-based policy (NaN for the others).
SOLVE_METRICS = ("solve_median_s", "solve_p95_s", "solve_max_s", "real_time_factor")


@dataclass
class EpisodeRecord:
    """What one env reported over one episode (row ``k`` is the report after step ``k``)."""

    t: list
    error: list
    margin: list
    violation: list
    cost: list
    tau: list
    reward: list
    fault: str | None = None

    @classmethod
    def empty(cls) -> EpisodeRecord:
        return cls([], [], [], [], [], [], [])

    def add(self, info: dict) -> None:
        self.t.append(info["t"])
        self.error.append(info["error"])
        self.margin.append(info["margin"])
        self.violation.append(info["violation"])
        self.cost.append(info["cost"])
        self.tau.append(info["tau"])
        self.reward.append(info["reward_tracking"] + info["reward_effort"] + info["reward_violation"])
        if info.get("fault") is not None:
            self.fault = info["fault"]


def episode_metrics(rec: EpisodeRecord, *, dt: float, t_steady: float = 30.0) -> dict[str, Any]:
    """Violation, first violation time, steady-state RMS error per axis (``t > t_steady``; NaN if
    the episode never gets there), effort ``∫(τ_u² + τ_r²)dt``, minimum margin, cost, return."""
    t = np.asarray(rec.t, dtype=float)
    err = np.asarray(rec.error, dtype=float).reshape(-1, 3)
    margin = np.asarray(rec.margin, dtype=float).reshape(-1, 3)
    viol = np.asarray(rec.violation, dtype=bool)
    tau = np.asarray(rec.tau, dtype=float).reshape(-1, 2)
    steady = t > t_steady
    rms = np.sqrt((err[steady] ** 2).mean(axis=0)) if steady.any() else np.full(3, np.nan)
    idx = np.flatnonzero(viol)
    mm = margin.min(axis=0) if len(margin) else np.full(3, np.nan)
    return {
        "steps": int(len(t)),
        "duration_s": float(len(t) * dt),
        "episode_cost": float(np.sum(rec.cost)),
        "violated": bool(viol.any()),
        "first_violation_s": float(t[idx[0]]) if idx.size else math.nan,
        "rms_e1": float(rms[0]),
        "rms_e2": float(rms[1]),
        "rms_e3": float(rms[2]),
        "effort": float(((tau**2).sum(axis=1) * dt).sum()),
        "min_margin": float(mm.min()),
        "min_margin_1": float(mm[0]),
        "min_margin_2": float(mm[1]),
        "min_margin_3": float(mm[2]),
        "env_return": float(np.sum(rec.reward)),
        "fault": rec.fault or "",
    }


@dataclass(frozen=True)
class PolicySpec:
    """A named policy: ``kind`` ``"baseline"`` (``controller``: ``"mbc"`` or ``"annc"``),
    ``"trained"`` (``path``: an agent directory of ``agents.training.train``) or ``"custom"`` (``factory``:
    ``"package.module:factory"``, a factory ``venv -> policy``, or a policy object; see
    :mod:`agents.envs.custom`).  An import string keeps the spec picklable for Ray.  ``filtered``:
    its actions pass through the honest predictive safety filter (:func:`filtered_policy`)."""

    name: str
    kind: str
    controller: str | None = None
    path: str | None = None
    factory: Any = None
    filtered: bool = False
    filter_kw: tuple = ()  # the filter's settings as sorted (name, value) pairs (hashable, picklable)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"PolicySpec.name must be a non-empty string, got {self.name!r}")
        need = {"baseline": "controller", "trained": "path", "custom": "factory"}
        if self.kind not in need:
            raise ValueError(f"PolicySpec.kind must be one of {sorted(need)}, got {self.kind!r}")
        if getattr(self, need[self.kind]) is None:
            raise ValueError(f"PolicySpec.{need[self.kind]} is required for kind {self.kind!r}")


def custom_policy(policy: Any, name: str | None = None) -> PolicySpec:
    """A spec for your own policy: an object with SB3's ``predict``, a factory ``venv -> policy``
    (or ``() -> policy``), or the import string ``"package.module:factory"``."""
    if name is None:
        name = policy.split(":")[-1] if isinstance(policy, str) else getattr(policy, "name", None)
        name = name if isinstance(name, str) else getattr(policy, "__name__", type(policy).__name__)
    return PolicySpec(name=name, kind="custom", factory=policy)


def as_policy_spec(policy: Any) -> PolicySpec:
    """``policy`` as a :class:`PolicySpec`: a spec as it is, ``"mbc"``/``"annc"``, an agent
    directory or a shipped agent's name, or anything :func:`custom_policy` takes."""
    if isinstance(policy, PolicySpec):
        return policy
    if isinstance(policy, str) and policy.lower() in CONTROLLERS:
        return baseline_policy(policy)
    if isinstance(policy, (str, Path)) and ":" not in str(policy):
        try:  # an agent directory, or a shipped agent by name
            path = resolve_agent_dir(policy)
        except ValueError:
            path = None
        if path is not None and (path / META_FILE).exists():
            return trained_policy(path)
        raise ValueError(f"policy = {str(policy)!r} is invalid: expected 'mbc', 'annc', an agent directory, the name "
                         "of a shipped agent, 'package.module:factory' or a policy object")  # fmt: skip
    return custom_policy(policy)


def baseline_policy(name: str) -> PolicySpec:
    key = name.lower()
    if key not in CONTROLLERS:
        raise ValueError(f"unknown baseline {name!r}; choose one of {sorted(CONTROLLERS)}")
    return PolicySpec(name=CONTROLLERS[key].name, kind="baseline", controller=key)


def trained_policy(path: str | Path) -> PolicySpec:
    path = Path(path)
    meta = read_meta(path)  # a clear AgentFileError for a missing or unreadable file
    return PolicySpec(
        name=meta.get("name", path.name), kind="trained", controller=meta.get("controller"), path=str(path)
    )


#: The settings of :class:`baselines.mpc.SafetyFilter` a filtered evaluation may choose.
FILTER_SETTINGS = ("terminal_lookahead", "terminal_margin", "sqp_iterations", "proposal_weight", "tolerance")


def filtered_policy(policy: Any, **filter_kw: Any) -> PolicySpec:
    """``policy`` (anything :func:`as_policy_spec` takes) with its actions passed through the honest
    predictive safety filter (:class:`agents.envs.filtered.FilteredVecEnv`), named ``"<name> + filter"``.

    ``filter_kw``: any of :data:`FILTER_SETTINGS` (for example ``terminal_lookahead=math.inf,
    terminal_margin=0.4``, the backup plan's last node held deep inside the final band, which the
    lab ship needs); checked when the filter is built."""
    unknown = sorted(set(filter_kw) - set(FILTER_SETTINGS))
    if unknown:
        raise ValueError(f"filtered_policy: unknown filter settings {unknown}; choose from {list(FILTER_SETTINGS)}")
    spec = as_policy_spec(policy)
    if spec.filtered:
        return spec
    return dataclasses.replace(spec, name=f"{spec.name} + filter", filtered=True,
                               filter_kw=tuple(sorted(filter_kw.items())))  # fmt: skip


def bind_policy(spec: PolicySpec, venv: VecEnv) -> tuple[VecEnv, Callable]:
    """The env the policy of ``spec`` steps (``venv`` wrapped as the policy needs) and its
    ``predict(obs, episode_start) -> actions``, deterministic."""
    if spec.kind == "baseline":
        ctrl = CONTROLLERS[spec.controller](venv)

        def predict_ctrl(obs, start):
            return ctrl.predict(obs, episode_start=start)[0]

        predict_ctrl.controller = ctrl  # the evaluation reads an MPC's solve times from it
        return venv, predict_ctrl
    if spec.kind == "custom":
        policy = policy_factory(spec.factory)(venv)
        state: Any = None

        def predict_custom(obs, start):
            nonlocal state  # a recurrent policy's state is carried, episode_start resets it
            actions, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            return np.asarray(actions)

        return venv, predict_custom
    model, env = load_agent(spec.path, venv)
    states: list[Any] = [None] * venv.num_envs

    def predict(obs, start):
        # Row by row: a batched matmul rounds a row differently depending on the batch (by ~1e-7),
        # and near a failure the closed loop amplifies that; one row at a time, each episode is
        # exactly what a single env would give, whatever else is in the batch.  A recurrent
        # policy (ppo_lstm) keeps one state per row.
        out = []
        for i, o in enumerate(obs):
            a, states[i] = model.predict(o, state=states[i], episode_start=start[i : i + 1], deterministic=True)
            out.append(a)
        return np.stack(out)

    return env, predict


_NO_FILTER = {k: math.nan for k in FILTER_METRICS}


def _solve_times(ctrl: Any) -> dict[str, float]:
    """An optimisation-based policy's solve time per call over the batch (s), NaN for others;
    ``real_time_factor`` is the median solve time over the MPC period."""
    stats = getattr(ctrl, "solve_time_stats", None)
    if stats is None:
        return {k: math.nan for k in SOLVE_METRICS}
    st = stats()
    return {"solve_median_s": st["median"], "solve_p95_s": st["p95"], "solve_max_s": st["max"],
            "real_time_factor": st["median"] / ctrl.params.period}  # fmt: skip


def _episode_s(s: Scenario, max_steps: int | None) -> float:
    """How long an episode of ``s`` lasts (s), cut at ``max_steps``."""
    steps = s.horizon_steps if max_steps is None else min(int(max_steps), s.horizon_steps)
    return steps * s.dt


def run_episodes(
    policy: Any,
    scenarios: Sequence[str | Scenario],
    seeds: Sequence[int],
    *,
    max_steps: int | None = None,
    render_mode: str | None = None,
    wrap: Callable[[int, Any], Any] | None = None,
    on_step: Callable[[int, dict], None] | None = None,
    progress: Any = None,
) -> tuple[float, Callable]:
    """One episode of ``policy`` per seed on a ``DummyVecEnv`` of bare envs, env ``i`` on
    ``scenarios[i]`` reset with ``seeds[0] + i``: the loop of :func:`evaluate`.

    Parameters
    ----------
    policy
        Anything :func:`as_policy_spec` takes.
    scenarios, seeds
        One scenario (a name or a ``Scenario``) and one seed per env; the seeds consecutive.
    max_steps, render_mode, wrap
        As :func:`agents.envs.build.make_eval_venv`: ``wrap(i, env)`` sees bare env ``i``'s own
        observations and actions (a recorder, a video).
    on_step
        ``on_step(i, info)`` after each step of env ``i`` until its episode ends.
    progress
        Anything with ``update(1)``, called once per batch step.

    Returns
    -------
    tuple
        The wall time of the loop (s) and the bound ``predict`` (an MPC's or the filter's solve
        times are on its ``controller`` attribute; a filtered policy's per-episode filter metrics
        on ``filtered_env.episodes``).
    """
    spec = as_policy_spec(policy)
    seeds = [int(s) for s in seeds]
    if not seeds or len(scenarios) != len(seeds) or seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"need one scenario per seed and consecutive seeds, got {len(scenarios)} scenario(s) and "
                         f"seeds {seeds}")  # fmt: skip
    base = make_eval_venv(scenarios, max_steps=max_steps, render_mode=render_mode, wrap=wrap)
    base.seed(seeds[0])  # env i: seeds[0] + i at its first reset
    if spec.filtered:  # below everything the policy adds, so the filter sees the bare env's actions
        base = FilteredVecEnv(base, **dict(spec.filter_kw))
    venv, predict = bind_policy(spec, base)
    if spec.filtered:
        predict.controller = base.filter  # the solve times are the filter's
        predict.filtered_env = base
    n = len(seeds)
    finished = np.zeros(n, dtype=bool)
    start = np.ones(n, dtype=bool)
    obs = venv.reset()
    t0 = time.perf_counter()
    while not finished.all():
        actions = predict(obs, start)
        obs, _, dones, infos = venv.step(actions)
        if on_step is not None:
            for i in np.flatnonzero(~finished):
                on_step(int(i), infos[i])
        finished |= dones
        start = dones
        if progress is not None:
            progress.update(1)
    wall = time.perf_counter() - t0
    venv.close()
    return wall, predict


def evaluate(
    policy: Any,
    scenario: str | Scenario | Sequence[str | Scenario],
    seeds: Sequence[int],
    *,
    max_steps: int | None = None,
    t_steady: float = 30.0,
    progress: Any = None,
    fused: bool = True,
) -> list[dict[str, Any]]:
    """One episode per seed of ``policy`` on ``scenario`` (or one scenario per seed), all as one
    batch on a ``DummyVecEnv`` of bare envs; a list of metric rows (:data:`METRICS`).

    ``policy``: a :class:`PolicySpec`, ``"mbc"``/``"annc"``, an agent directory or the name of a
    shipped agent (``"dagger-rti-held-deep-paper"``), any object with
    SB3's ``predict`` (an SB3 model trained on the bare env, your controller), a factory
    ``venv -> policy`` or ``"package.module:factory"``.  ``scenario``: a name or any ``Scenario``.
    Seeds must be consecutive (env ``i`` is reset with ``seeds[0] + i``).  MBC and ANNC run, with
    ``fused`` (the default), on usv_gym's native vector env with the env step and the controller
    step in one compiled call per period (one batch per distinct scenario); the rows are those of
    the ``DummyVecEnv`` path (tested).

    Examples
    --------
    >>> import numpy as np
    >>> class Idle:  # any object with SB3's predict
    ...     def predict(self, obs, state=None, episode_start=None, deterministic=True):
    ...         return np.zeros((len(obs), 2), np.float32), state
    >>> rows = evaluate(Idle(), "paper", seeds=[0, 1], max_steps=5)
    >>> [(r["policy"], r["seed"], r["steps"]) for r in rows]
    [('Idle', 0, 5), ('Idle', 1, 5)]
    """
    spec = as_policy_spec(policy)
    seeds = [int(s) for s in seeds]
    if isinstance(scenario, (str, Scenario)):
        scens = [get_scenario(scenario)] * len(seeds)
    else:
        scens = [get_scenario(s) for s in scenario]
    if len(scens) != len(seeds) or not seeds:
        raise ValueError(f"need one scenario per seed, got {len(scens)} scenario(s) and {len(seeds)} seed(s)")
    if seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"evaluation seeds must be consecutive (env i gets seeds[0] + i), got {seeds}")
    short = sorted({s.name for s in scens if _episode_s(s, max_steps) <= t_steady})
    if short:
        warnings.warn(f"the episodes of {short} end before the steady window t > {t_steady:g} s: the steady-state "
                      "columns (rms_e1..rms_e3) are NaN; lower t_steady or raise max_steps", stacklevel=2)  # fmt: skip
    if fused and spec.kind == "baseline" and spec.controller in FUSED and not spec.filtered:
        return _evaluate_fused(spec, scens, seeds, max_steps=max_steps, t_steady=t_steady, progress=progress)
    n = len(seeds)
    recs = [EpisodeRecord.empty() for _ in range(n)]
    wall, predict = run_episodes(spec, scens, seeds, max_steps=max_steps, on_step=lambda i, info: recs[i].add(info),
                                 progress=progress)  # fmt: skip
    rows = []
    for i, rec in enumerate(recs):
        row = {"policy": spec.name, "scenario": scens[i].name, "seed": seeds[i]}
        row.update(episode_metrics(rec, dt=scens[i].dt, t_steady=t_steady))
        row["wall_time_s"] = wall / n
        row.update(_solve_times(getattr(predict, "controller", None)))
        fenv = getattr(predict, "filtered_env", None)
        row.update(fenv.episodes[i][0] if fenv is not None and fenv.episodes[i] else _NO_FILTER)
        rows.append(row)
    return rows


def _evaluate_fused(
    spec: PolicySpec, scens: list[Scenario], seeds: list[int], *, max_steps: int | None, t_steady: float, progress: Any
) -> list[dict[str, Any]]:
    """:func:`evaluate` of a baseline through :class:`baselines.closed_loop.ClosedLoop`: one
    native vector env per distinct scenario (env ``i`` seeded with ``seeds[i]``), each episode
    recorded from the vector env's info columns until it ends."""
    import gymnasium as gym

    groups: list[tuple[Scenario, list[int]]] = []
    for i, s in enumerate(scens):
        for g_scen, members in groups:
            if g_scen == s:
                members.append(i)
                break
        else:
            groups.append((s, [i]))
    n = len(seeds)
    recs = [EpisodeRecord.empty() for _ in range(n)]
    t0 = time.perf_counter()
    for scen, members in groups:
        steps = scen.horizon_steps if max_steps is None else min(int(max_steps), scen.horizon_steps)
        venv = gym.make_vec(usv_gym.ENV_ID, num_envs=len(members), vectorization_mode="vector_entry_point",
                            scenario=scen, terminate_on_violation=False, max_episode_steps=steps)  # fmt: skip
        loop = ClosedLoop(venv, CONTROLLERS[spec.controller])
        loop.reset(seed=[seeds[i] for i in members])
        finished = np.zeros(len(members), dtype=bool)
        while not finished.all():
            _, _, term, trunc, info = loop.step()
            reward = info["reward_tracking"] + info["reward_effort"] + info["reward_violation"]
            for j in np.flatnonzero(~finished):
                rec = recs[members[j]]
                rec.t.append(info["t"][j])
                rec.error.append(info["error"][j])
                rec.margin.append(info["margin"][j])
                rec.violation.append(info["violation"][j])
                rec.cost.append(info["cost"][j])
                rec.tau.append(info["tau"][j])
                rec.reward.append(reward[j])
                if info["fault"][j] is not None:
                    rec.fault = info["fault"][j]
            finished |= term | trunc
            if progress is not None:
                progress.update(1)
        venv.close()
    wall = time.perf_counter() - t0
    rows = []
    for i, rec in enumerate(recs):
        row = {"policy": spec.name, "scenario": scens[i].name, "seed": seeds[i]}
        row.update(episode_metrics(rec, dt=scens[i].dt, t_steady=t_steady))
        row["wall_time_s"] = wall / n
        row.update(_solve_times(None))
        row.update(_NO_FILTER)
        rows.append(row)
    return rows
