"""The reference ahead (agents.envs.preview): the appended elements against the references' closed
forms in the measured heading's frame, at every step of noisy closed loops across resets; the
checks of the preview times; an agent that reads the preview is saved, loaded behind the
wrapper, and rebuilt as a base from the measurement alone."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import usv_gym
from agents.envs import make_vec
from agents.envs.preview import DEFAULT_HORIZONS, PreviewVecEnv, check_horizons, preview_features
from agents.format import MANIFEST_FILE, AgentFileError
from agents.policies import load_agent
from agents.policies.registry import make_residual_vec_env
from baselines.policy import make_reader
from usv_gym.core import OBS_DIM
from usv_gym.references import PaperLineEllipse, StraightLine
from usv_gym.scenarios import get_scenario, stressed


def _line_ellipse(t, ref):
    """η_d of §5's line-ellipse from its definition (PaperLineEllipse docstring), not the kernel."""
    s = t - ref.t_c
    if s <= 0:
        return np.array([ref.speed * t, 0.0, 0.0])
    return np.array([ref.speed * ref.t_c + ref.a * math.sin(ref.omega * s), ref.b - ref.b * math.cos(ref.omega * s),
                     ref.omega * s])  # fmt: skip


def _body(d, psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])


@pytest.mark.parametrize("kind", ["line", "line-ellipse"])
def test_the_appended_elements_are_the_reference_ahead_in_the_measured_headings_frame(kind):
    # sensor noise: the frame is the *measured* heading's (that of the observation's u_d, v_d);
    # 70-step episodes of 0.1 s cross resets, and the line-ellipse's switch at t_c = 4 s lies
    # inside the 3 s preview for the steps from 1 s on
    base = stressed(get_scenario("cybership-lab"), "noisy")
    ref = StraightLine(speed=0.25, heading=0.7) if kind == "line" else PaperLineEllipse(
        t_c=4.0, speed=0.3, a=3.0, b=2.0, omega=0.1)  # fmt: skip
    scen = base.replace(reference=ref)
    venv = DummyVecEnv([lambda: usv_gym.make(scen, max_episode_steps=70)] * 2)
    venv.seed(4)
    env = PreviewVecEnv(venv)
    assert env.observation_space.shape == (OBS_DIM + 3 * len(DEFAULT_HORIZONS),)
    read = make_reader(venv)
    rng = np.random.default_rng(2)
    obs, checked = env.reset(), 0
    for _ in range(150):
        ci, _ = read()
        for i in range(2):
            t, psi = float(ci.t[i]), float(ci.eta[i, 2])
            assert psi != 0.0
            for k, h in enumerate(DEFAULT_HORIZONS):
                if kind == "line":  # η_d(t + h) - η_d(t) = V h (cos θ, sin θ, 0)
                    d = np.array([0.25 * h * math.cos(0.7), 0.25 * h * math.sin(0.7), 0.0])
                else:
                    d = _line_ellipse(t + h, ref) - _line_ellipse(t, ref)
                np.testing.assert_allclose(obs[i, OBS_DIM + 3 * k : OBS_DIM + 3 * k + 3], _body(d, psi),
                                           rtol=1e-6, atol=1e-6)  # fmt: skip
                checked += 1
        last = obs
        obs, _, done, infos = env.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
        for i in np.flatnonzero(done):  # the env has reset: the ended episode keeps its last preview
            term = infos[i]["terminal_observation"]
            assert term.shape == env.observation_space.shape
            np.testing.assert_array_equal(term[OBS_DIM:], last[i, OBS_DIM:])
    assert checked == 150 * 2 * len(DEFAULT_HORIZONS)


def test_a_preview_across_the_switch_shows_the_turn_before_it_comes():
    # 1 s before §5's switch the 0.5 s preview is still the straight line, the 1.5 s one turns:
    # Δψ_d(h) = ω (t + h - t_c) once t + h > t_c
    ref = PaperLineEllipse(t_c=10.0, speed=0.3, a=3.0, b=2.0, omega=0.1)
    f = preview_features(9.0, 0.0, ref, (0.5, 1.5)).reshape(2, 3)
    np.testing.assert_allclose(f[0], [0.15, 0.0, 0.0], atol=1e-12)
    assert f[1, 2] == pytest.approx(0.05, abs=1e-12) and f[1, 1] > 0


@pytest.mark.parametrize("bad", [[], [0.0], [1.0, 1.0], [2.0, 1.0], [math.nan], [True], "1", None])
def test_bad_preview_times_are_refused_naming_them(bad):
    with pytest.raises(ValueError, match="strictly increasing list of times > 0"):
        check_horizons(bad, "preview")
    with pytest.raises(ValueError, match="SB3 VecEnv"):
        PreviewVecEnv(object())
    assert check_horizons([1, 2.5]) == (1.0, 2.5)


def _preview_sweep(tmp_path, preview):
    cfg = tmp_path / "bare.yml"
    cfg.write_text(
        "UnderactuatedUSV-v0:\n  n_timesteps: 400\n  n_envs: 2\n"
        "  env_kwargs: {scenario: cybership-lab, mix: lab, max_episode_steps: 60}\n"
        "  policy_kwargs: {net_arch: {pi: [16], vf: [8]}, activation_fn: tanh}\n"
    )
    return {"name": "d", "seeds": [51],
            "families": [{"name": "dagger-preview", "kind": "dagger", "algo": "ppo", "env": "UnderactuatedUSV-v0",
                          "config": str(cfg), "options": {"expert": "mbc", "iterations": 2, "steps_per_iteration": 200,
                                                          "epochs": 2, "hold": 5, "preview": preview}}],
            "evaluation": {"scenarios": ["cybership-lab"], "episodes": 1, "baselines": [],
                           "max_steps": 20}}  # fmt: skip


@pytest.fixture(scope="module")
def preview_agent(tmp_path_factory):
    """A held DAgger student (MBC teacher) that reads a 1 s and 2 s preview, trained by the sweep."""
    from agents.lab import sweep as sw

    tmp = tmp_path_factory.mktemp("preview")
    sw.run_sweep(sw.parse_sweep(_preview_sweep(tmp, [1.0, 2.0])), tmp / "o", use_ray=False, report=lambda _: None)
    return tmp / "o" / "runs" / "dagger-preview" / "seed-51"


def test_a_preview_student_records_its_times_and_loads_behind_the_wrapper(preview_agent, tmp_path):
    import shutil

    from .conftest import rewrite_agent

    man = json.loads((preview_agent / MANIFEST_FILE).read_text())
    assert man["augmentations"] == [{"kind": "hold", "periods": 5}, {"kind": "preview", "horizons": [1.0, 2.0]}]
    assert man["observation_space"]["shape"] == [OBS_DIM + 6]
    _, env = load_agent(preview_agent, make_vec(1, scenario="cybership-lab"))
    assert env.observation_space.shape == (OBS_DIM + 6,)
    agent = tmp_path / "a"
    shutil.copytree(preview_agent, agent)
    hold = {"kind": "hold", "periods": 5}
    rewrite_agent(agent, manifest={"augmentations": [hold, {"kind": "preview", "horizons": [2.0, 1.0]}]})
    with pytest.raises(
        AgentFileError, match=r"augmentations\[1\] \(preview\): field 'horizons' must be a non-empty, strictly"
    ):
        load_agent(agent, make_vec(1, scenario="cybership-lab"))
    # 30 elements, the policy reads 27
    rewrite_agent(agent, manifest={"augmentations": [hold, {"kind": "preview", "horizons": [1.0, 2.0, 3.0]}]})
    with pytest.raises(AgentFileError, match=r"(?s)'observation_space'.*\(27,\).*env's observation space.*\(30,\)"):
        load_agent(agent, make_vec(1, scenario="cybership-lab"))


def test_a_zero_residual_around_a_preview_student_reproduces_its_rollout_exactly(preview_agent):
    # the base rebuilds the preview from the measurement with the wrapper's own function
    from agents.evaluation.evaluate import make_eval_venv
    from agents.evaluation.suites import get_case

    n, steps = 2, 130
    cases = [get_case("lab-figure-eight"), get_case("cybership-lab", missing_ok=True) or "cybership-lab"]
    venv = make_eval_venv(cases, max_steps=57)
    venv.seed(10**9)
    policy, env = load_agent(preview_agent, venv)
    obs, state, start, own = env.reset(), None, np.ones(n, bool), []
    for _ in range(steps):
        a, state = policy.predict(obs, state, episode_start=start, deterministic=True)
        obs, _, start, infos = env.step(a)
        own.append([i["error"] for i in infos])
    venv2 = make_eval_venv(cases, max_steps=57)
    venv2.seed(10**9)
    res = make_residual_vec_env(venv2, "agent", controller_kwargs={"path": str(preview_agent)}, scale_fraction=0.3)
    res.reset()
    errors = []
    for _ in range(steps):
        _, _, _, infos = res.step(np.zeros((n, 2), np.float32))
        errors.append([i["error"] for i in infos])
    np.testing.assert_array_equal(np.array(errors), np.array(own))


@pytest.mark.parametrize("preview", [[], [3.0, 1.0], "3"])
def test_a_bad_preview_option_is_refused_before_anything_is_written(tmp_path, preview):
    from agents.lab import sweep as sw

    [fam] = sw.parse_sweep(_preview_sweep(tmp_path, preview)).families
    with pytest.raises(ValueError, match="family dagger-preview: option preview must be"):
        sw._trainer("dagger")(fam, sw._load_cfg(fam), seed=51, out=tmp_path / "o", resume=False)
    assert not (tmp_path / "o").exists()
