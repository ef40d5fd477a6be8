"""The agent format's two versions: version 1 stored the augmentations as top-level fields
(``action_hold``, ``observer_time_constant``, ``preview_horizons``), version 2 as one list of
records (``augmentations``).  A v1 agent and the same agent rewritten as v2 load into the same
policy in the same env, action for action; each version refuses the other's fields."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.envs import augmentations as aug
from agents.evaluation.evaluate import make_eval_venv
from agents.format import FORMAT_VERSION, MANIFEST_FILE, TRAINED_DIR, AgentFileError, read_manifest
from agents.format.manifest import V1_AUGMENTATION_FIELDS
from agents.policies import load_agent, verify_agent

RUNS = Path(__file__).resolve().parents[2] / "results" / "sweep-main" / "runs"
#: v1 agents with each augmentation: a held student, one reading the load observer, one the preview.
V1_AGENTS = {
    "hold": TRAINED_DIR / "dagger-rti-held-tight-deep-lab",
    "observer": RUNS / "dagger-nmpc-held-tight-obs-lab" / "seed-1000",
    "preview": RUNS / "dagger-rti-held-tight-deep-preview-lab" / "seed-1000",
}


def _as_v2(src: Path, dest: Path) -> Path:
    """``src`` (v1) with its manifest rewritten as v2: the three fields as records, in order."""
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns("monitor", "checkpoints"))
    m = json.loads((src / MANIFEST_FILE).read_text())
    assert m["format_version"] == 1
    records = []
    for field, (kind, key) in V1_AUGMENTATION_FIELDS.items():
        value = m.pop(field, None)
        if value is not None and not (field == "action_hold" and value == 1):
            records.append({"kind": kind, key: value})
    m.update(format_version=2, augmentations=records)
    (dest / MANIFEST_FILE).write_text(json.dumps(m))
    return dest


def _rollout(path: Path, steps: int = 60) -> np.ndarray:
    venv = make_eval_venv(["cybership-lab", "paper-noisy"], max_steps=steps)
    venv.seed(7)
    policy, env = load_agent(path, venv)
    obs, state, start, out = env.reset(), None, np.ones(2, bool), []
    for _ in range(steps):
        a, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        out.append(a)
        obs, _, start, _ = env.step(a)
    env.close()
    return np.asarray(out)


def test_this_version_writes_2():
    assert FORMAT_VERSION == 2


@pytest.mark.parametrize("kind", sorted(V1_AGENTS))
def test_a_v1_agent_reads_as_records_and_acts_as_its_v2_rewrite(kind, tmp_path):
    """Each v1 field becomes the record of its kind; the v2 rewrite gives the same actions."""
    src = V1_AGENTS[kind]
    m = read_manifest(src)
    kinds = [r["kind"] for r in m["augmentations"]]
    assert kind in kinds and m["format_version"] == 1
    assert all(f in V1_AUGMENTATION_FIELDS for f in m["augmentation_fields"])
    v2 = _as_v2(src, tmp_path / "v2")
    m2 = verify_agent(v2)
    assert m2["augmentations"] == m["augmentations"] and m2["augmentation_fields"][0] == "augmentations[0]"
    np.testing.assert_array_equal(_rollout(src), _rollout(v2))


def test_each_version_refuses_the_others_fields(tmp_path):
    v2 = _as_v2(V1_AGENTS["hold"], tmp_path / "v2")
    m = json.loads((v2 / MANIFEST_FILE).read_text())
    (v2 / MANIFEST_FILE).write_text(json.dumps({**m, "action_hold": 5}))
    with pytest.raises(AgentFileError, match="'action_hold' is a version 1 field"):
        read_manifest(v2)
    v1 = tmp_path / "v1"
    shutil.copytree(V1_AGENTS["hold"], v1)
    m = json.loads((v1 / MANIFEST_FILE).read_text())
    (v1 / MANIFEST_FILE).write_text(json.dumps({**m, "augmentations": []}))
    with pytest.raises(AgentFileError, match="'augmentations' is a version 2 field"):
        read_manifest(v1)


@pytest.mark.parametrize(
    ("record", "problem"),
    [
        ({"kind": "sonar"}, "unknown augmentation kind 'sonar'"),
        ({"kind": "hold", "periods": 0}, "field 'periods' must be an integer >= 1"),
        ({"kind": "hold"}, r"missing \['periods'\]"),
        ({"kind": "observer", "time_constant": -1.0}, "field 'time_constant' must be a number > 0"),
        ({"kind": "preview", "horizons": [1.0, 0.5]}, "field 'horizons' must be a non-empty, strictly increasing"),
        ({"kind": "preview", "horizons": [1.0], "extra": 1}, r"unexpected \['extra'\]"),
    ],
)
def test_a_bad_record_is_refused_naming_its_place(record, problem, tmp_path):
    """The manifest reads (the common shape is right); the load refuses, naming the record."""
    v2 = _as_v2(V1_AGENTS["hold"], tmp_path / "v2")
    m = json.loads((v2 / MANIFEST_FILE).read_text())
    (v2 / MANIFEST_FILE).write_text(json.dumps({**m, "augmentations": [record]}))
    read_manifest(v2)
    with pytest.raises(AgentFileError, match=rf"augmentations\[0\].*{problem}"):
        verify_agent(v2)


def test_every_kind_round_trips_through_its_record():
    """``records`` and ``parse`` are inverse for every registered kind."""
    samples = {"hold": {"periods": 5}, "observer": {"time_constant": 0.5}, "preview": {"horizons": [0.5, 1.0]}}
    assert set(samples) == set(aug.kinds())
    items = [{"kind": k, **v} for k, v in samples.items()]
    assert aug.records(aug.parse(items)) == items
