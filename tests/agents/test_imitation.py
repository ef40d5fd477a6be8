"""Behaviour cloning and DAgger (agents.training.imitation): cloning a linear expert, the aggregated dataset
growing with on-policy states at the β schedule's rate, an MBC expert on the real env, the sweep kind."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.training.imitation import DAggerConfig, Dataset, dagger, student_actions

W = np.array([[0.5, -0.3, 0.2, 0.0], [0.1, 0.4, -0.2, 0.3]])


class _LinEnv(gym.Env):
    """Observation x in [-1, 1]^4 drifting with the action; episodes of 50 steps."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.x = self.np_random.uniform(-1, 1, 4)
        return self.x.astype(np.float32), {}

    def step(self, action):
        self.t += 1
        self.x = np.clip(0.9 * self.x + 0.1 * np.r_[action, action] + self.np_random.normal(0, 0.1, 4), -1, 1)
        return self.x.astype(np.float32), 0.0, False, self.t >= 50, {}


class _LinearExpert:
    """a = W x, SB3 predict interface (reads the observation it is given)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.asarray(obs) @ W.T, state


def _venv(n=2):
    v = DummyVecEnv([_LinEnv] * n)
    v.seed(3)
    return v


def test_behaviour_cloning_of_a_linear_expert_reaches_near_zero_action_error():
    # one BC round (β = 1, only the expert acts) fits a = W x to a mean squared error < 1e-3 on
    # fresh states
    torch.set_num_threads(1)
    cfg = DAggerConfig(iterations=1, steps_per_iteration=2000, beta0=1.0, epochs=30, batch_size=64, lr=3e-3)
    model, norm, data, log = dagger(_venv(), lambda v: _LinearExpert(), cfg, seed=0, net_arch=(32,),
                                    norm_obs=False)  # fmt: skip
    assert data.arrays()["expert_acted"].all()
    x = np.random.default_rng(5).uniform(-1, 1, (500, 4)).astype(np.float32)
    with torch.no_grad():
        err = np.mean((student_actions(model, norm.normalize_obs(x)).numpy() - x @ W.T) ** 2)
    assert err < 1e-3, err


def test_dagger_dataset_grows_with_on_policy_states_at_the_beta_schedule():
    # each round adds steps_per_iteration labelled states; the share executed by the student is
    # about 1 - β_i (β = 1, 0.5, 0.25), every state carries the expert's label
    cfg = DAggerConfig(iterations=3, steps_per_iteration=1000, beta0=1.0, beta_decay=0.5, epochs=2, batch_size=128)
    seen = []
    model, norm, data, log = dagger(_venv(), lambda v: _LinearExpert(), cfg, seed=1, net_arch=(16,),
                                    on_iteration=lambda i, m, n, d, row: seen.append(len(d)))  # fmt: skip
    assert seen == [1000, 2000, 3000] and [r["dataset"] for r in log] == seen
    arr = data.arrays()
    for i, beta in enumerate((1.0, 0.5, 0.25)):
        m = arr["iteration"] == i
        assert m.sum() == 1000
        assert abs(arr["expert_acted"][m].mean() - beta) < 0.06
        np.testing.assert_allclose(arr["actions"][m], arr["obs"][m] @ W.T, atol=1e-6)


def test_dataset_round_trip(tmp_path):
    # saved and loaded, the aggregated dataset is the same arrays
    d = Dataset.empty()
    d.add(np.ones((3, 4)), np.zeros((3, 2)), np.array([True, False, True]), 0)
    d.add(2 * np.ones((2, 4)), np.ones((2, 2)), np.array([False, False]), 1)
    d.save(tmp_path / "d.npz")
    e = Dataset.load(tmp_path / "d.npz")
    for k, v in d.arrays().items():
        np.testing.assert_array_equal(v, e.arrays()[k])


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="beta0"):
        DAggerConfig(beta0=1.5)
    with pytest.raises(ValueError, match="iterations"):
        DAggerConfig(iterations=0)


def _dagger_sweep(tmp_path, options, mix=None):
    """A one-family, one-seed sweep of kind dagger on a tiny bare-env config (400 steps, 2 envs)."""
    cfg = tmp_path / "bare.yml"
    mix_kw = "" if mix is None else f"mix: {mix}, "
    cfg.write_text(
        "UnderactuatedUSV-v0:\n  n_timesteps: 400\n  n_envs: 2\n"
        f"  env_kwargs: {{scenario: paper, {mix_kw}max_episode_steps: 60}}\n"
        "  policy_kwargs: {net_arch: {pi: [16], vf: [8]}, activation_fn: tanh}\n"
    )
    return {"name": "d", "seeds": [51],
            "families": [{"name": "dagger-mbc", "kind": "dagger", "algo": "ppo", "env": "UnderactuatedUSV-v0",
                          "config": str(cfg), "options": options}],
            "evaluation": {"scenarios": ["paper"], "episodes": 1, "baselines": [], "max_steps": 20}}  # fmt: skip


def test_mbc_expert_through_the_sweep_is_saved_loaded_and_resumed(tmp_path):
    # the dagger kind on the real env with MBC as expert (reads the env like it does alone): the
    # student saved as an agent, evaluated through agents.format; removing DONE resumes after the last
    # finished iteration instead of starting over
    from agents.lab import sweep as sw

    raw = _dagger_sweep(
        tmp_path, {"expert": "mbc", "iterations": 2, "steps_per_iteration": 200, "epochs": 2}, mix="paper-wide"
    )
    out = tmp_path / "o"
    sw.run_sweep(sw.parse_sweep(raw), out, use_ray=False, report=lambda _: None)
    run = out / "runs" / "dagger-mbc" / "seed-51"
    meta = json.loads((run / "meta.json").read_text())
    assert meta["expert"] == "mbc" and meta["num_timesteps"] == 400
    assert json.loads((out / "aggregate.json").read_text())["families"]["dagger-mbc"]["paper"]["n_seeds"] == 1
    # interrupted after iteration 0: the checkpoint says so, the rerun does only iteration 1
    (run / sw.DONE_FILE).unlink()
    (run / "checkpoints" / "dagger.json").write_text(json.dumps({"iteration": 0, "dataset": 400}))
    s = sw.run_sweep(sw.parse_sweep(raw), out, use_ray=False, evaluate=False, report=lambda _: None)
    assert [r["status"] for r in s["trained"]] == ["resumed"]
    sessions = json.loads((run / "run.json").read_text())["sessions"]
    assert [x["from_iteration"] for x in sessions] == [0, 1]


class _Recorder:
    """Wraps an expert: remembers the observation of every call (the states it labels)."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.seen.append(np.array(obs, copy=True))
        return self.inner.predict(obs, state, episode_start, deterministic)


def test_labels_are_the_experts_actions_at_the_states_the_mixture_visits():
    # with β = 0 (the student alone acts) the dataset's states are exactly the observations the
    # expert was asked about, step by step, and each label is its answer there
    rec: list[_Recorder] = []

    def factory(v):
        rec.append(_Recorder(_LinearExpert()))
        return rec[0]

    cfg = DAggerConfig(iterations=1, steps_per_iteration=200, beta0=0.0, epochs=1, batch_size=64)
    _, _, data, _ = dagger(_venv(), factory, cfg, seed=2, net_arch=(8,))
    arr = data.arrays()
    assert not arr["expert_acted"].any()
    np.testing.assert_array_equal(arr["obs"], np.concatenate(rec[0].seen))
    np.testing.assert_allclose(arr["actions"], arr["obs"] @ W.T, atol=1e-6)


def test_nmpc_expert_with_beta_one_is_the_nmpcs_own_closed_loop_per_env():
    # the NMPC expert (one stateful NMPC per env, solving every 0.1 s, holding between) in a
    # 2-env lab-mix DummyVecEnv with β = 1 labels and applies, step for step and across an episode
    # boundary (a new mix draw), exactly what a lone NMPC does on a 1-env copy of each env
    pytest.importorskip("casadi")
    from agents.envs import make_vec
    from agents.training.imitation import EXPERTS
    from baselines.mpc import NMPC

    kw = {"scenario": "cybership-lab", "mix": "lab", "max_episode_steps": 12}
    venv = make_vec(2, **kw)
    venv.seed(7)
    cfg = DAggerConfig(iterations=1, steps_per_iteration=40, beta0=1.0, epochs=1, batch_size=16)
    _, _, data, log = dagger(venv, EXPERTS["nmpc"], cfg, seed=7, net_arch=(8,))  # the model seeds the envs 7, 8
    arr = data.arrays()
    assert arr["expert_acted"].all() and len(arr["obs"]) == 40
    assert log[0]["expert_solves"] == 2 * (3 + 2)  # per env: 20 steps = 12 (solves at 0, 5, 10) + 8 (0, 5)
    for i in range(2):
        lone = make_vec(1, **kw)
        lone.seed(7 + i)
        mpc = NMPC(lone)
        obs, start = lone.reset(), np.ones(1, bool)
        for k in range(20):
            a = mpc.predict(obs, episode_start=start)[0]
            np.testing.assert_array_equal(arr["obs"][2 * k + i], obs[0])
            np.testing.assert_array_equal(arr["actions"][2 * k + i], a[0])
            obs, _, done, _ = lone.step(a)
            start = done


def test_held_policy_decides_every_hold_steps_per_row_and_restarts_with_the_episode():
    # rows decide at their own episode steps 0, hold, 2 hold, ...; an episode start restarts the
    # count; hold 1 is the wrapped policy; a bad hold is refused with its value
    from agents.envs.held import HeldPolicy

    pol = HeldPolicy(_LinearExpert(), 3)
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (8, 2, 4))
    starts = np.zeros((8, 2), bool)
    starts[0] = True
    starts[4, 1] = True  # row 1 begins a new episode at step 4
    state, got = None, []
    for k in range(8):
        a, state = pol.predict(obs[k], state=state, episode_start=starts[k])
        got.append(a)
    decided = {0: [0, 0, 0, 3, 3, 3, 6, 6], 1: [0, 0, 0, 3, 4, 4, 4, 7]}
    for row, src in decided.items():
        for k in range(8):
            np.testing.assert_allclose(got[k][row], obs[src[k], row] @ W.T, atol=1e-6)
    one = HeldPolicy(_LinearExpert(), 1)
    x = rng.uniform(-1, 1, (5, 4))
    np.testing.assert_allclose(one.predict(x)[0], x @ W.T, atol=1e-6)
    for bad in (0, 2.0, True):
        with pytest.raises(ValueError, match="hold"):
            HeldPolicy(_LinearExpert(), bad)
    with pytest.raises(ValueError, match="hold"):
        DAggerConfig(hold=0)


def test_with_a_hold_only_the_decision_steps_are_labelled_and_the_student_holds():
    # hold 4, β = 0 (the student alone acts): the dataset holds the expert's answers at the decision
    # steps only (every 4th of each env's episode steps, episodes of 50 steps restart the count),
    # and between decisions the env gets the action decided last
    rec: list[_Recorder] = []

    def factory(v):
        rec.append(_Recorder(_LinearExpert()))
        return rec[0]

    cfg = DAggerConfig(iterations=1, steps_per_iteration=240, beta0=0.0, epochs=1, batch_size=64, hold=4)
    venv = _venv()
    applied = []
    step_async = venv.step_async

    def spy(actions):
        applied.append(np.array(actions, copy=True))
        return step_async(actions)

    venv.step_async = spy
    _, _, data, _ = dagger(venv, factory, cfg, seed=2, net_arch=(8,), norm_obs=False)
    arr = data.arrays()
    seen = np.stack(rec[0].seen)  # (120 steps, 2 envs, 4)
    ep_step = np.arange(120) % 50
    decide = ep_step % 4 == 0
    np.testing.assert_array_equal(arr["obs"], seen[decide].reshape(-1, 4))
    np.testing.assert_allclose(arr["actions"], arr["obs"] @ W.T, atol=1e-6)
    acts = np.stack(applied)
    for k in np.flatnonzero(~decide):
        np.testing.assert_array_equal(acts[k], acts[k - 1])
    assert len(arr["obs"]) == 2 * decide.sum()


@pytest.mark.parametrize("solver", ["ipopt", "rti"])
def test_nmpc_expert_with_a_hold_of_one_mpc_period_labels_fresh_solves_only(solver):
    # hold 5 (the MPC period over the env's on the lab ship), β = 1: the env sees exactly the lone
    # NMPC's closed loop, and the dataset has one row per solve: its state and the solve's input;
    # the same with the real-time mode as teacher (expert_params {solver: rti})
    pytest.importorskip("casadi")
    from agents.envs import make_vec
    from agents.training.imitation import EXPERTS, nmpc_expert
    from baselines.mpc import NMPC, NMPCParams

    kw = {"scenario": "cybership-lab", "mix": "lab", "max_episode_steps": 12}
    venv = make_vec(2, **kw)
    venv.seed(7)
    cfg = DAggerConfig(iterations=1, steps_per_iteration=40, beta0=1.0, epochs=1, batch_size=16, hold=5)
    factory = EXPERTS["nmpc"] if solver == "ipopt" else nmpc_expert({"solver": solver})
    _, _, data, log = dagger(venv, factory, cfg, seed=7, net_arch=(8,))
    arr = data.arrays()
    assert log[0]["expert_solves"] == 2 * (3 + 2) == len(arr["obs"])
    for i in range(2):
        lone = make_vec(1, **kw)
        lone.seed(7 + i)
        mpc = NMPC(lone, NMPCParams(solver=solver))
        obs, start = lone.reset(), np.ones(1, bool)
        rows = []
        for k in range(20):
            a = mpc.predict(obs, episode_start=start)[0]
            if (k if k < 12 else k - 12) % 5 == 0:
                rows.append((obs[0].copy(), a[0].copy()))
            obs, _, done, _ = lone.step(a)
            start = done
        for j, (o, a) in enumerate(rows):
            np.testing.assert_array_equal(arr["obs"][2 * j + i], o)
            np.testing.assert_array_equal(arr["actions"][2 * j + i], a)


def test_expert_params_give_each_env_an_nmpc_with_those_settings_and_bad_ones_are_refused(tmp_path):
    # expert_params (NMPCParams fields) reach every env's own NMPC; an unknown field, a bad value
    # and expert_params on a non-MPC expert fail before any env is built
    pytest.importorskip("casadi")
    from agents.envs import make_vec
    from agents.lab import sweep as sw
    from agents.training.imitation import nmpc_expert

    venv = make_vec(2, scenario="cybership-lab", max_episode_steps=12)
    expert = nmpc_expert({"tighten": 0.3, "horizon": 10})(venv)
    assert [(e.params.tighten, e.params.horizon) for e in expert.experts] == [(0.3, 10), (0.3, 10)]
    assert expert.experts[0].env is venv.envs[0] and expert.experts[1].env is venv.envs[1]
    with pytest.raises(ValueError, match=r"unknown NMPCParams fields \['colour'\]"):
        nmpc_expert({"colour": 1})
    with pytest.raises(ValueError, match="tighten"):
        nmpc_expert({"tighten": 1.5})
    raw = _dagger_sweep(
        tmp_path, {"expert": "mbc", "expert_params": {"tighten": 0.3}, "iterations": 1, "steps_per_iteration": 200}
    )
    [fam] = sw.parse_sweep(raw).families
    with pytest.raises(ValueError, match="expert_params applies to expert nmpc only"):
        sw._trainer("dagger")(fam, sw._load_cfg(fam), seed=51, out=tmp_path / "o", resume=False)
    assert not (tmp_path / "o").exists()  # refused before anything was written


@pytest.mark.parametrize("observer", [True, 1, "yes"])
def test_the_observer_option_needs_the_nmpc_expert_and_a_bool(tmp_path, observer):
    # the student reads the NMPC's own estimate, so only an NMPC teacher has one to read; a value
    # other than true/false is refused, before anything is written
    from agents.lab import sweep as sw

    expert = "mbc" if observer is True else "nmpc"
    raw = _dagger_sweep(tmp_path, {"expert": expert, "observer": observer, "iterations": 1, "steps_per_iteration": 200})
    [fam] = sw.parse_sweep(raw).families
    with pytest.raises(ValueError, match="option observer must be true or false, and true needs expert nmpc"):
        sw._trainer("dagger")(fam, sw._load_cfg(fam), seed=51, out=tmp_path / "o", resume=False)
    assert not (tmp_path / "o").exists()


def test_bench_reference_teacher_is_the_expert_with_the_settings_it_labelled_under():
    # `bench --reference teacher` times a student beside the expert that labelled it, as it was
    # configured (expert_params), not the default NMPC; a non-imitation agent has no teacher
    pytest.importorskip("casadi")
    from agents.envs import make_vec
    from agents.lab.teacher_timing import reference_factory
    from agents.training.imitation import EXPERTS

    venv = make_vec(1, scenario="cybership-lab", max_episode_steps=12)
    meta = {"expert": "nmpc", "expert_params": {"solver": "rti", "tighten": 0.15}}
    [mpc] = reference_factory(meta, "teacher")(venv).experts
    assert (mpc.params.solver, mpc.params.tighten) == ("rti", 0.15)
    [default] = reference_factory(meta, "nmpc")(venv).experts
    assert (default.params.solver, default.params.tighten) == ("ipopt", 0.05)
    assert reference_factory({"expert": "mbc", "expert_params": None}, "teacher") is EXPERTS["mbc"]
    with pytest.raises(ValueError, match="reference 'teacher' needs an agent trained by imitation"):
        reference_factory({"algo": "ppo"}, "teacher")
    with pytest.raises(ValueError, match="reference = 'lqr' is invalid"):
        reference_factory(meta, "lqr")
