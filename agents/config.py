"""Hyperparameters: plain YAML per algorithm keyed by env id (rl-zoo's layout), loaded with
``yaml.safe_load`` into frozen, validated dataclasses.  No string is ever evaluated: schedules are
written ``lin_<float>``, activations are names from a whitelist, network shapes are YAML lists.

A file ``agents/hyperparams/<algo>.yml`` maps env ids to entries::

    UnderactuatedUSV-ResidualMBC-v0:
      n_timesteps: 150000
      policy: MlpPolicy
      n_envs: 2
      checkpoint_freq: 25000
      env_kwargs: {scenario: paper, mix: degraded, max_episode_steps: 2500, scale: [100, 100]}
      normalize: {norm_obs: true, norm_reward: true}
      shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.02}
      policy_kwargs: {net_arch: [64, 64], activation_fn: relu}
      learning_rate: 3.0e-4     # every other key: a keyword of the SB3 algorithm
      batch_size: 256

Every bad entry raises ``ValueError`` naming the file, the env id, the key and the value.

>>> cfg = load_config("sac", "UnderactuatedUSV-ResidualMBC-v0")
>>> cfg.algo, cfg.policy_kwargs.net_arch
('sac', (64, 64))
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from agents.mixes import MIXES
from usv_gym.scenarios import SCENARIOS

__all__ = [
    "ALGOS",
    "ACTIVATIONS",
    "HYPERPARAMS_DIR",
    "LinearSchedule",
    "PolicyKwargs",
    "NormalizeConfig",
    "EnvKwargs",
    "ShapingConfig",
    "AgentConfig",
    "load_file",
    "load_config",
    "parse_entry",
]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
ALGOS = ("sac", "ppo", "td3")
#: Activation names allowed in ``policy_kwargs.activation_fn`` (torch.nn class names).
ACTIVATIONS = {"relu": "ReLU", "tanh": "Tanh", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU", "silu": "SiLU"}


class LinearSchedule:
    """``lin_<v>``: ``v`` times SB3's ``progress_remaining`` (1 at the start, 0 at the end)."""

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial!r}"


# -- value checkers: each returns the clean value or raises ValueError(msg) ----------------------
class _Bad(Exception):
    pass


def _int(lo: int | None = None, *, allow: tuple = ()):
    def check(v):
        if v in allow and not isinstance(v, bool):
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise _Bad(f"an integer{'' if lo is None else f' >= {lo}'}")
        if lo is not None and v < lo:
            raise _Bad(f"an integer >= {lo}" + (f" or one of {list(allow)}" if allow else ""))
        return v

    return check


def _float(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False):
    def desc() -> str:
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {hi}")
        return "a finite number" + (" " + " and ".join(parts) if parts else "")

    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _Bad(desc())
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise _Bad(desc())
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise _Bad(desc())
        return v

    return check


def _bool(v):
    if not isinstance(v, bool):
        raise _Bad("true or false")
    return v


def _optional(check):
    def wrapped(v):
        return None if v is None else check(v)

    return wrapped


def _schedule(v):
    """A positive number or the string ``lin_<positive number>``."""
    if isinstance(v, str):
        if not v.startswith("lin_"):
            raise _Bad("a positive number or 'lin_<number>'")
        try:
            x = float(v[4:])
        except ValueError:
            raise _Bad("a positive number or 'lin_<number>'") from None
        if not math.isfinite(x) or x <= 0:
            raise _Bad("a positive number or 'lin_<number>'")
        return v
    try:
        return _float(0.0, lo_open=True)(v)
    except _Bad:
        raise _Bad("a positive number or 'lin_<number>'") from None


def _ent_coef(v):
    if isinstance(v, str):
        if v == "auto":
            return v
        if v.startswith("auto_"):
            try:
                x = float(v[5:])
            except ValueError:
                raise _Bad("a positive number, 'auto' or 'auto_<number>'") from None
            if math.isfinite(x) and x > 0:
                return v
        raise _Bad("a positive number, 'auto' or 'auto_<number>'")
    try:
        return _float(0.0)(v)
    except _Bad:
        raise _Bad("a number >= 0, 'auto' or 'auto_<number>'") from None


def _target_entropy(v):
    if v == "auto":
        return v
    try:
        return _float()(v)
    except _Bad:
        raise _Bad("a number or 'auto'") from None


def _choice(*options):
    def check(v):
        if v not in options:
            raise _Bad(f"one of {list(options)}")
        return v

    return check


def _pair(v):
    if isinstance(v, (list, tuple)) and len(v) == 2:
        try:
            return tuple(_float(0.0, lo_open=True)(x) for x in v)
        except _Bad:
            pass
    raise _Bad("a list of two positive numbers [N, N·m]")


_COMMON = {"learning_rate": _schedule, "gamma": _float(0.0, 1.0, lo_open=True), "use_sde": _bool,
           "sde_sample_freq": _int(-1)}  # fmt: skip
_OFF_POLICY = {
    "buffer_size": _int(1), "learning_starts": _int(0), "batch_size": _int(1),
    "tau": _float(0.0, 1.0, lo_open=True), "train_freq": _int(1), "gradient_steps": _int(1, allow=(-1,)),
}  # fmt: skip
#: SB3 keyword arguments accepted per algorithm, with their checkers.
ALGO_KEYS: dict[str, dict[str, Any]] = {
    "sac": {
        **_COMMON,
        **_OFF_POLICY,
        "ent_coef": _ent_coef,
        "target_update_interval": _int(1),
        "target_entropy": _target_entropy,
    },  # fmt: skip
    "td3": {
        **{k: v for k, v in _COMMON.items() if k not in ("use_sde", "sde_sample_freq")},
        **_OFF_POLICY,
        "policy_delay": _int(1),
        "target_policy_noise": _float(0.0),
        "target_noise_clip": _float(0.0),
        "noise_type": _optional(_choice("normal", "ornstein-uhlenbeck")),
        "noise_std": _float(0.0),
    },  # fmt: skip
    "ppo": {
        **_COMMON,
        "n_steps": _int(2),
        "batch_size": _int(2),
        "n_epochs": _int(1),
        "gae_lambda": _float(0.0, 1.0, lo_open=True),
        "clip_range": _schedule,
        "ent_coef": _float(0.0),
        "vf_coef": _float(0.0),
        "max_grad_norm": _float(0.0, lo_open=True),
        "target_kl": _optional(_float(0.0, lo_open=True)),
        "normalize_advantage": _bool,
    },  # fmt: skip
}
#: The env ids an entry may be keyed by: the bare env and the residual ids.
ENV_IDS = ("UnderactuatedUSV-v0", "UnderactuatedUSV-ResidualMBC-v0", "UnderactuatedUSV-ResidualANNC-v0")
RESIDUAL_IDS = ENV_IDS[1:]


@dataclass(frozen=True)
class PolicyKwargs:
    """``policy_kwargs``: ``net_arch`` a list of layer widths (shared shape) or a mapping
    ``{pi: [...], qf: [...]}`` / ``{pi: [...], vf: [...]}``; ``activation_fn`` a name of
    :data:`ACTIVATIONS`; ``log_std_init`` and ``ortho_init`` passed through when given."""

    net_arch: tuple[int, ...] | tuple[tuple[str, tuple[int, ...]], ...] = (64, 64)
    activation_fn: str = "relu"
    log_std_init: float | None = None
    ortho_init: bool | None = None

    def to_sb3(self) -> dict[str, Any]:
        import torch.nn as nn

        arch: Any = (
            list(self.net_arch)
            if self.net_arch and isinstance(self.net_arch[0], int)
            else {k: list(v) for k, v in self.net_arch}
        )
        out: dict[str, Any] = {"net_arch": arch, "activation_fn": getattr(nn, ACTIVATIONS[self.activation_fn])}
        if self.log_std_init is not None:
            out["log_std_init"] = self.log_std_init
        if self.ortho_init is not None:
            out["ortho_init"] = self.ortho_init
        return out


@dataclass(frozen=True)
class NormalizeConfig:
    """``VecNormalize`` settings (saved beside the model as ``vecnormalize.pkl``)."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0


@dataclass(frozen=True)
class EnvKwargs:
    """How the training env is built.  ``scenario`` a name of ``usv_gym.SCENARIOS``; ``mix``
    ``None`` (that scenario only), ``"degraded"`` (:mod:`agents.envs`) or a mix of
    :data:`agents.mixes.MIXES`; ``max_episode_steps``
    the training time limit (``None``: the scenario's horizon).  Residual ids only: ``scale``
    (N, N·m) or ``None`` for ``scale_fraction`` of the actuator scale, ``saturation`` or ``None``,
    ``presaturate`` (see :class:`agents.residual.ResidualCore`)."""

    scenario: str = "paper"
    mix: str | None = None
    max_episode_steps: int | None = None
    terminate_on_violation: bool = False
    scale: tuple[float, float] | None = None
    scale_fraction: float | None = None
    saturation: tuple[float, float] | None = None
    presaturate: bool = False

    def residual_kwargs(self) -> dict[str, Any]:
        out: dict[str, Any] = {"scale": self.scale, "saturation": self.saturation}
        if self.scale_fraction is not None:
            out["scale_fraction"] = self.scale_fraction
        if self.presaturate:
            out["presaturate"] = True
        return out


@dataclass(frozen=True)
class ShapingConfig:
    """Training-only reward shaping of :class:`agents.envs.VecShaping`."""

    margin_threshold: float = 0.2
    margin_weight: float = 0.0
    action_weight: float = 0.0
    alive_bonus: float = 0.0


@dataclass(frozen=True)
class AgentConfig:
    """One validated entry: what to train, on what, for how long, with which SB3 keywords."""

    algo: str
    env_id: str
    n_timesteps: int
    policy: str = "MlpPolicy"
    n_envs: int = 1
    checkpoint_freq: int = 10_000
    env_kwargs: EnvKwargs = field(default_factory=EnvKwargs)
    normalize: NormalizeConfig | None = field(default_factory=NormalizeConfig)
    shaping: ShapingConfig | None = None
    policy_kwargs: PolicyKwargs = field(default_factory=PolicyKwargs)
    hyperparams: tuple[tuple[str, Any], ...] = ()

    @property
    def controller(self) -> str | None:
        """``"mbc"``, ``"annc"`` or ``None`` (the bare env)."""
        return {"UnderactuatedUSV-ResidualMBC-v0": "mbc", "UnderactuatedUSV-ResidualANNC-v0": "annc"}.get(self.env_id)

    def algo_kwargs(self, n_actions: int = 2) -> dict[str, Any]:
        """The SB3 constructor keywords (schedules and action noise built)."""
        import numpy as np

        kw = dict(self.hyperparams)
        for k in ("learning_rate", "clip_range"):
            if isinstance(kw.get(k), str):
                kw[k] = LinearSchedule(float(kw[k][4:]))
        noise_type = kw.pop("noise_type", None)
        noise_std = kw.pop("noise_std", 0.1)
        if self.algo == "td3" and noise_type is not None:
            from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

            cls = NormalActionNoise if noise_type == "normal" else OrnsteinUhlenbeckActionNoise
            kw["action_noise"] = cls(mean=np.zeros(n_actions), sigma=noise_std * np.ones(n_actions))
        return kw

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hyperparams"] = dict(self.hyperparams)
        return d


def _fail(where: str, key: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"{where}: {key} = {value!r} is invalid: expected {expected}")


def _section(where: str, name: str, raw: Any, checkers: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(raw, Mapping):
        raise _fail(where, name, raw, "a mapping")
    out = {}
    for k, v in raw.items():
        if k not in checkers:
            raise ValueError(f"{where}: unknown key {name}.{k} (value {v!r}); allowed: {sorted(checkers)}")
        try:
            out[k] = checkers[k](v)
        except _Bad as exc:
            raise _fail(where, f"{name}.{k}", v, str(exc)) from None
    return out


def _net_arch(v):
    def widths(x):
        if (
            not isinstance(x, list)
            or not x
            or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in x)
        ):
            raise _Bad("a non-empty list of positive integers, or a mapping {pi: [...], qf|vf: [...]}")
        return tuple(x)

    if isinstance(v, Mapping):
        if not v or not set(v) <= {"pi", "qf", "vf"}:
            raise _Bad("a list of positive integers, or a mapping with keys among pi, qf, vf")
        return tuple((k, widths(x)) for k, x in v.items())
    return widths(v)


_POLICY_KEYS = {"net_arch": _net_arch, "activation_fn": _choice(*ACTIVATIONS), "log_std_init": _float(),
                "ortho_init": _bool}  # fmt: skip
_NORMALIZE_KEYS = {"norm_obs": _bool, "norm_reward": _bool, "clip_obs": _float(0.0, lo_open=True),
                   "clip_reward": _float(0.0, lo_open=True)}  # fmt: skip
_SHAPING_KEYS = {"margin_threshold": _float(0.0, 1.0, lo_open=True), "margin_weight": _float(0.0),
                 "action_weight": _float(0.0), "alive_bonus": _float(0.0)}  # fmt: skip
_ENV_KEYS = {
    "scenario": _choice(*SCENARIOS), "mix": _optional(_choice("degraded", *MIXES)),
    "max_episode_steps": _optional(_int(1)), "terminate_on_violation": _bool,
}  # fmt: skip
_RESIDUAL_ENV_KEYS = {"scale": _optional(_pair), "scale_fraction": _optional(_float(0.0, lo_open=True)),
                      "saturation": _optional(_pair), "presaturate": _bool}  # fmt: skip
_TOP = {"n_timesteps": _int(1), "policy": _choice("MlpPolicy"), "n_envs": _int(1), "checkpoint_freq": _int(1)}


def parse_entry(algo: str, env_id: str, raw: Any, *, source: str = "<config>") -> AgentConfig:
    """Validate one YAML entry into an :class:`AgentConfig`."""
    if algo not in ALGOS:
        raise ValueError(f"{source}: algo = {algo!r} is invalid: expected one of {list(ALGOS)}")
    where = f"{source}[{env_id}]"
    if env_id not in ENV_IDS:
        raise ValueError(f"{source}: env id {env_id!r} is invalid: expected one of {list(ENV_IDS)}")
    if not isinstance(raw, Mapping):
        raise _fail(source, env_id, raw, "a mapping of hyperparameters")
    if "n_timesteps" not in raw:
        raise ValueError(f"{where}: missing key n_timesteps")
    top: dict[str, Any] = {}
    hyper: dict[str, Any] = {}
    sections: dict[str, Any] = {}
    algo_keys = ALGO_KEYS[algo]
    for k, v in raw.items():
        if k in _TOP:
            try:
                top[k] = _TOP[k](v)
            except _Bad as exc:
                raise _fail(where, k, v, str(exc)) from None
        elif k in ("env_kwargs", "normalize", "shaping", "policy_kwargs"):
            sections[k] = v
        elif k in algo_keys:
            try:
                hyper[k] = algo_keys[k](v)
            except _Bad as exc:
                raise _fail(where, k, v, str(exc)) from None
        else:
            allowed = sorted([*_TOP, "env_kwargs", "normalize", "shaping", "policy_kwargs", *algo_keys])
            raise ValueError(f"{where}: unknown key {k} (value {v!r}) for {algo}; allowed: {allowed}")
    env_keys = {**_ENV_KEYS, **(_RESIDUAL_ENV_KEYS if env_id in RESIDUAL_IDS else {})}
    env_kwargs = EnvKwargs(**_section(where, "env_kwargs", sections.get("env_kwargs", {}), env_keys))
    norm_raw = sections.get("normalize", True)
    if isinstance(norm_raw, bool):
        normalize = NormalizeConfig() if norm_raw else None
    else:
        normalize = NormalizeConfig(**_section(where, "normalize", norm_raw, _NORMALIZE_KEYS))
    shaping_raw = sections.get("shaping")
    shaping = None if shaping_raw is None else ShapingConfig(**_section(where, "shaping", shaping_raw, _SHAPING_KEYS))
    policy_kwargs = PolicyKwargs(**_section(where, "policy_kwargs", sections.get("policy_kwargs", {}), _POLICY_KEYS))
    if algo == "ppo" and "batch_size" in hyper:
        n_steps = hyper.get("n_steps", 2048) * top.get("n_envs", 1)
        if n_steps % hyper["batch_size"]:
            raise _fail(where, "batch_size", hyper["batch_size"], f"a divisor of n_steps * n_envs = {n_steps}")
    return AgentConfig(
        algo=algo, env_id=env_id, env_kwargs=env_kwargs, normalize=normalize, shaping=shaping,
        policy_kwargs=policy_kwargs, hyperparams=tuple(sorted(hyper.items())), **top,
    )  # fmt: skip


def load_file(path: str | Path, algo: str) -> dict[str, AgentConfig]:
    """Every entry of one YAML file, validated."""
    path = Path(path)
    with open(path, encoding="utf-8") as fh:
        raw = yaml.safe_load(fh)
    if not isinstance(raw, Mapping):
        raise ValueError(f"{path}: the file must map env ids to hyperparameters, got {type(raw).__name__}")
    return {env_id: parse_entry(algo, env_id, entry, source=str(path)) for env_id, entry in raw.items()}


def load_config(algo: str, env_id: str, path: str | Path | None = None) -> AgentConfig:
    """The entry for ``env_id`` in ``path`` (default ``agents/hyperparams/<algo>.yml``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo = {algo!r} is invalid: expected one of {list(ALGOS)}")
    path = HYPERPARAMS_DIR / f"{algo}.yml" if path is None else Path(path)
    entries = load_file(path, algo)
    if env_id not in entries:
        raise ValueError(f"{path}: no entry for env id {env_id!r}; entries: {sorted(entries)}")
    return entries[env_id]
