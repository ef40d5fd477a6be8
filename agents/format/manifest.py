"""The agent format: an agent is a directory of plain data, described by ``manifest.json``.

Nothing in it is executed when it is read: the files are JSON and numpy archives, every field
is checked and every file verified against its SHA-256 before anything is built.

=========================  ==================================================================
file                       what
=========================  ==================================================================
``manifest.json``          format and version, algorithm, policy class and constructor
                           arguments (JSON; classes by name from a fixed allowlist), env id,
                           base controller and residual settings, the augmentations the
                           policy acts through (``augmentations``, below), observation and
                           action spaces, package versions, and the SHA-256 and size of every
                           file
``policy.npz``             the policy's weights (``numpy.load(allow_pickle=False)``)
``vecnormalize.npz``       the ``VecNormalize`` statistics (mean, var, count of observations
                           and returns); its settings are in the manifest (absent when the
                           agent was trained without normalisation, and the manifest says so)
``reference_actions.npz``  observations and the deterministic actions the policy gave when it
                           was saved: the loader replays them to prove the rebuilt policy is
                           the saved one
``meta.json``              the training record (command, seeds, config, wall time)
``base/``                  a residual around a trained agent only: the base agent, a complete
                           agent directory of its own, pinned by the SHA-256 of its manifest
                           (``residual_kwargs.controller_kwargs``); verified the same way
=========================  ==================================================================

Augmentations (format version 2)
--------------------------------
``augmentations`` is a list of records ``{"kind": NAME, ...}``, applied in order: what the
agent needs beyond the env's own observation and schedule (decisions held over several env
periods, the NMPC's load estimate appended, the reference ahead appended).  This module checks
only their common shape (a JSON object with a string ``kind`` and finite JSON values); each
kind declares its own fields and is registered in :mod:`agents.envs.augmentations`, which checks
them when the agent is loaded.  Version 1 manifests stored the three kinds known then as the
top-level fields ``action_hold``, ``observer_time_constant`` and ``preview_horizons``;
:func:`read_manifest` reads both versions and returns the records either way.

Stable-Baselines3's own ``model.zip`` and ``vecnormalize.pkl`` are pickles: loading one runs
whatever code it contains.  They are read only by :mod:`agents.training.sb3_files`, for files
you made yourself.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import subprocess
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import VecNormalize

import usv_gym
from agents.format.files import (
    MAX_JSON_BYTES,
    AgentFileError,
    atomic_write,
    check_dir,
    read_json,
    sha256,
    verify_file,
    write_json,
    write_npz,
)

__all__ = [
    "ALGO_CLASSES",
    "AgentFileError",
    "FORMAT",
    "FORMAT_VERSION",
    "READ_VERSIONS",
    "MANIFEST_FILE",
    "POLICY_FILE",
    "VECNORM_FILE",
    "REFERENCE_FILE",
    "META_FILE",
    "SB3_MODEL_FILE",
    "SB3_VECNORM_FILE",
    "CONTROLLER_OF",
    "BASE_DIR",
    "TRAINED_DIR",
    "V1_AUGMENTATION_FIELDS",
    "policy_class",
    "save_agent",
    "write_agent",
    "read_manifest",
    "read_meta",
    "records",
    "resolve_agent_dir",
    "versions",
    "space_from_json",
]

#: Algorithms by rl_zoo3's names: Stable-Baselines3's and sb3-contrib's.
ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO, "td3": TD3, "tqc": TQC, "crossq": CrossQ,
                                                "ppo_lstm": RecurrentPPO, "trpo": TRPO}  # fmt: skip
FORMAT = "usv-gym-agent"
#: The version this module writes; :data:`READ_VERSIONS` are the ones it reads.
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)
MANIFEST_FILE = "manifest.json"
POLICY_FILE = "policy.npz"
VECNORM_FILE = "vecnormalize.npz"
REFERENCE_FILE = "reference_actions.npz"
META_FILE = "meta.json"
#: Stable-Baselines3's pickle-based files, read only by :mod:`agents.training.sb3_files`.
SB3_MODEL_FILE = "model.zip"
SB3_VECNORM_FILE = "vecnormalize.pkl"
#: The base controller each env id implies (None: the bare env).
CONTROLLER_OF: dict[str, str | None] = {
    "UnderactuatedUSV-v0": None,
    "UnderactuatedUSV-ResidualMBC-v0": "mbc",
    "UnderactuatedUSV-ResidualANNC-v0": "annc",
    "UnderactuatedUSV-ResidualAgent-v0": "agent",
}
RESIDUAL_KEYS = ("scale", "saturation", "scale_fraction", "presaturate", "controller_kwargs")
#: The subdirectory holding a residual agent's base agent (a complete agent directory itself).
BASE_DIR = "base"
#: The agents shipped with the package (installed as package data).
TRAINED_DIR = Path(__file__).resolve().parent.parent / "trained"
#: Version 1's top-level fields, each one augmentation: field -> (kind, the record's field).
V1_AUGMENTATION_FIELDS = {"action_hold": ("hold", "periods"), "observer_time_constant": ("observer", "time_constant"),
                          "preview_horizons": ("preview", "horizons")}  # fmt: skip
#: Tolerance on the replayed reference actions (the policy's output is in [-1, 1]).
REFERENCE_ATOL = 1e-5
N_REFERENCE = 32


def _allowed_classes() -> dict[str, type]:
    """The only classes a manifest may name (constructor arguments of SB3's MLP policies)."""
    classes: list[type] = [
        torch.nn.Tanh,
        torch.nn.ReLU,
        torch.nn.ELU,
        torch.nn.LeakyReLU,
        torch.nn.SiLU,
        torch.nn.GELU,
        torch.nn.Softplus,
        torch.nn.Sigmoid,
        torch.optim.Adam,
        torch.optim.AdamW,
        torch.optim.RMSprop,
        torch.optim.SGD,
        FlattenExtractor,
    ]
    return {f"{c.__module__}.{c.__qualname__}": c for c in classes}


def policy_class(algo: str) -> type[BasePolicy]:
    """The SB3 policy class an agent of ``algo`` stores (its MLP policy, or the LSTM one)."""
    aliases = ALGO_CLASSES[algo].policy_aliases
    return aliases["MlpLstmPolicy" if "MlpLstmPolicy" in aliases else "MlpPolicy"]


def versions() -> dict[str, str | None]:
    """Versions of the packages a result depends on, and the source tree's commit."""
    try:  # the source tree the run used (None outside a git checkout)
        root = Path(__file__).resolve().parent.parent.parent
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=5)
        commit = head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") if head.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "git_commit": commit,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "usv_gym": usv_gym.__version__,
        "platform": platform.platform(),
    }


def resolve_agent_dir(path: str | Path) -> Path:
    """``path`` as given if it is a directory; else a shipped agent, named ``NAME`` or
    ``agents/trained/NAME``, found in the installed package's :data:`TRAINED_DIR` (so a shipped
    base is found from any working directory, installed or not); a ``ValueError`` saying where
    it looked otherwise."""
    p = Path(path)
    if p.is_dir():
        return p
    if not p.is_absolute():
        parts = p.parts[2:] if p.parts[:2] == ("agents", "trained") else p.parts
        shipped = TRAINED_DIR.joinpath(*parts) if parts else None
        if shipped is not None and shipped.is_dir():
            return shipped
    raise ValueError(f"agent {str(path)!r}: no such directory (looked in {Path.cwd()} and among the shipped agents "
                     f"in {TRAINED_DIR}); give the directory of a trained agent")  # fmt: skip


def _space_to_json(space: spaces.Space) -> dict[str, Any]:
    if not isinstance(space, spaces.Box) or not (np.isfinite(space.low).all() and np.isfinite(space.high).all()):
        raise ValueError(f"only bounded Box spaces can be stored, got {space}")
    return {
        "type": "Box",
        "low": space.low.tolist(),
        "high": space.high.tolist(),
        "shape": list(space.shape),
        "dtype": str(space.dtype),
    }


def _encode(value: Any, where: str) -> Any:
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} cannot be stored (not finite)")
        return value
    if isinstance(value, (list, tuple)):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise ValueError(f"{where} has non-string keys; it cannot be stored without pickle")
        return {k: _encode(v, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, type):
        name = f"{value.__module__}.{value.__qualname__}"
        if name not in _allowed_classes():
            raise ValueError(f"{where} = {name} is not among the classes an agent file may name")
        return {"class": name}
    raise ValueError(f"{where} = {value!r} cannot be stored without pickle")


class _Reader:
    """Field-by-field checks of a parsed JSON file, each error naming the file and the field."""

    def __init__(self, path: Path, data: Any) -> None:
        self.path = path
        if not isinstance(data, dict):
            self.fail("(top level)", f"must be a JSON object, got {type(data).__name__}")
        self.data = data

    def fail(self, field: str, problem: str):
        raise AgentFileError(f"{self.path}: field {field!r} {problem}")

    def get(self, field: str, types: type | tuple[type, ...], *, optional: bool = False) -> Any:
        if field not in self.data:
            if optional:
                return None
            self.fail(field, "is missing")
        value = self.data[field]
        if value is None and optional:
            return None
        if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
            self.fail(field, f"must be {_names(types)}, got {value!r}")
        if not isinstance(value, types):
            self.fail(field, f"must be {_names(types)}, got {value!r:.100}")
        return value


def _names(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    return " or ".join(t.__name__ for t in types)


def _decode(value: Any, where: str, r: _Reader) -> Any:
    if isinstance(value, list):
        return [_decode(v, f"{where}[{i}]", r) for i, v in enumerate(value)]
    if isinstance(value, dict):
        if set(value) == {"class"}:
            name = value["class"]
            classes = _allowed_classes()
            if name not in classes:
                r.fail(where, f"names class {name!r}, which is not among the allowed {sorted(classes)}")
            return classes[name]
        return {k: _decode(v, f"{where}.{k}", r) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        r.fail(where, f"must be finite, got {value!r}")
    return value


def space_from_json(r: _Reader, field: str) -> spaces.Box:
    d = r.get(field, dict)
    sub = _Reader(r.path, d)
    if d.get("type") != "Box":
        r.fail(f"{field}.type", f"must be 'Box', got {d.get('type')!r}")
    shape = sub.get("shape", list)
    if not shape or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in shape):
        r.fail(f"{field}.shape", f"must be a list of positive ints, got {shape!r}")
    if d.get("dtype") != "float32":
        r.fail(f"{field}.dtype", f"must be 'float32', got {d.get('dtype')!r}")
    arrays = []
    for key in ("low", "high"):
        try:
            a = np.asarray(sub.get(key, list), dtype=np.float32)
        except (TypeError, ValueError):
            r.fail(f"{field}.{key}", "must be a list of numbers")
        if a.shape != tuple(shape) or not np.isfinite(a).all():
            r.fail(f"{field}.{key}", f"must be {tuple(shape)} finite numbers")
        arrays.append(a)
    if not (arrays[0] <= arrays[1]).all():
        r.fail(field, "has low > high")
    return spaces.Box(arrays[0], arrays[1], tuple(shape), np.float32)


# -- augmentations: the common shape of a record ----------------------------------------------------
def _record(value: Any, where: str, r: _Reader | None = None) -> dict[str, Any]:
    """``value`` as an augmentation record (a JSON object with a string ``kind``); its own fields
    are checked by the kind's schema in :mod:`agents.envs.augmentations`."""

    def fail(problem: str):
        if r is not None:
            r.fail(where, problem)
        raise ValueError(f"{where} {problem}")

    if not isinstance(value, dict) or not isinstance(value.get("kind"), str) or not value["kind"]:
        fail(f"must be an object with a string 'kind', got {value!r:.100}")
    try:
        return _encode(value, where)
    except ValueError as exc:
        fail(f"is not plain JSON ({exc})")
        raise  # unreachable: fail raises


def records(m: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    """The augmentation records of kind ``kind`` in a manifest read by :func:`read_manifest`."""
    return [a for a in m.get("augmentations", []) if a["kind"] == kind]


# -- writing ---------------------------------------------------------------------------------------
def _norm_settings(vn: VecNormalize) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    if vn.norm_obs_keys is not None or not isinstance(vn.obs_rms.mean, np.ndarray):
        raise ValueError("only VecNormalize over a Box observation can be stored")
    settings = {
        "norm_obs": bool(vn.norm_obs),
        "norm_reward": bool(vn.norm_reward),
        "clip_obs": float(vn.clip_obs),
        "clip_reward": float(vn.clip_reward),
        "gamma": float(vn.gamma),
        "epsilon": float(vn.epsilon),
    }
    arrays = {
        "obs_mean": np.asarray(vn.obs_rms.mean, dtype=np.float64),
        "obs_var": np.asarray(vn.obs_rms.var, dtype=np.float64),
        "obs_count": np.asarray(vn.obs_rms.count, dtype=np.float64),
        "ret_mean": np.asarray(vn.ret_rms.mean, dtype=np.float64),
        "ret_var": np.asarray(vn.ret_rms.var, dtype=np.float64),
        "ret_count": np.asarray(vn.ret_rms.count, dtype=np.float64),
    }
    return settings, arrays


def _reference_observations(space: spaces.Box) -> np.ndarray:
    """Fixed inputs for the identity check: what a normalised observation looks like (a few units)."""
    rng = np.random.default_rng(20190101)
    obs = rng.uniform(-3.0, 3.0, (N_REFERENCE, *space.shape)).astype(np.float32)
    return np.clip(obs, space.low, space.high)


def write_agent(
    out: str | Path,
    *,
    algo: str,
    policy: BasePolicy,
    vecnormalize: VecNormalize | None,
    meta: dict[str, Any],
) -> Path:
    """Write ``policy`` (an SB3 MLP policy of ``algo``), the normalisation statistics and ``meta``
    into ``out`` in the pickle-free format; the manifest is written last, so a directory without
    one is an unfinished save.

    ``meta["augmentations"]`` (optional) lists the augmentation records the policy acts through;
    the caller checks each kind's fields (:func:`agents.envs.augmentations.check`).
    """
    if algo not in ALGO_CLASSES:
        raise ValueError(f"algo must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    if type(policy) is not policy_class(algo):
        raise ValueError(f"{algo} agents store a {policy_class(algo).__name__}, got {type(policy).__name__}")
    env_id = meta.get("env_id")
    controller = meta.get("controller")
    if env_id not in CONTROLLER_OF:
        raise ValueError(f"meta env_id must be one of {sorted(CONTROLLER_OF)}, got {env_id!r}")
    if CONTROLLER_OF[env_id] != controller:
        raise ValueError(
            f"meta controller {controller!r} does not match env id {env_id} (which implies {CONTROLLER_OF[env_id]!r})"
        )
    augmentations = meta.get("augmentations") or []
    if not isinstance(augmentations, list):
        raise ValueError(f"meta augmentations must be a list of records, got {augmentations!r:.100}")
    augmentations = [_record(a, f"meta augmentations[{i}]") for i, a in enumerate(augmentations)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST_FILE).unlink(missing_ok=True)  # the directory is unfinished until the new manifest lands
    if controller == "agent":
        meta = {**meta, "residual_kwargs": _embed_base(out, meta.get("residual_kwargs") or {})}
    params = policy._get_constructor_parameters()
    obs_space, act_space = params.pop("observation_space"), params.pop("action_space")
    params.pop("lr_schedule", None)  # only used by the optimizer, which a loaded policy never steps
    kwargs = _encode(params, "policy_kwargs")
    weights = {k: v.detach().cpu().numpy() for k, v in policy.state_dict().items()}
    write_npz(out / POLICY_FILE, weights)
    ref_obs = _reference_observations(obs_space)
    ref_act = policy.predict(ref_obs, deterministic=True)[0].astype(np.float32)
    write_npz(out / REFERENCE_FILE, {"observations": ref_obs, "actions": ref_act})
    normalization = None
    if vecnormalize is not None:
        normalization, arrays = _norm_settings(vecnormalize)
        write_npz(out / VECNORM_FILE, arrays)
    else:
        (out / VECNORM_FILE).unlink(missing_ok=True)
    meta = {k: v for k, v in meta.items() if k not in ("model_file", "vecnormalize_file")}  # no paths in files
    text = json.dumps(meta, indent=2, sort_keys=True, default=str) + "\n"
    atomic_write(out / META_FILE, lambda fh: fh.write(text.encode()))
    files = [POLICY_FILE, REFERENCE_FILE, META_FILE] + ([VECNORM_FILE] if normalization else [])
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algo": algo,
        "policy_class": type(policy).__name__,
        "policy_kwargs": kwargs,
        "env_id": env_id,
        "controller": controller,
        "residual_kwargs": _encode(meta.get("residual_kwargs") or {}, "residual_kwargs"),
        "augmentations": augmentations,
        "observation_space": _space_to_json(obs_space),
        "action_space": _space_to_json(act_space),
        "normalization": normalization,
        "versions": {k: None if v is None else str(v) for k, v in versions().items()},
        "files": {f: {"sha256": sha256(out / f), "bytes": (out / f).stat().st_size} for f in files},
    }
    write_json(out / MANIFEST_FILE, manifest)
    return out


def _embed_base(out: Path, residual: dict[str, Any]) -> dict[str, Any]:
    """Copy the base agent of a residual agent into ``out/base`` (verified first, unless it is
    already there) and point ``controller_kwargs`` at it with its manifest's SHA-256, so the
    directory is complete on its own and a replaced base is detected at load."""
    ck = dict(residual.get("controller_kwargs") or {})
    if "path" not in ck:
        raise ValueError("a residual agent around a trained agent needs residual_kwargs.controller_kwargs.path")
    dest = out / BASE_DIR
    src = Path(ck["path"]) if ck["path"] == BASE_DIR and dest.is_dir() else resolve_agent_dir(ck["path"])
    if src.resolve() != dest.resolve():
        files = read_manifest(src)["files"]  # a broken base is refused before anything is copied
        if dest.exists():
            shutil.rmtree(dest)
        dest.mkdir()
        for name in [*files, MANIFEST_FILE]:  # the format's files only (no logs, no SB3 pickles)
            shutil.copy2(src / name, dest / name)
    m = read_manifest(dest)
    if m["controller"] is not None:
        raise ValueError(f"base agent {src}: is itself a residual agent; a base must act on the bare env")
    return {**residual, "controller_kwargs": {"path": BASE_DIR, "sha256": sha256(dest / MANIFEST_FILE)}}


def save_agent(model: BaseAlgorithm, out: str | Path, *, meta: dict[str, Any]) -> Path:
    """:func:`write_agent` for a trained SB3 model (its env's ``VecNormalize`` statistics
    included); ``meta`` must name ``algo``, ``env_id`` and ``controller``."""
    algo = meta.get("algo")
    venv = model.get_env()
    vn = venv if isinstance(venv, VecNormalize) else None
    return write_agent(out, algo=algo, policy=model.policy, vecnormalize=vn, meta=meta)


# -- reading ---------------------------------------------------------------------------------------
def read_meta(path: str | Path) -> dict[str, Any]:
    """The training record ``meta.json`` of an agent directory (plain JSON, no checks of the rest)."""
    path = Path(path)
    check_dir(path)
    data = read_json(path / META_FILE)
    return _Reader(path / META_FILE, data).data


def _v1_augmentations(r: _Reader) -> tuple[list[dict[str, Any]], list[str]]:
    """Version 1's top-level fields as records (a hold of 1 period is no augmentation)."""
    out, fields = [], []
    hold = r.get("action_hold", int, optional=True)
    if hold is not None and (isinstance(hold, bool) or hold < 1):
        r.fail("action_hold", f"must be an integer >= 1 (env periods per decision), got {hold!r}")
    tobs = r.get("observer_time_constant", (int, float), optional=True)
    if tobs is not None and (not math.isfinite(tobs) or tobs <= 0):
        r.fail("observer_time_constant", f"must be a number > 0 (s) or null, got {tobs!r}")
    preview = r.get("preview_horizons", list, optional=True)
    for field, value in (("action_hold", None if hold == 1 else hold), ("observer_time_constant", tobs),
                         ("preview_horizons", preview)):  # fmt: skip
        if value is not None:
            kind, key = V1_AUGMENTATION_FIELDS[field]
            out.append({"kind": kind, key: value})
            fields.append(field)
    return out, fields


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The manifest of ``path``, every field checked and every listed file verified (exists, size,
    SHA-256); raises :class:`AgentFileError` naming the file and the field.

    The result has ``augmentations`` (the records, from either version) and
    ``augmentation_fields`` (where each record stands in the file, for messages).
    """
    path = Path(path)
    check_dir(path)
    mpath = path / MANIFEST_FILE
    if not os.path.lexists(mpath):
        hint = ""
        if (path / SB3_MODEL_FILE).exists():
            hint = (
                f"; it holds a Stable-Baselines3 {SB3_MODEL_FILE}, which is a pickle and runs code when loaded: "
                "convert it with `usv-agent convert DIR --trust` if you made it yourself"
            )
        raise AgentFileError(f"{mpath}: file is missing (not an agent saved by usv-gym){hint}")
    r = _Reader(mpath, read_json(mpath))
    if r.get("format", str) != FORMAT:
        r.fail("format", f"must be {FORMAT!r}, got {r.data['format']!r}")
    version = r.get("format_version", int)
    if version not in READ_VERSIONS:
        r.fail("format_version", f"must be one of {list(READ_VERSIONS)}, got {version!r} "
                                 "(written by another version of usv-gym)")  # fmt: skip
    if version == 1:
        augmentations, aug_fields = _v1_augmentations(r)
        for field in ("augmentations",):
            if field in r.data:
                r.fail(field, "is a version 2 field, in a version 1 manifest")
    else:
        for field in V1_AUGMENTATION_FIELDS:
            if field in r.data:
                r.fail(field, "is a version 1 field; version 2 lists it in 'augmentations'")
        raw = r.get("augmentations", list)
        aug_fields = [f"augmentations[{i}]" for i in range(len(raw))]
        augmentations = [_record(a, f, r) for a, f in zip(raw, aug_fields, strict=True)]
    algo = r.get("algo", str)
    if algo not in ALGO_CLASSES:
        r.fail("algo", f"must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    if r.get("policy_class", str) != policy_class(algo).__name__:
        r.fail("policy_class", f"must be {policy_class(algo).__name__} for {algo}, got {r.data['policy_class']!r}")
    env_id = r.get("env_id", str)
    if env_id not in CONTROLLER_OF:
        r.fail("env_id", f"must be one of {sorted(CONTROLLER_OF)}, got {env_id!r}")
    controller = r.get("controller", str, optional=True)
    if controller != CONTROLLER_OF[env_id]:
        r.fail("controller", f"is {controller!r}, but env id {env_id} is trained on {CONTROLLER_OF[env_id]!r}")
    residual = r.get("residual_kwargs", dict)
    unknown = sorted(set(residual) - set(RESIDUAL_KEYS))
    if unknown:
        r.fail("residual_kwargs", f"has unknown keys {unknown}; known: {list(RESIDUAL_KEYS)}")
    if controller is None and any(v is not None for v in residual.values()):
        r.fail("residual_kwargs", "must be empty for the bare env")
    ck = residual.get("controller_kwargs")
    if controller == "agent":
        if not (isinstance(ck, dict) and ck.get("path") == BASE_DIR and isinstance(ck.get("sha256"), str)
                and set(ck) == {"path", "sha256"}):  # fmt: skip
            r.fail("residual_kwargs", f"controller_kwargs must be {{'path': {BASE_DIR!r}, 'sha256': <hex>}} "
                                      f"for a residual around a trained agent, got {ck!r}")  # fmt: skip
        if not os.path.lexists(path / BASE_DIR / MANIFEST_FILE):
            raise AgentFileError(f"{path / BASE_DIR}: the base agent is missing (a residual agent carries its base)")
        check_dir(path / BASE_DIR)
        if sha256(path / BASE_DIR / MANIFEST_FILE, MAX_JSON_BYTES) != ck["sha256"]:
            field = "residual_kwargs.controller_kwargs.sha256"
            raise AgentFileError(f"{path / BASE_DIR / MANIFEST_FILE}: SHA-256 differs from {MANIFEST_FILE} "
                                 f"field '{field}' (the base agent was replaced)")  # fmt: skip
    elif ck is not None:
        r.fail("residual_kwargs", f"controller_kwargs is only for a residual around a trained agent, got {ck!r}")
    obs_space = space_from_json(r, "observation_space")
    act_space = space_from_json(r, "action_space")
    if act_space != spaces.Box(-1.0, 1.0, (2,), np.float32):
        r.fail("action_space", f"must be Box(-1, 1, (2,), float32), got {act_space}")
    kwargs = _decode(r.get("policy_kwargs", dict), "policy_kwargs", r)
    norm = r.get("normalization", dict, optional=True)
    if norm is not None:
        nr = _Reader(mpath, norm)
        for key in ("norm_obs", "norm_reward"):
            nr.get(key, bool)
        for key in ("clip_obs", "clip_reward", "gamma", "epsilon"):
            v = nr.get(key, (int, float))
            if not (math.isfinite(v) and v > 0):
                r.fail(f"normalization.{key}", f"must be a finite positive number, got {v!r}")
    versions = r.get("versions", dict)
    if not all(isinstance(v, (str, type(None))) for v in versions.values()):
        r.fail("versions", "must map package names to version strings")
    files = r.get("files", dict)
    required = [POLICY_FILE, REFERENCE_FILE, META_FILE] + ([VECNORM_FILE] if norm is not None else [])
    for f in required:
        if f not in files:
            r.fail("files", f"does not list {f}")
    for name, entry in files.items():
        if name not in (POLICY_FILE, REFERENCE_FILE, META_FILE, VECNORM_FILE):
            r.fail(f"files.{name}", "is not a file of the format (names are fixed; no paths)")
        er = _Reader(mpath, entry)
        digest, size = er.get("sha256", str), er.get("bytes", int)
        fpath = path / name
        if not os.path.lexists(fpath):
            raise AgentFileError(f"{fpath}: file is missing (listed in {MANIFEST_FILE})")
        if name == META_FILE and size > MAX_JSON_BYTES:
            r.fail(
                f"files.{name}.bytes", f"is {size}, more than the {MAX_JSON_BYTES} a JSON file of the format may have"
            )
        verify_file(fpath, size, digest, f"{MANIFEST_FILE} field 'files.{name}")
    if norm is None and (path / VECNORM_FILE).exists():
        r.fail("normalization", f"is null but {VECNORM_FILE} is present: refusing to guess which is right")
    meta = read_meta(path)
    for key in ("env_id", "controller", "algo"):
        if key in meta and meta[key] != r.data[key]:
            raise AgentFileError(
                f"{path / META_FILE}: field {key!r} = {meta[key]!r} differs from {MANIFEST_FILE}'s {r.data[key]!r}"
            )
    return {**{k: v for k, v in r.data.items() if k not in V1_AUGMENTATION_FIELDS}, "policy_kwargs": kwargs,
            "observation_space": obs_space, "action_space": act_space, "augmentations": augmentations,
            "augmentation_fields": aug_fields}  # fmt: skip
