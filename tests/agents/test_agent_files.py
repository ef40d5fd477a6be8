"""Agent files: nothing in an agent directory is executed, every file and field is checked, and any
corruption (truncation, flipped bytes, a deleted file, a forged field) gives an AgentFileError
naming the file; the shipped agents are in the safe format and act as they did."""

from __future__ import annotations

import json
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.envs import make_vec
from agents.evaluation.benchmark import find_agents
from agents.format import (
    MANIFEST_FILE,
    META_FILE,
    POLICY_FILE,
    REFERENCE_FILE,
    SB3_MODEL_FILE,
    SB3_VECNORM_FILE,
    TRAINED_DIR,
    VECNORM_FILE,
    AgentFileError,
)
from agents.policies import load_agent, verify_agent
from agents.training.sb3_files import convert_sb3_agent, load_sb3_agent
from agents.training.train import intact_checkpoint

from .conftest import rewrite_agent

FILES = (MANIFEST_FILE, POLICY_FILE, VECNORM_FILE, REFERENCE_FILE, META_FILE)
SHIPPED = find_agents(TRAINED_DIR)
ROOT = Path(__file__).resolve().parents[2]
SWEEP_RESULTS = ROOT / "results" / "sweep-main"
# a residual-MBC agent and a bare-env one, for the tests that tamper with a copy
RESIDUAL = next(d for d in SHIPPED if json.loads((d / META_FILE).read_text())["controller"] == "mbc")
BARE = next(d for d in SHIPPED if json.loads((d / META_FILE).read_text())["controller"] is None)


class _Payload:
    """A pickle that, when loaded, creates a marker file (standing in for any shell command)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_the_shipped_agents_are_pickle_free_and_verify():
    """Every shipped agent has a manifest whose hashes, fields, weights and statistics verify, and no pickle."""
    assert len(SHIPPED) >= 4
    for d in SHIPPED:
        m = verify_agent(d)
        assert not list(d.glob("*.pkl")) and not list(d.glob("*.zip")), d
        assert m["controller"] == json.loads((d / META_FILE).read_text())["controller"]
        assert m["normalization"] is not None and (d / VECNORM_FILE).exists()


@pytest.mark.parametrize("agent", SHIPPED, ids=lambda d: d.name)
def test_each_shipped_agent_is_its_familys_median_seed(agent):
    """agents/trained/<family> is, file for file, the run of the family's median training seed in the
    committed sweep (mean episode cost over every evaluated episode, agents.evaluation.stats.median_seed), and
    shipped.json says which seed that is."""
    from agents.evaluation import stats
    from agents.lab.sweep import AGENT_FILES, SHIP_FILE

    info = json.loads((agent / SHIP_FILE).read_text())
    assert info["family"] == agent.name
    rows = [
        r for p in sorted((SWEEP_RESULTS / "eval" / agent.name).glob("seed-*/*.csv")) for r in stats.read_episodes(p)
    ]
    assert sorted({int(r["train_seed"]) for r in rows}) == info["seeds"] and len(info["seeds"]) >= 5
    assert info["train_seed"] == stats.median_seed(rows, agent.name)
    run = SWEEP_RESULTS / "runs" / agent.name / f"seed-{info['train_seed']}"
    for pattern in AGENT_FILES:
        for f in run.glob(pattern):
            assert (agent / f.name).read_bytes() == f.read_bytes(), f.relative_to(run)


@pytest.mark.parametrize("agent", SHIPPED, ids=lambda d: d.name)
def test_converted_agents_give_the_actions_of_the_original_sb3_models(agent):
    """reference_actions.npz holds what the original SB3 model (model.zip, before conversion) answered on fixed
    inputs; the pickle-free policy gives those actions to float32 rounding.  Not bit for bit: the answers were
    recorded on another processor, and a float32 matrix product's rounding depends on the vector instructions
    the CPU's BLAS kernel uses (seen: 2e-7 between two x86_64 machines)."""
    policy, _ = load_agent(agent, make_vec(1, scenario="paper"))
    with np.load(agent / REFERENCE_FILE, allow_pickle=False) as ref:
        obs, actions = ref["observations"], ref["actions"]
    np.testing.assert_allclose(policy.predict(obs, deterministic=True)[0], actions, rtol=0, atol=2e-6)


def test_loading_never_opens_a_pickle_even_a_hostile_one(tmp_path):
    """A crafted vecnormalize.pkl / model.zip beside a safe agent is ignored (the marker is never created); an
    SB3-only directory is refused by default with the risk and the way out in the message."""
    marker = tmp_path / "pwned"
    agent = tmp_path / "agent"
    shutil.copytree(RESIDUAL, agent)
    for name in (SB3_VECNORM_FILE, SB3_MODEL_FILE):
        (agent / name).write_bytes(pickle.dumps(_Payload(marker)))
    load_agent(agent, make_vec(1, scenario="paper"))
    assert not marker.exists()
    sb3_only = tmp_path / "sb3"
    sb3_only.mkdir()
    shutil.copy(agent / META_FILE, sb3_only / META_FILE)
    shutil.copy(agent / SB3_MODEL_FILE, sb3_only / SB3_MODEL_FILE)
    with pytest.raises(AgentFileError, match="pickle and runs code"):
        load_agent(sb3_only, make_vec(1, scenario="paper"))
    assert not marker.exists()
    with pytest.raises(ValueError, match="trust=True"):
        convert_sb3_agent(sb3_only)
    assert not marker.exists()


def _state():
    return torch.random.get_rng_state().clone(), np.random.get_state()[1].copy()  # noqa: NPY002 - the legacy global must stay untouched


FUZZ = settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                HealthCheck.function_scoped_fixture])  # fmt: skip


@FUZZ
@given(name=st.sampled_from(FILES), how=st.sampled_from(["truncate", "flip", "delete", "append"]), data=st.data())
def test_any_corruption_of_any_file_is_refused_naming_a_file(tmp_path_factory, name, how, data):
    """Truncating, flipping a byte of, appending to or deleting any file of an agent raises AgentFileError naming
    the damaged file (or, for a manifest edit, the file or field it now contradicts); the env handed in and the
    global RNGs are untouched."""
    agent = tmp_path_factory.mktemp("agent") / "a"
    shutil.copytree(RESIDUAL, agent)
    path = agent / name
    raw = path.read_bytes()
    if how == "truncate":
        path.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
    elif how == "flip":
        i = data.draw(st.integers(0, len(raw) - 1))
        bit = data.draw(st.integers(0, 7))
        path.write_bytes(raw[:i] + bytes([raw[i] ^ (1 << bit)]) + raw[i + 1 :])
    elif how == "append":
        path.write_bytes(raw + data.draw(st.binary(min_size=1, max_size=16)))
    else:
        path.unlink()
    venv = make_vec(1, scenario="paper")
    before = _state()
    try:
        load_agent(agent, venv)
    except AgentFileError as exc:
        msg = str(exc)
    else:  # a flip inside the manifest's JSON whitespace-insensitive text can leave it equivalent
        assert how == "flip" and name == MANIFEST_FILE
        return
    assert torch.equal(before[0], _state()[0]) and np.array_equal(before[1], _state()[1])
    if name == MANIFEST_FILE:
        assert any(f in msg for f in FILES), msg
    else:
        assert name in msg, msg


@pytest.mark.parametrize(
    "manifest, meta, needle",
    [
        ({"env_id": "CartPole-v1"}, None, "'env_id'"),
        ({"controller": "annc"}, None, "'controller'"),
        (None, {"controller": "annc"}, "'controller'"),
        ({"algo": "a2c"}, None, "'algo'"),
        ({"format_version": 3}, None, "'format_version'"),
        ({"normalization": None}, None, "'normalization'"),
        ({"policy_kwargs": {"activation_fn": {"class": "os.system"}}}, None, "os.system"),
        ({"policy_kwargs": {"net_arch": {"pi": [8], "vf": [8]}}}, None, "array"),
        ({"observation_space": {"type": "Discrete"}}, None, "'observation_space.type'"),
        ({"action_space": {"type": "Box", "low": [-2, -2], "high": [2, 2], "shape": [2], "dtype": "float32"}},
         None, "'action_space'"),
        ({"residual_kwargs": {"gain": 3}}, None, "'residual_kwargs'"),
        ({"observation_space": {"type": "Box", "low": [-3000.0] * 23, "high": [1000.0] * 23, "shape": [23],
                                "dtype": "float32"}}, None, "'observation_space'"),
        ({"residual_kwargs": {"scale": [-1, 1]}}, None, "'residual_kwargs'"),
        ({"action_hold": 0}, None, "'action_hold'"),
        ({"action_hold": 2.5}, None, "'action_hold'"),
    ],
)  # fmt: skip
def test_forged_fields_are_refused_naming_the_field(tmp_path, manifest, meta, needle):
    """A consistent forgery (fields changed, hashes recomputed) still fails the field checks: wrong env id
    (CartPole), a controller other than the env id's, an unknown algo or format, dropped normalisation, a class
    outside the allowlist, another architecture than the weights, wrong spaces (also bounds other than the env's),
    bad residual settings."""
    agent = tmp_path / "a"
    shutil.copytree(RESIDUAL, agent)
    if manifest and "policy_kwargs" in manifest:
        full = json.loads((agent / MANIFEST_FILE).read_text())["policy_kwargs"]
        manifest = {"policy_kwargs": {**full, **manifest["policy_kwargs"]}}
    rewrite_agent(agent, manifest=manifest, meta=meta)
    with pytest.raises(AgentFileError, match=needle.replace("(", r"\(")):
        load_agent(agent, make_vec(1, scenario="paper"))


def test_an_agent_with_a_decision_period_loads_as_a_held_policy(tmp_path):
    """action_hold = 3 in the manifest: the loaded policy decides at steps 0, 3, 6 of an episode (the
    saved policy's action at those observations) and repeats that action in between."""
    from agents.envs.held import HeldPolicy

    agent = tmp_path / "a"
    shutil.copytree(BARE, agent)
    plain, _ = load_agent(agent, make_vec(1, scenario="paper"))
    rewrite_agent(agent, manifest={"action_hold": 3})
    held, _ = load_agent(agent, make_vec(1, scenario="paper"))
    assert isinstance(held, HeldPolicy) and held.hold == 3
    obs = np.random.default_rng(0).normal(size=(7, 21)).astype(np.float32)
    state, got = None, []
    for k, o in enumerate(obs):
        a, state = held.predict(o, state=state, episode_start=np.array([k == 0]))
        got.append(a)
    for k in range(7):
        np.testing.assert_array_equal(got[k], plain.predict(obs[k - k % 3], deterministic=True)[0])


def test_a_file_outside_the_format_or_a_path_is_refused(tmp_path):
    """The manifest cannot point at another path: only the format's fixed file names are accepted."""
    agent = tmp_path / "a"
    shutil.copytree(RESIDUAL, agent)
    man = json.loads((agent / MANIFEST_FILE).read_text())
    man["files"]["../../etc/passwd"] = man["files"][POLICY_FILE]
    (agent / MANIFEST_FILE).write_text(json.dumps(man))
    with pytest.raises(AgentFileError, match="no paths"):
        load_agent(agent, make_vec(1, scenario="paper"))


def test_missing_normalisation_is_an_error_not_a_different_policy(tmp_path):
    """Deleting vecnormalize.npz (or its manifest entry, re-hashed) fails loudly, never loads an unnormalised policy."""
    agent = tmp_path / "a"
    shutil.copytree(RESIDUAL, agent)
    (agent / VECNORM_FILE).unlink()
    with pytest.raises(AgentFileError, match="vecnormalize.npz: file is missing"):
        load_agent(agent, make_vec(1, scenario="paper"))


def test_trusted_sb3_agents_load_and_convert_to_the_same_actions(tmp_path, tiny_agent):
    """load_sb3_agent (trusted files only) loads an SB3 model.zip + vecnormalize.pkl (a missing pkl is an
    error when the run normalised), and its conversion acts identically."""
    ck = tiny_agent / "checkpoints"
    steps = max(int(p.stem.split("_")[1]) for p in ck.glob("model_*_steps.zip"))
    sb3 = tmp_path / "sb3"
    sb3.mkdir()
    shutil.copy(ck / f"model_{steps}_steps.zip", sb3 / SB3_MODEL_FILE)
    shutil.copy(tiny_agent / META_FILE, sb3 / META_FILE)
    with pytest.raises(AgentFileError, match="vecnormalize.pkl: file is missing"):
        load_sb3_agent(sb3, make_vec(1, scenario="paper"))
    shutil.copy(ck / f"model_vecnormalize_{steps}_steps.pkl", sb3 / SB3_VECNORM_FILE)
    model, env = load_sb3_agent(sb3, make_vec(1, scenario="paper"))
    out = convert_sb3_agent(sb3, tmp_path / "safe", trust=True)
    policy, env2 = load_agent(out, make_vec(1, scenario="paper"))
    obs = np.random.default_rng(2).normal(size=(64, 23)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], policy.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(env.obs_rms.mean, env2.obs_rms.mean)


def _resume_dir(tmp_path, tiny_agent) -> Path:
    run = tmp_path / "run"
    shutil.copytree(tiny_agent, run)
    return run


def test_resume_falls_back_to_the_newest_intact_checkpoint_and_says_so(tmp_path, tiny_agent):
    """A truncated newest model zip, or a missing newest normalisation file, is skipped with the reason; the
    previous checkpoint is used and named; with none intact the error names the directory."""
    from agents.training.config import load_config

    run = _resume_dir(tmp_path, tiny_agent)
    ck = run / "checkpoints"
    steps = sorted(int(p.stem.split("_")[1]) for p in ck.glob("model_*_steps.zip"))
    assert len(steps) >= 2
    meta = json.loads((run / META_FILE).read_text())
    cfg = load_config("ppo", meta["env_id"], meta["config_path"])
    from agents.format import ALGO_CLASSES

    cls = ALGO_CLASSES["ppo"]
    newest = ck / f"model_{steps[-1]}_steps.zip"
    newest.write_bytes(newest.read_bytes()[:100])
    said: list[str] = []
    assert intact_checkpoint(run, cfg, cls, report=said.append)[0] == steps[-2]
    assert "skipping the checkpoint at" in said[0] and newest.name in said[0]
    assert f"resuming from the checkpoint at {steps[-2]} steps" in said[-1]
    (ck / f"model_vecnormalize_{steps[-2]}_steps.pkl").unlink()
    said.clear()
    if len(steps) > 2:
        assert intact_checkpoint(run, cfg, cls, report=said.append)[0] == steps[-3]
    for p in ck.glob("model_*_steps.zip"):
        p.write_bytes(b"")
    with pytest.raises(ValueError, match="is intact"):
        intact_checkpoint(run, cfg, cls, report=said.append)
    assert any("is missing" in s for s in said)


# -- hostile files: every read is bounded, non-blocking and follows no link ---------------------------------
def _npy_header(shape: tuple[int, ...], dtype: str = "<f4") -> bytes:
    """A version 1.0 ``.npy`` header claiming ``shape`` (what a forger writes; no data follows)."""
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _replace_member(npz: Path, name: str, write) -> None:
    """Rewrite archive ``npz`` with member ``name`` written by ``write(stream)`` (added if absent)."""
    import zipfile

    tmp = npz.with_suffix(".tmp")
    with zipfile.ZipFile(npz) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            if info.filename != f"{name}.npy":
                dst.writestr(info.filename, src.read(info))
        with dst.open(f"{name}.npy", "w", force_zip64=True) as out:
            write(out)
    tmp.replace(npz)


def _zeros(n_bytes: int, shape: tuple[int, ...] | None = None):
    """A member of ``n_bytes`` zeros behind a header claiming ``shape`` (default: the true one)."""

    def write(out):
        out.write(_npy_header((n_bytes // 4,) if shape is None else shape))
        block = bytes(1 << 20)
        for _ in range(n_bytes >> 20):  # streamed: building the bomb must not cost what reading it would
            out.write(block)

    return write


_NET = f"{POLICY_FILE}: holds arrays other than those of the network {MANIFEST_FILE} field 'policy_kwargs'"


def _hostile_agents(root: Path) -> dict[str, tuple[Path, str]]:
    """Case name -> (agent directory, what the refusal must name), each forged consistently (re-hashed)."""
    cases: dict[str, tuple[Path, str]] = {}

    def copy(name: str) -> Path:
        d = root / name
        shutil.copytree(BARE, d)
        return d

    d = copy("fifo-manifest")
    (d / MANIFEST_FILE).unlink()
    os.mkfifo(d / MANIFEST_FILE)
    cases["fifo-manifest"] = (d, f"{MANIFEST_FILE}: is a FIFO")
    d = copy("fifo-meta")
    (d / META_FILE).unlink()
    os.mkfifo(d / META_FILE)
    cases["fifo-meta"] = (d, f"{META_FILE}: is a FIFO")
    d = copy("dev-zero-manifest")
    (d / MANIFEST_FILE).unlink()
    (d / MANIFEST_FILE).symlink_to("/dev/zero")
    cases["dev-zero-manifest"] = (d, f"{MANIFEST_FILE}: is a symbolic link")
    d = copy("dev-zero-policy")
    (d / POLICY_FILE).unlink()
    (d / POLICY_FILE).symlink_to("/dev/zero")
    cases["dev-zero-policy"] = (d, f"{POLICY_FILE}: is a symbolic link")
    d = copy("link-out-of-dir")  # the same bytes, elsewhere: hashes match, the link is still refused
    shutil.copy(d / POLICY_FILE, root / "elsewhere.npz")
    (d / POLICY_FILE).unlink()
    (d / POLICY_FILE).symlink_to(root / "elsewhere.npz")
    cases["link-out-of-dir"] = (d, f"{POLICY_FILE}: is a symbolic link")
    shutil.copytree(BARE, root / "real-dir")
    (root / "linked-dir").symlink_to(root / "real-dir")
    cases["linked-agent-dir"] = (root / "linked-dir", "linked-dir: is a symbolic link")
    d = root / "linked-base"  # a residual agent whose base/ is a link to (an intact copy of) its base
    shutil.copytree(TRAINED_DIR / "lagppo-residual-student-lab", d)
    shutil.move(d / "base", root / "base-elsewhere")
    (d / "base").symlink_to(root / "base-elsewhere")
    cases["linked-base"] = (d, "base: is a symbolic link")
    d = copy("huge-manifest")
    (d / MANIFEST_FILE).write_bytes(b" " * (2 << 20) + (BARE / MANIFEST_FILE).read_bytes())
    cases["huge-manifest"] = (d, f"{MANIFEST_FILE}: has {(2 << 20) + (BARE / MANIFEST_FILE).stat().st_size} bytes")
    d = copy("deep-json")
    (d / MANIFEST_FILE).write_bytes(b"[" * 500_000 + b"]" * 500_000)
    cases["deep-json"] = (d, f"{MANIFEST_FILE}: not valid JSON (nested too deeply)")
    d = copy("zero-member")  # the 0.4 MB archive with a zero-filled extra member (~300 MB uncompressed)
    _replace_member(d / POLICY_FILE, "extra", _zeros(300 << 20))
    rewrite_agent(d)
    cases["zero-member"] = (
        d,
        f"{POLICY_FILE}: holds arrays other than those of the network {MANIFEST_FILE} field 'policy_kwargs' "
        "describes: missing [], unexpected ['extra']",
    )
    d = copy("bomb-in-place")  # an expected member, its header right, its declared size far beyond its shape
    _replace_member(d / POLICY_FILE, "log_std", _zeros(300 << 20, (2,)))
    rewrite_agent(d)
    cases["bomb-in-place"] = (d, f"{POLICY_FILE}: array 'log_std' declares")
    d = copy("lying-header")  # a header claiming 10^13 elements over a few bytes of data
    _replace_member(d / POLICY_FILE, "log_std", lambda out: out.write(_npy_header((10**13,)) + bytes(8)))
    rewrite_agent(d)
    cases["lying-header"] = (
        d,
        f"{POLICY_FILE}: holds arrays other than those of the network {MANIFEST_FILE} field 'policy_kwargs'",
    )
    d = copy("lying-reference")
    _replace_member(d / REFERENCE_FILE, "actions", lambda out: out.write(_npy_header((10**13, 2)) + bytes(8)))
    rewrite_agent(d)
    cases["lying-reference"] = (d, f"{REFERENCE_FILE}: array 'actions' has shape (10000000000000, 2)")
    d = copy("object-dtype")
    _replace_member(d / POLICY_FILE, "log_std", lambda out: out.write(_npy_header((2,), "|O") + bytes(16)))
    rewrite_agent(d)
    cases["object-dtype"] = (d, f"{POLICY_FILE}: member 'log_std.npy': holds Python objects")
    man = json.loads((BARE / MANIFEST_FILE).read_text())
    d = copy("hostile-net-arch")  # 2 x 40000^2 floats (12.8 GB) if it were built
    rewrite_agent(d, manifest={"policy_kwargs": {**man["policy_kwargs"], "net_arch": [40000, 40000]}})
    cases["hostile-net-arch"] = (
        d,
        f"{POLICY_FILE}: holds arrays other than those of the network {MANIFEST_FILE} field 'policy_kwargs'",
    )
    d = copy("deep-net-arch")  # 100 000 layers of width 1: cheap on paper, minutes to construct
    rewrite_agent(d, manifest={"policy_kwargs": {**man["policy_kwargs"], "net_arch": [1] * 100_000}})
    cases["deep-net-arch"] = (d, "field 'policy_kwargs.net_arch' asks for 100000 layers")
    d = copy("negative-net-arch")
    rewrite_agent(d, manifest={"policy_kwargs": {**man["policy_kwargs"], "net_arch": [-5]}})
    cases["negative-net-arch"] = (d, f"{MANIFEST_FILE}: field 'policy_kwargs' does not build")
    return cases


_PROBE = """
import json, resource, sys, time
from agents.format import AgentFileError
from agents.policies import verify_agent
verify_agent(sys.argv[1])  # warm every import and the shapes' code path on an intact agent
t = time.perf_counter()
verify_agent(sys.argv[1])
out = {"honest": {"seconds": time.perf_counter() - t}}
for name, path in json.loads(sys.argv[2]).items():
    before, t = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter()
    try:
        verify_agent(path)
        err = None
    except Exception as exc:
        err = [type(exc).__name__, str(exc)]
    out[name] = {"error": err, "seconds": time.perf_counter() - t,
                 "grew_mb": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def hostile_results(tmp_path_factory):
    """Every hostile agent verified in one fresh process (its peak memory is its own), under a timeout."""
    import subprocess
    import sys

    cases = _hostile_agents(tmp_path_factory.mktemp("hostile"))
    arg = json.dumps({k: str(p) for k, (p, _) in cases.items()})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(BARE), arg], capture_output=True, text=True,
                          timeout=300, env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return cases, json.loads(proc.stdout)


HOSTILE = ["fifo-manifest", "fifo-meta", "dev-zero-manifest", "dev-zero-policy", "link-out-of-dir",
           "linked-agent-dir", "linked-base", "huge-manifest", "deep-json", "zero-member", "bomb-in-place",
           "lying-header", "lying-reference", "object-dtype", "hostile-net-arch", "deep-net-arch",
           "negative-net-arch"]  # fmt: skip


@pytest.mark.parametrize("case", HOSTILE)
def test_a_hostile_agent_file_is_refused_at_once_in_bounded_memory(hostile_results, case):
    """FIFOs, links (to /dev/zero, out of the directory, the directory itself, a residual's base/), oversized or
    deeply nested JSON, zip bombs, lying .npy headers and a hostile net_arch each raise AgentFileError naming the
    file, within a second more than an intact agent's check and 50 MB of peak memory: nothing is read or
    allocated beyond what an honest agent needs."""
    cases, results = hostile_results
    path, needle = cases[case]
    got = results[case]
    # a refusal late in the checks has paid for the earlier ones: the bound is the honest agent's time + 1 s
    assert got["error"] is not None and got["error"][0] == "AgentFileError", got
    assert str(path) in got["error"][1] and needle in got["error"][1], got["error"][1]
    assert got["seconds"] < results["honest"]["seconds"] + 1.0, (got, results["honest"])
    assert got["grew_mb"] < 50, got


def test_usv_agent_verify_refuses_a_fifo_manifest_at_once(tmp_path):
    """`usv-agent verify DIR` on a directory whose manifest.json is a FIFO exits 2 with one line, promptly
    (it blocked forever when the reader waited for a writer)."""
    import subprocess
    import sys

    d = tmp_path / "a"
    shutil.copytree(BARE, d)
    (d / MANIFEST_FILE).unlink()
    os.mkfifo(d / MANIFEST_FILE)
    proc = subprocess.run([sys.executable, "-m", "agents.training.sb3_files", "verify", str(d)], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{d / MANIFEST_FILE}: is a FIFO" in lines[0], proc.stderr
