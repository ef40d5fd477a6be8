"""Saving and loading trained agents without pickle: no code runs when an agent is loaded.

An agent is a directory of plain data, described by ``manifest.json``:

=========================  ==================================================================
file                       what
=========================  ==================================================================
``manifest.json``          format and version, algorithm, policy class and constructor
                           arguments (JSON; classes by name from a fixed allowlist), env id,
                           base controller and residual settings, the decision period
                           (``action_hold``: env periods per decision, absent = 1; see
                           :class:`agents.held.HeldPolicy`), the load observer's time
                           constant where the policy reads its estimate
                           (``observer_time_constant``, absent = none; see
                           :class:`agents.observer.ObserverVecEnv`), the preview times where the
                           policy reads the reference ahead (``preview_horizons``, absent = none;
                           see :class:`agents.preview.PreviewVecEnv`), observation and action spaces,
                           package versions, and the SHA-256 and size of every file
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

:func:`load_agent` checks everything before it builds anything: every listed file exists and
matches its hash, every manifest field has the expected type and value, the env id is one of
the project's and the controller is the one that id implies (and ``meta.json`` agrees), the
normalisation statistics have the observation's shape and are finite, the weights have exactly
the policy's names and shapes, and the rebuilt policy reproduces the reference actions.  Any
failure raises :class:`AgentFileError` (a ``ValueError``) naming the file and the field.

Stable-Baselines3's own ``model.zip`` and ``vecnormalize.pkl`` are pickles: loading one runs
whatever code it contains.  They are read only with ``trust=True`` (:func:`load_sb3_agent`,
:func:`convert_sb3_agent`), for files you made yourself.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from sb3_contrib import TQC, TRPO, CrossQ, RecurrentPPO
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

__all__ = [
    "ALGO_CLASSES",
    "AgentFileError",
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST_FILE",
    "POLICY_FILE",
    "VECNORM_FILE",
    "REFERENCE_FILE",
    "META_FILE",
    "SB3_MODEL_FILE",
    "SB3_VECNORM_FILE",
    "CONTROLLER_OF",
    "EXTENDED_CLASSES",
    "model_class",
    "save_agent",
    "write_agent",
    "load_agent",
    "load_sb3_agent",
    "convert_sb3_agent",
    "verify_agent",
    "read_manifest",
    "read_meta",
    "check_spaces",
    "atomic_write",
    "sha256",
]

#: Algorithms by rl_zoo3's names: Stable-Baselines3's and sb3-contrib's.
ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"sac": SAC, "ppo": PPO, "td3": TD3, "tqc": TQC, "crossq": CrossQ,
                                                "ppo_lstm": RecurrentPPO, "trpo": TRPO}  # fmt: skip
FORMAT = "usv-gym-agent"
FORMAT_VERSION = 1
MANIFEST_FILE = "manifest.json"
POLICY_FILE = "policy.npz"
VECNORM_FILE = "vecnormalize.npz"
REFERENCE_FILE = "reference_actions.npz"
META_FILE = "meta.json"
#: Stable-Baselines3's pickle-based files, read only with ``trust=True``.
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
#: Tolerance on the replayed reference actions (the policy's output is in [-1, 1]).
REFERENCE_ATOL = 1e-5
_N_REFERENCE = 32


#: Algorithm classes built on SB3's, recorded in ``meta.json`` as ``algo_class`` by ``agents.train``
#: (their policies are the base algorithm's, so the pickle-free format stores them as that algo).
EXTENDED_CLASSES = {"agents.lagrangian.LagrangianPPO": ("agents.lagrangian", "LagrangianPPO")}


def model_class(meta: dict[str, Any]) -> type[BaseAlgorithm]:
    """The class that loads the SB3 model of ``meta``: an extended class (``algo_class``) or the algo's."""
    ext = EXTENDED_CLASSES.get(meta.get("algo_class", ""))
    if ext is not None:
        import importlib

        return getattr(importlib.import_module(ext[0]), ext[1])
    return ALGO_CLASSES[meta["algo"]]


class AgentFileError(ValueError):
    """An agent directory that cannot be loaded: the message names the file and the field."""


def _allowed_classes() -> dict[str, type]:
    """The only classes a manifest may name (constructor arguments of SB3's MLP policies)."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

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


def _policy_class(algo: str) -> type[BasePolicy]:
    aliases = ALGO_CLASSES[algo].policy_aliases
    return aliases["MlpLstmPolicy" if "MlpLstmPolicy" in aliases else "MlpPolicy"]


# -- small file helpers ---------------------------------------------------------------------------
def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write(path: str | Path, write: Callable[[Any], None]) -> Path:
    """Write ``path`` through ``write(binary file)`` into a temporary file beside it, fsync, then
    rename over ``path``: a crash leaves the old file or the new one, never half of one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            # closefd=False: some writers (SB3's zip) close the file they are given; the fsync
            # below still needs the descriptor.
            with os.fdopen(fd, "wb", closefd=False) as fh:
                write(fh)
                if not fh.closed:
                    fh.flush()
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return path


def _write_json(path: Path, obj: Any) -> None:
    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"
    atomic_write(path, lambda fh: fh.write(text.encode()))


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    atomic_write(path, lambda fh: np.savez(fh, **arrays))


# -- JSON encodings of spaces and constructor arguments ----------------------------------------------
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


def _space_from_json(r: _Reader, field: str) -> spaces.Box:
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
    obs = rng.uniform(-3.0, 3.0, (_N_REFERENCE, *space.shape)).astype(np.float32)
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
    one is an unfinished save."""
    if algo not in ALGO_CLASSES:
        raise ValueError(f"algo must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    if type(policy) is not _policy_class(algo):
        raise ValueError(f"{algo} agents store a {_policy_class(algo).__name__}, got {type(policy).__name__}")
    env_id = meta.get("env_id")
    controller = meta.get("controller")
    if env_id not in CONTROLLER_OF:
        raise ValueError(f"meta env_id must be one of {sorted(CONTROLLER_OF)}, got {env_id!r}")
    if CONTROLLER_OF[env_id] != controller:
        raise ValueError(
            f"meta controller {controller!r} does not match env id {env_id} (which implies {CONTROLLER_OF[env_id]!r})"
        )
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
    _write_npz(out / POLICY_FILE, weights)
    ref_obs = _reference_observations(obs_space)
    ref_act = policy.predict(ref_obs, deterministic=True)[0].astype(np.float32)
    _write_npz(out / REFERENCE_FILE, {"observations": ref_obs, "actions": ref_act})
    normalization = None
    if vecnormalize is not None:
        normalization, arrays = _norm_settings(vecnormalize)
        _write_npz(out / VECNORM_FILE, arrays)
    else:
        (out / VECNORM_FILE).unlink(missing_ok=True)
    meta = {k: v for k, v in meta.items() if k not in ("model_file", "vecnormalize_file")}  # no paths in files
    text = json.dumps(meta, indent=2, sort_keys=True, default=str) + "\n"
    atomic_write(out / META_FILE, lambda fh: fh.write(text.encode()))
    files = [POLICY_FILE, REFERENCE_FILE, META_FILE] + ([VECNORM_FILE] if normalization else [])
    from agents.train import versions

    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algo": algo,
        "policy_class": type(policy).__name__,
        "policy_kwargs": kwargs,
        "env_id": env_id,
        "controller": controller,
        "residual_kwargs": _encode(meta.get("residual_kwargs") or {}, "residual_kwargs"),
        "action_hold": _action_hold(meta.get("action_hold", 1)),
        "observer_time_constant": _observer_time_constant(meta.get("observer_time_constant")),
        "preview_horizons": _preview_horizons(meta.get("preview_horizons")),
        "observation_space": _space_to_json(obs_space),
        "action_space": _space_to_json(act_space),
        "normalization": normalization,
        "versions": {k: None if v is None else str(v) for k, v in versions().items()},
        "files": {f: {"sha256": sha256(out / f), "bytes": (out / f).stat().st_size} for f in files},
    }
    _write_json(out / MANIFEST_FILE, manifest)
    return out


def _embed_base(out: Path, residual: dict[str, Any]) -> dict[str, Any]:
    """Copy the base agent of a residual agent into ``out/base`` (verified first, unless it is
    already there) and point ``controller_kwargs`` at it with its manifest's SHA-256, so the
    directory is complete on its own and a replaced base is detected at load."""
    import shutil

    from agents.agent_controller import resolve_base

    ck = dict(residual.get("controller_kwargs") or {})
    if "path" not in ck:
        raise ValueError("a residual agent around a trained agent needs residual_kwargs.controller_kwargs.path")
    dest = out / BASE_DIR
    src = Path(ck["path"]) if ck["path"] == BASE_DIR and dest.is_dir() else resolve_base(ck["path"])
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


def _action_hold(hold: Any) -> int:
    if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) or hold < 1:
        raise ValueError(f"meta action_hold must be an integer >= 1 (env periods per decision), got {hold!r}")
    return int(hold)


def _observer_time_constant(value: Any) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"meta observer_time_constant must be a number > 0 (s) or None, got {value!r}")
    return float(value)


def _preview_horizons(value: Any) -> list[float] | None:
    from agents.preview import check_horizons

    return None if value is None else list(check_horizons(value, "meta preview_horizons"))


def save_agent(model: BaseAlgorithm, out: str | Path, *, meta: dict[str, Any]) -> Path:
    """:func:`write_agent` for a trained SB3 model (its env's ``VecNormalize`` statistics
    included); ``meta`` must name ``algo``, ``env_id`` and ``controller``."""
    algo = meta.get("algo")
    venv = model.get_env()
    vn = venv if isinstance(venv, VecNormalize) else None
    return write_agent(out, algo=algo, policy=model.policy, vecnormalize=vn, meta=meta)


# -- reading ---------------------------------------------------------------------------------------
def _read_json(path: Path) -> Any:
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise AgentFileError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise AgentFileError(f"{path}: cannot be read ({exc})") from None
    try:
        return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"{c} is not allowed")))
    except ValueError as exc:
        raise AgentFileError(f"{path}: not valid JSON ({exc})") from None


def read_meta(path: str | Path) -> dict[str, Any]:
    """The training record ``meta.json`` of an agent directory (plain JSON, no checks of the rest)."""
    path = Path(path)
    if not path.is_dir():
        raise AgentFileError(f"{path}: not an agent directory (it does not exist or is not a directory)")
    data = _read_json(path / META_FILE)
    return _Reader(path / META_FILE, data).data


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The manifest of ``path``, every field checked and every listed file verified (exists, size,
    SHA-256); raises :class:`AgentFileError` naming the file and the field."""
    path = Path(path)
    if not path.is_dir():
        raise AgentFileError(f"{path}: not an agent directory (it does not exist or is not a directory)")
    mpath = path / MANIFEST_FILE
    if not mpath.exists():
        hint = ""
        if (path / SB3_MODEL_FILE).exists():
            hint = (
                f"; it holds a Stable-Baselines3 {SB3_MODEL_FILE}, which is a pickle and runs code when loaded: "
                "convert it with `python -m agents.io convert DIR --trust` if you made it yourself"
            )
        raise AgentFileError(f"{mpath}: file is missing (not an agent saved by usv-gym){hint}")
    r = _Reader(mpath, _read_json(mpath))
    if r.get("format", str) != FORMAT:
        r.fail("format", f"must be {FORMAT!r}, got {r.data['format']!r}")
    if r.get("format_version", int) != FORMAT_VERSION:
        r.fail(
            "format_version",
            f"must be {FORMAT_VERSION}, got {r.data['format_version']!r} (written by another version of usv-gym)",
        )
    algo = r.get("algo", str)
    if algo not in ALGO_CLASSES:
        r.fail("algo", f"must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    if r.get("policy_class", str) != _policy_class(algo).__name__:
        r.fail("policy_class", f"must be {_policy_class(algo).__name__} for {algo}, got {r.data['policy_class']!r}")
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
        if not (path / BASE_DIR / MANIFEST_FILE).is_file():
            raise AgentFileError(f"{path / BASE_DIR}: the base agent is missing (a residual agent carries its base)")
        if sha256(path / BASE_DIR / MANIFEST_FILE) != ck["sha256"]:
            field = "residual_kwargs.controller_kwargs.sha256"
            raise AgentFileError(f"{path / BASE_DIR / MANIFEST_FILE}: SHA-256 differs from {MANIFEST_FILE} "
                                 f"field '{field}' (the base agent was replaced)")  # fmt: skip
    elif ck is not None:
        r.fail("residual_kwargs", f"controller_kwargs is only for a residual around a trained agent, got {ck!r}")
    hold = r.get("action_hold", int, optional=True)
    if hold is not None and (isinstance(hold, bool) or hold < 1):
        r.fail("action_hold", f"must be an integer >= 1 (env periods per decision), got {hold!r}")
    tobs = r.get("observer_time_constant", (int, float), optional=True)
    if tobs is not None and (not math.isfinite(tobs) or tobs <= 0):
        r.fail("observer_time_constant", f"must be a number > 0 (s) or null, got {tobs!r}")
    preview = r.get("preview_horizons", list, optional=True)
    if preview is not None:
        from agents.preview import check_horizons

        try:
            check_horizons(preview)
        except ValueError:
            r.fail("preview_horizons", f"must be a non-empty, strictly increasing list of times > 0 (s) or null, "
                                       f"got {preview!r:.100}")  # fmt: skip
    obs_space = _space_from_json(r, "observation_space")
    act_space = _space_from_json(r, "action_space")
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
        if not fpath.is_file():
            raise AgentFileError(f"{fpath}: file is missing (listed in {MANIFEST_FILE})")
        if fpath.stat().st_size != size:
            raise AgentFileError(
                f"{fpath}: has {fpath.stat().st_size} bytes, {MANIFEST_FILE} field "
                f"'files.{name}.bytes' says {size} (truncated or replaced)"
            )
        if sha256(fpath) != digest:
            raise AgentFileError(
                f"{fpath}: SHA-256 differs from {MANIFEST_FILE} field 'files.{name}.sha256' "
                "(the file was modified or corrupted)"
            )
    if norm is None and (path / VECNORM_FILE).exists():
        r.fail("normalization", f"is null but {VECNORM_FILE} is present: refusing to guess which is right")
    meta = read_meta(path)
    for key in ("env_id", "controller", "algo"):
        if key in meta and meta[key] != r.data[key]:
            raise AgentFileError(
                f"{path / META_FILE}: field {key!r} = {meta[key]!r} differs from {MANIFEST_FILE}'s {r.data[key]!r}"
            )
    return {**r.data, "policy_kwargs": kwargs, "observation_space": obs_space, "action_space": act_space}


def _load_npz(path: Path, expected: dict[str, tuple[tuple[int, ...], str]] | None = None) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise AgentFileError(f"{path}: cannot be read as a numpy archive ({exc})") from None
    if expected is not None:
        if set(arrays) != set(expected):
            missing, extra = sorted(set(expected) - set(arrays)), sorted(set(arrays) - set(expected))
            raise AgentFileError(f"{path}: arrays do not match: missing {missing}, unexpected {extra}")
        for k, (shape, kind) in expected.items():
            if arrays[k].shape != shape or arrays[k].dtype.kind != kind:
                raise AgentFileError(
                    f"{path}: array {k!r} has shape {arrays[k].shape} and dtype {arrays[k].dtype}, "
                    f"expected {shape} and kind {kind!r}"
                )
            if not np.isfinite(arrays[k]).all():
                raise AgentFileError(f"{path}: array {k!r} is not finite")
    return arrays


def _build_policy(path: Path, m: dict[str, Any]) -> BasePolicy:
    import torch

    cls = _policy_class(m["algo"])
    with torch.random.fork_rng(devices=[]):  # building draws initial weights: keep the caller's RNG
        try:
            policy = cls(m["observation_space"], m["action_space"], lambda _: 0.0, **m["policy_kwargs"])
        except (TypeError, ValueError, KeyError, AssertionError) as exc:
            raise AgentFileError(
                f"{path / MANIFEST_FILE}: field 'policy_kwargs' does not build a {cls.__name__} ({exc})"
            ) from None
    state = policy.state_dict()
    # Weights are floats; some layers keep integer counters (CrossQ's batch renormalisation).
    expected = {k: (tuple(v.shape), "f" if v.is_floating_point() else "b" if v.dtype == torch.bool else "i")
                for k, v in state.items()}  # fmt: skip
    weights = _load_npz(path / POLICY_FILE, expected)
    policy.load_state_dict({k: torch.as_tensor(weights[k], dtype=state[k].dtype) for k in state}, strict=True)
    policy.set_training_mode(False)
    obs_shape = m["observation_space"].shape
    ref = _load_npz(
        path / REFERENCE_FILE, {"observations": ((_N_REFERENCE, *obs_shape), "f"), "actions": ((_N_REFERENCE, 2), "f")}
    )
    got = policy.predict(ref["observations"], deterministic=True)[0]
    if not np.allclose(got, ref["actions"], rtol=0.0, atol=REFERENCE_ATOL):
        worst = float(np.max(np.abs(got - ref["actions"])))
        raise AgentFileError(
            f"{path / POLICY_FILE}: the rebuilt policy does not reproduce {REFERENCE_FILE} "
            f"(max difference {worst:.3g}); the weights and the manifest disagree"
        )
    return policy


def _normalize(path: Path, m: dict[str, Any], env: VecEnv, training: bool) -> VecEnv:
    norm = m["normalization"]
    if norm is None:
        return env
    shape = m["observation_space"].shape
    arrays = _load_npz(
        path / VECNORM_FILE,
        {
            "obs_mean": (shape, "f"),
            "obs_var": (shape, "f"),
            "obs_count": ((), "f"),
            "ret_mean": ((), "f"),
            "ret_var": ((), "f"),
            "ret_count": ((), "f"),
        },
    )
    for k in ("obs_var", "ret_var"):
        if (arrays[k] < 0).any():
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} has negative variances")
    for k in ("obs_count", "ret_count"):
        if arrays[k] <= 0:
            raise AgentFileError(f"{path / VECNORM_FILE}: array {k!r} must be positive, got {arrays[k]}")
    vn = VecNormalize(
        env,
        training=training,
        norm_obs=norm["norm_obs"],
        norm_reward=norm["norm_reward"] and training,
        clip_obs=float(norm["clip_obs"]),
        clip_reward=float(norm["clip_reward"]),
        gamma=float(norm["gamma"]),
        epsilon=float(norm["epsilon"]),
    )
    vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = (
        arrays["obs_mean"],
        arrays["obs_var"],
        float(arrays["obs_count"]),
    )
    vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = (
        arrays["ret_mean"],
        arrays["ret_var"],
        float(arrays["ret_count"]),
    )
    return vn


def check_spaces(where: str, model_obs: spaces.Space, model_act: spaces.Space, env: VecEnv) -> None:
    """``ValueError`` naming both spaces when the model's observation or action space differs from
    the env's."""
    if model_obs != env.observation_space:
        raise ValueError(
            f"{where}: the model's observation space {model_obs} does not match the env's observation space "
            f"{env.observation_space}"
        )
    if model_act != env.action_space:
        raise ValueError(
            f"{where}: the model's action space {model_act} does not match the env's action space {env.action_space}"
        )


def _wrap(path: Path, m: dict[str, Any], venv: VecEnv) -> VecEnv:
    from agents.residual import ResidualVecEnv

    if not isinstance(venv, VecEnv):
        raise ValueError(f"{path}: agents act in an SB3 VecEnv of UnderactuatedUSV-v0 envs, got {type(venv).__name__}")
    env: VecEnv = venv
    if m["controller"]:
        kwargs = dict(m["residual_kwargs"])
        if m["controller"] == "agent":  # its base travels with it, in its own subdirectory
            kwargs["controller_kwargs"] = {"path": str(path / BASE_DIR)}
        try:
            env = ResidualVecEnv(env, m["controller"], **kwargs)
        except ValueError as exc:
            if "needs an UnderactuatedUSV-v0 env" in str(exc):
                raise ValueError(f"{path}: {exc}") from None
            raise AgentFileError(f"{path / MANIFEST_FILE}: field 'residual_kwargs' is invalid ({exc})") from None
    if m.get("observer_time_constant") is not None:
        from agents.observer import ObserverVecEnv

        env = ObserverVecEnv(env, m["observer_time_constant"])
    if m.get("preview_horizons") is not None:
        from agents.preview import PreviewVecEnv

        env = PreviewVecEnv(env, m["preview_horizons"])
    return env


def verify_agent(path: str | Path) -> dict[str, Any]:
    """Every check of :func:`load_agent` that needs no env (manifest, hashes, weights, reference
    actions, normalisation arrays); returns the checked manifest."""
    path = Path(path)
    m = read_manifest(path)
    _build_policy(path, m)
    if m["normalization"] is not None:
        shape = m["observation_space"].shape
        _load_npz(
            path / VECNORM_FILE,
            {
                "obs_mean": (shape, "f"),
                "obs_var": (shape, "f"),
                "obs_count": ((), "f"),
                "ret_mean": ((), "f"),
                "ret_var": ((), "f"),
                "ret_count": ((), "f"),
            },
        )
    return m


def load_agent(
    path: str | Path, venv: VecEnv, *, training: bool = False, trust: bool = False, attach: bool = False
) -> tuple[Any, VecEnv]:
    """The policy in ``path`` and the env it acts in: ``venv`` (bare ``UnderactuatedUSV-v0``
    envs) wrapped as in training (residual composition, then the saved ``VecNormalize``
    statistics, frozen unless ``training``).

    Returns ``(policy, env)``; ``policy.predict(obs, deterministic=True)`` is SB3's.  Nothing
    in the directory is executed: the files are JSON and numpy arrays, all checked (see the
    module docstring); any problem raises :class:`AgentFileError` naming the file and field,
    a space mismatch a ``ValueError`` naming both spaces.

    ``trust=True`` loads Stable-Baselines3's own ``model.zip`` and ``vecnormalize.pkl`` instead
    (:func:`load_sb3_agent`): **those are pickles and run any code they contain**; use it only
    for files you made yourself.  ``attach`` (with ``trust``) sets the env as the model's env.
    """
    if trust:
        return load_sb3_agent(path, venv, training=training, attach=attach)
    if attach:
        raise ValueError("attach=True needs the full SB3 model: load_agent(..., trust=True) on files you trust")
    path = Path(path)
    m = read_manifest(path)
    policy = _build_policy(path, m)
    env = _wrap(path, m, venv)
    try:
        check_spaces(f"{path / MANIFEST_FILE}: fields 'observation_space'/'action_space'", m["observation_space"],
                     m["action_space"], env)  # fmt: skip
    except ValueError as exc:
        raise AgentFileError(str(exc)) from None
    hold = m.get("action_hold") or 1
    if hold > 1:
        from agents.held import HeldPolicy

        policy = HeldPolicy(policy, hold)
    return policy, _normalize(path, m, env, training)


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
    except Exception as exc:  # noqa: BLE001 - any failure of SB3's reader is a bad file here
        raise AgentFileError(
            f"{model_file}: cannot be loaded by Stable-Baselines3 ({type(exc).__name__}: {exc})"
        ) from None
    env = _wrap(path, {"controller": controller, "residual_kwargs": meta.get("residual_kwargs") or {},
                       "observer_time_constant": meta.get("observer_time_constant"),
                       "preview_horizons": meta.get("preview_horizons")}, venv)  # fmt: skip
    check_spaces(str(path), model.observation_space, model.action_space, env)
    vn_file = path / SB3_VECNORM_FILE
    normalized = (meta.get("config") or {}).get("normalize") is not None
    if vn_file.exists():
        try:
            env = VecNormalize.load(str(vn_file), env)
        except Exception as exc:  # noqa: BLE001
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
    hold = meta.get("action_hold", 1)
    if hold != 1:
        from agents.held import HeldPolicy

        model = HeldPolicy(model, _action_hold(hold))  # refuses a bad value with the field's name
    return model, env


def convert_sb3_agent(src: str | Path, out: str | Path | None = None, *, trust: bool = False) -> Path:
    """Rewrite a trusted Stable-Baselines3 agent directory in the pickle-free format (into ``out``,
    default ``src`` itself, whose ``model.zip`` and ``vecnormalize.pkl`` are then removed).
    ``trust=True`` is required: reading the SB3 files executes whatever code they contain."""
    import pickle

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
            vn = pickle.load(fh)  # noqa: S301 - trusted by the caller, said above
    elif (meta.get("config") or {}).get("normalize") is not None:
        raise AgentFileError(f"{src / SB3_VECNORM_FILE}: file is missing, but the agent was trained with normalisation")
    if out != src:
        import shutil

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
    import argparse

    p = argparse.ArgumentParser(prog="python -m agents.io", description="Check or convert agent directories.")
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("verify", help="check an agent directory (manifest, hashes, weights, statistics)")
    v.add_argument("dirs", type=Path, nargs="+")
    c = sub.add_parser("convert", help="rewrite a Stable-Baselines3 agent (model.zip, vecnormalize.pkl) safely")
    c.add_argument("src", type=Path)
    c.add_argument("--out", type=Path, default=None, help="output directory (default: in place)")
    c.add_argument("--trust", action="store_true", help="I made these files: reading them runs their code")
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
    from usv_gym.cli import run_cli

    return run_cli(main, prog="python -m agents.io")


if __name__ == "__main__":
    sys.exit(cli())
