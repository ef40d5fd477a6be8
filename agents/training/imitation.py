"""Imitation: behaviour cloning and DAgger (Ross, Gordon and Bagnell 2011) from an expert with
SB3's ``predict`` that reads the env itself (``baselines.MBC``, ``baselines.ANNC``, the honest
``baselines.NMPC``).

The ``imitation`` package would downgrade gymnasium and stable-baselines3 below this project's
pins, so the loop is written here.  Iteration ``i`` rolls out the mixture policy that executes
the expert's action with probability ``β_i = β_0 · decay^i`` (per env step) and the student's
otherwise, labels *every* visited state with the expert's action, adds it to the aggregated
dataset, and refits the student on all of it by supervised MSE on normalised actions
(``a ∈ [-1, 1]²``).  Iteration 0 with ``β_0 = 1`` is behaviour cloning; later iterations add the
states the student itself reaches.

The NMPC as expert (``expert: nmpc``) is one stateful controller per env (:class:`PerEnvExpert`),
asked at every env step on the state the rollout reached, whoever acted: it solves every MPC
period (0.1 s, warm-started from its previous solution) and returns its held input in between,
and its load observer integrates the force actually applied.  The label of a step is therefore
the input the NMPC would apply there.  The student sees the env's observation, so what it cannot
infer from one observation it averages; with the option ``observer: true`` it also reads the
NMPC's load estimate and the last applied input (:class:`agents.envs.observer.ObserverVecEnv`, the
same estimate by the same code), the information the teacher decides on beyond the observation.
With ``preview: [h_1, ..., h_K]`` (s) it reads the reference ahead, which the NMPC plans against
over its horizon (:class:`agents.envs.preview.PreviewVecEnv`).

The student is an SB3 ``ActorCriticPolicy`` (its deterministic action is the mean head) inside a
PPO model, with a ``VecNormalize`` observation normaliser, saved by :func:`agents.format.save_agent`:
it loads, evaluates and benchmarks like any trained agent (bare env, no reference controller).

A student's inference time beside its teacher is measured by :mod:`agents.lab.teacher_timing`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.envs import augmentations as aug
from agents.envs import make_vec
from agents.envs import seeds as seeding
from agents.envs.held import HoldDecisions
from agents.envs.observer import LoadEstimate
from agents.envs.preview import ReferencePreview, check_horizons
from agents.format import save_agent, versions
from agents.training.train import RUN_FILE
from baselines import ANNC, MBC
from usv_gym.core import OBS_DIM

__all__ = [
    "DAggerConfig",
    "Dataset",
    "PerEnvExpert",
    "dagger",
    "train_dagger",
    "student_actions",
    "EXPERTS",
    "make_expert",
]


@dataclass(frozen=True)
class DAggerConfig:
    """``iterations`` rounds of ``steps_per_iteration`` env steps (all envs together); mixing
    ``β_i = beta0 · beta_decay^i``; per round ``epochs`` passes of Adam (``lr``) over the whole
    aggregated dataset in minibatches of ``batch_size``.

    ``hold``: the student decides every ``hold`` env periods and holds its action in between
    (:class:`agents.envs.held.HeldPolicy`), the β coin is tossed at each decision, and only the
    decision steps are labelled; with the NMPC's hold (its period over the env's, 5 on the lab
    ship) every label is a fresh solve at the state the student decides on, and no label is an
    input the expert chose at an earlier state.  1: every step decides and is labelled."""

    iterations: int = 10
    steps_per_iteration: int = 20_000
    beta0: float = 1.0
    beta_decay: float = 0.5
    epochs: int = 10
    batch_size: int = 256
    lr: float = 1e-3
    hold: int = 1

    def __post_init__(self) -> None:
        for n in ("iterations", "steps_per_iteration", "epochs", "batch_size", "hold"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"DAggerConfig.{n} must be a positive integer, got {v!r}")
        for n, lo, hi in (("beta0", 0.0, 1.0), ("beta_decay", 0.0, 1.0)):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise ValueError(f"DAggerConfig.{n} must be in [{lo}, {hi}], got {v!r}")
        if isinstance(self.lr, bool) or not isinstance(self.lr, (int, float)) or not 0 < self.lr < 1:
            raise ValueError(f"DAggerConfig.lr must be in (0, 1), got {self.lr!r}")

    def beta(self, i: int) -> float:
        return float(self.beta0 * self.beta_decay**i)


@dataclass
class Dataset:
    """The aggregated dataset: raw observations, expert actions, which policy acted, iteration."""

    obs: list[np.ndarray]
    actions: list[np.ndarray]
    expert_acted: list[np.ndarray]
    iteration: list[np.ndarray]

    @classmethod
    def empty(cls) -> Dataset:
        return cls([], [], [], [])

    def add(self, obs: np.ndarray, actions: np.ndarray, expert_acted: np.ndarray, iteration: int) -> None:
        self.obs.append(np.asarray(obs, np.float32))
        self.actions.append(np.asarray(actions, np.float32))
        self.expert_acted.append(np.asarray(expert_acted, bool))
        self.iteration.append(np.full(len(obs), iteration, np.int32))

    def __len__(self) -> int:
        return int(sum(len(a) for a in self.obs))

    def arrays(self) -> dict[str, np.ndarray]:
        if not self.obs:
            return {"obs": np.zeros((0, 0), np.float32), "actions": np.zeros((0, 0), np.float32),
                    "expert_acted": np.zeros(0, bool), "iteration": np.zeros(0, np.int32)}  # fmt: skip
        cat = np.concatenate
        return {"obs": cat(self.obs), "actions": cat(self.actions), "expert_acted": cat(self.expert_acted),
                "iteration": cat(self.iteration)}  # fmt: skip

    def save(self, path: Path) -> None:
        np.savez_compressed(path, **self.arrays())

    @classmethod
    def load(cls, path: Path) -> Dataset:
        with np.load(path) as z:
            d = cls.empty()
            for it in np.unique(z["iteration"]):
                m = z["iteration"] == it
                d.add(z["obs"][m], z["actions"][m], z["expert_acted"][m], int(it))
            return d


def student_actions(model, obs_norm: np.ndarray) -> th.Tensor:
    """The student's deterministic (mean) action for normalised observations, differentiable."""
    policy = model.policy
    features = policy.extract_features(th.as_tensor(obs_norm, dtype=th.float32), policy.pi_features_extractor)
    latent_pi = policy.mlp_extractor.forward_actor(features)
    return policy.action_net(latent_pi)


def _student_params(model) -> list[th.nn.Parameter]:
    policy = model.policy
    return [*policy.features_extractor.parameters(), *policy.mlp_extractor.policy_net.parameters(),
            *policy.action_net.parameters()]  # fmt: skip


def _fit(model, norm, data: Dataset, cfg: DAggerConfig, gen: th.Generator, opt: th.optim.Optimizer) -> float:
    """``cfg.epochs`` passes of minibatch Adam on the MSE between the student's and the expert's
    actions over the whole dataset; the mean loss of the last epoch."""
    arr = data.arrays()
    x = th.as_tensor(norm.normalize_obs(arr["obs"]), dtype=th.float32)
    y = th.as_tensor(np.clip(arr["actions"], -1.0, 1.0), dtype=th.float32)
    n = len(x)
    last = []
    for _ in range(cfg.epochs):
        perm = th.randperm(n, generator=gen)
        last = []
        for s in range(0, n, cfg.batch_size):
            idx = perm[s : s + cfg.batch_size]
            loss = th.nn.functional.mse_loss(student_actions(model, x[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            last.append(float(loss.detach()))
    return float(np.mean(last))


def _expert_mbc(venv):
    return MBC(venv)


def _expert_annc(venv):
    return ANNC(venv)


class PerEnvExpert:
    """One stateful expert per sub-env of an SB3 ``VecEnv`` (``venv.envs``), each bound to its
    own env, so one env's reset (a new scenario drawn by the mix) never touches another's plan,
    warm start or observer.

    The honest NMPC keeps state between calls: it solves every MPC period (its input held over
    the env periods in between) and its load observer integrates the measured velocities against
    the force actually applied (``ControllerInput.tau``, whoever chose it).  Called at every env
    step on the states the learner reaches, its answer is what the NMPC would apply at that step
    had it been in the loop since the episode began: the held value of its last plan, and a new
    solve, warm-started from the previous one, at each MPC period.
    """

    def __init__(self, venv, factory: Callable[[Any], Any]) -> None:
        envs = getattr(venv, "envs", None)
        if envs is None:
            raise ValueError(f"PerEnvExpert needs an SB3 VecEnv with .envs (a DummyVecEnv), got {type(venv).__name__}")
        self.experts = [factory(e) for e in envs]
        self._taken = [0] * len(self.experts)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        start = np.zeros(len(obs), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        acts = [np.asarray(e.predict(obs[i], episode_start=start[i : i + 1])[0], np.float32).reshape(-1)
                for i, e in enumerate(self.experts)]  # fmt: skip
        return np.stack(acts), state

    def take_solve_times(self) -> list[float]:
        """The wall times (s) of every solve since the last call (empty for a non-MPC expert)."""
        out: list[float] = []
        for i, e in enumerate(self.experts):
            t = getattr(e, "solve_times", [])
            out.extend(t[self._taken[i] :])
            self._taken[i] = len(t)
        return out


def _expert_nmpc(venv):
    from baselines.mpc import NMPC  # the mpc extra (CasADi): imported only when an MPC teaches

    return PerEnvExpert(venv, NMPC)


def nmpc_expert(params: dict[str, Any], *, family: str = "") -> Callable[[Any], Any]:
    """The honest NMPC expert with other settings than the default (a sweep family's
    ``expert_params``: :class:`baselines.mpc.NMPCParams` fields), one per env.  The fields are
    checked here, before any env is built: an unknown name or a bad value is a ``ValueError``
    naming it.  A larger ``tighten`` makes the teacher keep a wider predicted margin, room the
    student's imitation error can use without leaving the bounds."""
    from baselines.mpc import NMPC, NMPCParams  # the mpc extra (CasADi), as in _expert_nmpc

    where = f"family {family}: " if family else ""
    if not isinstance(params, dict):
        raise ValueError(f"{where}expert_params must be a mapping of NMPCParams fields, got {params!r}")
    unknown = set(params) - set(NMPCParams.__dataclass_fields__)
    if unknown:
        raise ValueError(f"{where}expert_params: unknown NMPCParams fields {sorted(unknown)}")
    p = NMPCParams(**params)
    return lambda venv: PerEnvExpert(venv, lambda env: NMPC(env, p))


#: Experts by name: ``factory(venv) -> predictor``, bound to the unnormalised training env.
#: ``nmpc`` is the honest MPC (:class:`baselines.NMPC`: believed model, measured state, load
#: observer), one instance per env (:class:`PerEnvExpert`); every label at an MPC period costs
#: one IPOPT solve.
EXPERTS: dict[str, Callable[[Any], Any]] = {"mbc": _expert_mbc, "annc": _expert_annc, "nmpc": _expert_nmpc}


def make_expert(name: str, params: dict[str, Any] | None = None, *, family: str = "") -> Callable[[Any], Any]:
    """The per-env factory of expert ``name`` of :data:`EXPERTS`, with ``params``
    (:class:`baselines.mpc.NMPCParams` fields, the NMPC only; see :func:`nmpc_expert`) or its
    defaults.  Checked before any env is built: an unknown name, or settings for an expert other
    than the NMPC, is a ``ValueError`` naming it (and ``family``, a sweep family's name)."""
    where = f"family {family}: " if family else ""
    if name not in EXPERTS:
        raise ValueError(f"{where}expert = {name!r} is invalid: expected one of {sorted(EXPERTS)}")
    if params is None:
        return EXPERTS[name]
    if name != "nmpc":
        raise ValueError(f"{where}expert_params applies to expert nmpc only, got expert {name!r}")
    return nmpc_expert(params, family=family)


def dagger(
    venv,
    expert_factory: Callable[[Any], Any],
    cfg: DAggerConfig,
    *,
    seed: int,
    net_arch: tuple[int, ...] = (64, 64),
    activation: str = "tanh",
    norm_obs: bool = True,
    model=None,
    norm=None,
    data: Dataset | None = None,
    start_iteration: int = 0,
    on_iteration: Callable[[int, Any, Any, Dataset, dict], None] | None = None,
):
    """Run DAgger on ``venv`` (an SB3 VecEnv of the bare env); returns ``(model, norm, data, log)``.

    ``model``, ``norm``, ``data`` and ``start_iteration`` continue a previous run (resume);
    ``on_iteration(i, model, norm, data, row)`` is called after each refit (checkpoints).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    th.manual_seed(seed)
    if norm is None:
        norm = VecNormalize(venv, norm_obs=norm_obs, norm_reward=False, training=True)
    if model is None:
        act = {"tanh": th.nn.Tanh, "relu": th.nn.ReLU}[activation]
        model = PPO("MlpPolicy", norm, seed=seed, device="cpu", verbose=0, n_steps=8, batch_size=8,
                    policy_kwargs={"net_arch": {"pi": list(net_arch), "vf": [8]}, "activation_fn": act})  # fmt: skip
    data = Dataset.empty() if data is None else data
    opt = th.optim.Adam(_student_params(model), lr=cfg.lr)
    expert = expert_factory(venv)
    rng = np.random.default_rng([seed, 0xDA66E4])  # the β coin; the env draws from its own np_random
    gen = th.Generator().manual_seed(seed)
    n_envs = venv.num_envs
    log: list[dict[str, Any]] = []
    norm.training = True
    obs_norm = norm.reset()
    raw = norm.get_original_obs()
    start = np.ones(n_envs, dtype=bool)
    count = np.zeros(n_envs, np.int64)  # env steps since each row's episode began
    held = np.zeros((n_envs, 2), np.float32)
    for it in range(start_iteration, cfg.iterations):
        beta = cfg.beta(it)
        t0 = time.perf_counter()
        n_steps = max(cfg.steps_per_iteration // n_envs, 1)
        mismatch = []
        for _ in range(n_steps):
            # the expert reads the env's own elements (the wrappers of agents.envs.observer and
            # agents.envs.preview append more, for the student only)
            a_exp = np.asarray(expert.predict(raw[:, :OBS_DIM], episode_start=start)[0], np.float32)
            count[start] = 0
            decide = count % cfg.hold == 0  # the rows that choose an action (all of them with hold 1)
            with th.no_grad():
                a_stu = np.clip(student_actions(model, obs_norm[decide]).numpy(), -1.0, 1.0)
            use_expert = rng.random(n_envs) < beta  # drawn every step, so hold 1 is the classic loop
            held[decide] = np.where(use_expert[decide, None], a_exp[decide], a_stu)
            data.add(raw[decide], a_exp[decide], use_expert[decide], it)
            mismatch.extend(np.mean((a_stu - np.clip(a_exp[decide], -1, 1)) ** 2, axis=1))
            obs_norm, _, dones, _ = norm.step(held.copy())
            raw = norm.get_original_obs()
            start = np.asarray(dones, bool)
            count += 1
        collect = time.perf_counter() - t0
        loss = _fit(model, norm, data, cfg, gen, opt)
        take = getattr(expert, "take_solve_times", None)
        solves = take() if take is not None else []  # an MPC expert's solves this round
        row = {"iteration": it, "beta": beta, "dataset": len(data), "on_policy_mse": float(np.mean(mismatch)),
               "fit_mse": loss, "collect_s": collect, "fit_s": time.perf_counter() - t0 - collect,
               "expert_solves": len(solves), "expert_solve_s": float(np.sum(solves)) if solves else 0.0,
               "expert_solve_median_s": float(np.median(solves)) if solves else math.nan}  # fmt: skip
        log.append(row)
        if on_iteration is not None:
            on_iteration(it, model, norm, data, row)
    model.num_timesteps = len(data)
    return model, norm, data, log


def train_dagger(fam, cfg, *, seed: int, out, resume: bool) -> None:
    """Sweep trainer (kind ``dagger``): the env of ``cfg`` (a bare-env entry: scenario, mix, time
    limit, ``n_envs``, policy ``net_arch``), options ``expert`` and :class:`DAggerConfig` fields;
    ``n_timesteps`` of ``cfg`` caps the environment steps (``iterations x steps_per_iteration``).
    Checkpoints after every iteration (student, normaliser, dataset); ``resume`` continues."""
    th.set_num_threads(1)
    if cfg.controller is not None:
        raise ValueError(f"family {fam.name}: kind dagger needs the bare env UnderactuatedUSV-v0, got {cfg.env_id}")
    opts = dict(fam.options)
    expert_name = opts.pop("expert", "mbc")
    expert_params = opts.pop("expert_params", None)
    factory = make_expert(expert_name, expert_params, family=fam.name)
    observer = opts.pop("observer", False)  # the student reads the NMPC's load estimate and last input
    if not isinstance(observer, bool) or (observer and expert_name != "nmpc"):
        raise ValueError(f"family {fam.name}: option observer must be true or false, and true needs expert nmpc; "
                         f"got {observer!r} with expert {expert_name!r}")  # fmt: skip
    preview = opts.pop("preview", None)  # the student reads the reference ahead (agents.envs.preview)
    if preview is not None:
        preview = list(check_horizons(preview, f"family {fam.name}: option preview"))
    known = set(DAggerConfig.__dataclass_fields__)
    if set(opts) - known:
        raise ValueError(
            f"family {fam.name}: unknown dagger options {sorted(set(opts) - known)}; allowed: {sorted(known)}"
        )
    dcfg = DAggerConfig(**opts)
    if dcfg.iterations * dcfg.steps_per_iteration > cfg.n_timesteps:
        dcfg = DAggerConfig(**{**asdict(dcfg), "iterations": max(cfg.n_timesteps // dcfg.steps_per_iteration, 1)})
    seeding.check_train_seed(seed, cfg.n_envs)
    out = Path(out)
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    ek = cfg.env_kwargs
    venv = make_vec(cfg.n_envs, monitor_dir=str(out / "monitor"), monitor_append=resume, scenario=ek.scenario,
                    mix=ek.mix, max_episode_steps=ek.max_episode_steps,
                    terminate_on_violation=ek.terminate_on_violation)  # fmt: skip
    venv.seed(seed)
    augmentations: list[aug.Augmentation] = []
    if dcfg.hold > 1:
        augmentations.append(HoldDecisions(dcfg.hold))
    if observer:
        from baselines.mpc import NMPCParams  # the mpc extra (CasADi), needed only with an MPC teacher

        # the teacher's own time constant: the student reads exactly the estimate the teacher uses
        augmentations.append(LoadEstimate(NMPCParams(**(expert_params or {})).observer_time_constant))
    if preview is not None:
        augmentations.append(ReferencePreview(preview))
    venv = aug.wrap_env(venv, augmentations)
    arch = cfg.policy_kwargs.net_arch
    pi = tuple(dict(arch)["pi"]) if arch and not isinstance(arch[0], int) else tuple(arch)
    model = norm = data = None
    start_it, sessions = 0, []
    if resume:
        run = json.loads((out / RUN_FILE).read_text())
        sessions = run["sessions"]
        state = json.loads((out / "checkpoints" / "dagger.json").read_text())
        start_it = state["iteration"] + 1
        norm = VecNormalize.load(str(out / "checkpoints" / "vecnormalize.pkl"), venv)
        model = PPO.load(out / "checkpoints" / f"model_{state['dataset']}_steps.zip", env=norm, device="cpu")
        data = Dataset.load(out / "checkpoints" / "dataset.npz")
    session = {"from_iteration": start_it, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
               "argv": ["python", "-m", "agents.lab.sweep", f"family={fam.name}", f"seed={seed}"]}  # fmt: skip
    sessions.append(session)
    (out / RUN_FILE).write_text(json.dumps({"algo": "dagger", "env_id": cfg.env_id, "seed": seed, "name": fam.name,
                                            "config_path": fam.config, "sessions": sessions}, indent=2))  # fmt: skip
    log_path = out / "progress.csv"

    def checkpoint(it, model, norm, data, row):
        ck = out / "checkpoints"
        for old in ck.glob("model_*_steps.zip"):
            old.unlink()
        model.save(ck / f"model_{len(data)}_steps.zip")
        norm.save(str(ck / "vecnormalize.pkl"))
        data.save(ck / "dataset.npz")
        (ck / "dagger.json").write_text(json.dumps({"iteration": it, "dataset": len(data)}))
        new = not log_path.exists()
        with open(log_path, "a", encoding="utf-8") as fh:
            if new:
                fh.write(",".join(row) + "\n")
            fh.write(",".join(str(v) for v in row.values()) + "\n")

    t0 = time.perf_counter()
    model, norm, data, log = dagger(venv, factory, dcfg, seed=seed, net_arch=pi,
                                  activation=cfg.policy_kwargs.activation_fn, model=model, norm=norm, data=data,
                                  start_iteration=start_it, on_iteration=checkpoint)  # fmt: skip
    session["wall_time_s"] = time.perf_counter() - t0
    norm.training = False
    meta = {
        "name": fam.name, "algo": "ppo", "algo_class": "stable_baselines3.ppo.ppo.PPO", "env_id": cfg.env_id,
        "controller": None, "residual_kwargs": {}, "seed": seed, "train_seeds": [seed, seed + cfg.n_envs - 1],
        "eval_seed_range": [seeding.EVAL_SEEDS.start, seeding.EVAL_SEEDS.stop], "trainer": "dagger",
        "expert": expert_name, "expert_params": expert_params, "dagger": asdict(dcfg),
        "augmentations": aug.records(augmentations),
        "timesteps": len(data), "num_timesteps": len(data),
        "wall_time_s": sum(s.get("wall_time_s", 0.0) for s in sessions), "sessions": sessions,
        "versions": versions(), "config_path": fam.config, "config": cfg.to_dict(),
        "training_distribution": ek.mix or ek.scenario, "model_file": "model.zip",
        "vecnormalize_file": "vecnormalize.pkl", "torch_threads": 1,
        # this session's expert solves (an MPC expert): how many, and their summed wall time
        "expert_solves": int(sum(r["expert_solves"] for r in log)),
        "expert_solve_s": float(sum(r["expert_solve_s"] for r in log)),
    }  # fmt: skip
    save_agent(model, out, meta=meta)
    (out / RUN_FILE).write_text(json.dumps({**json.loads((out / RUN_FILE).read_text()), "sessions": sessions},
                                           indent=2))  # fmt: skip
    venv.close()
