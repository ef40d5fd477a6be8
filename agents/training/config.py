"""Hyperparameters: YAML per algorithm keyed by env id, in RL Baselines3 Zoo's layout, parsed with
pydantic into frozen, validated dataclasses.  The same file trains with ``python -m agents.training.train``
and with ``python -m rl_zoo3.train --conf-file agents/training/hyperparams/<algo>.yml``.

A file ``agents/training/hyperparams/<algo>.yml`` maps env ids to entries that both read::

    UnderactuatedUSV-ResidualMBC-v0:
      n_timesteps: 150000
      policy: MlpPolicy
      n_envs: 2
      env_kwargs: {scenario: paper, max_episode_steps: 2500, scale: [100, 100]}
      normalize: {norm_obs: true, norm_reward: true}
      policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.ReLU)"
      learning_rate: 3.0e-4     # every other key: a keyword of the SB3 algorithm
      batch_size: 256

plus one section that only ``agents.training.train`` reads (rl_zoo3 looks up env ids and ignores it),
for what rl_zoo3 has no key for: the training distribution, reward shaping, checkpoints::

    agents.train:
      UnderactuatedUSV-ResidualMBC-v0:
        checkpoint_freq: 25000
        env_kwargs: {mix: degraded}
        shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.02}

(These keys may also sit in the entry itself; rl_zoo3 then cannot read that entry.)

Nothing is ever evaluated.  rl_zoo3 writes ``policy_kwargs`` and ``normalize`` as Python
expressions, which it ``eval``\\ s; here they are parsed (:func:`parse_python_value`): literals,
``dict(...)`` and ``nn.<activation>`` only.  ``policy_kwargs`` may also be a plain mapping with
``activation_fn`` a name (``relu``).  Schedules are ``lin_<float>``, as in rl_zoo3.

Every bad entry raises ``ValueError`` naming the file, the env id, the key and the value.

>>> cfg = load_config("sac", "UnderactuatedUSV-ResidualMBC-v0")
>>> cfg.algo, cfg.policy_kwargs.net_arch
('sac', (64, 64))
"""

from __future__ import annotations

import ast
import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ConfigDict, Field, ValidationError
from pydantic.dataclasses import dataclass

from agents.envs.mixes import MIXES
from agents.envs.yaml_files import load_yaml
from usv_gym.scenarios import SCENARIOS

__all__ = [
    "ALGOS",
    "ACTIVATIONS",
    "HYPERPARAMS_DIR",
    "TRAIN_SECTION",
    "LinearSchedule",
    "PolicyKwargs",
    "NormalizeConfig",
    "EnvKwargs",
    "ShapingConfig",
    "AgentConfig",
    "load_file",
    "load_config",
    "parse_entry",
    "parse_python_value",
]

HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
#: Algorithms by rl_zoo3's names: Stable-Baselines3's and sb3-contrib's.
ALGOS = ("sac", "ppo", "td3", "tqc", "crossq", "ppo_lstm", "trpo")
ON_POLICY = ("ppo", "ppo_lstm", "trpo")
#: The top-level key of the section only ``agents.training.train`` reads.
TRAIN_SECTION = "agents.train"
#: Activation names allowed in ``policy_kwargs.activation_fn`` (torch.nn class names).
ACTIVATIONS = {"relu": "ReLU", "tanh": "Tanh", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU", "silu": "SiLU"}
_CONFIG = ConfigDict(extra="forbid", strict=True)


class LinearSchedule:
    """``lin_<v>``: ``v`` times SB3's ``progress_remaining`` (1 at the start, 0 at the end)."""

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial!r}"


# -- value types ------------------------------------------------------------------------------------
def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("expected a finite number")
    return float(v)


def _lin(v: str) -> str:
    try:
        x = float(v[4:]) if v.startswith("lin_") else math.nan
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise ValueError("expected a positive number or 'lin_<positive number>'")
    return v


def _auto(v: str) -> str:
    if v == "auto":
        return v
    try:
        x = float(v[5:]) if v.startswith("auto_") else math.nan
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise ValueError("expected a number >= 0, 'auto' or 'auto_<positive number>'")
    return v


Num = Annotated[float, AfterValidator(_finite)]
PosNum = Annotated[float, Field(gt=0), AfterValidator(_finite)]
NonNeg = Annotated[float, Field(ge=0), AfterValidator(_finite)]
Unit = Annotated[float, Field(gt=0, le=1)]
PosInt = Annotated[int, Field(ge=1)]
NonNegInt = Annotated[int, Field(ge=0)]
Schedule = PosNum | Annotated[str, AfterValidator(_lin)]
Widths = Annotated[list[PosInt], Field(min_length=1)]
Pair = Annotated[list[PosNum], Field(min_length=2, max_length=2)]


@dataclass(frozen=True, config=_CONFIG)
class PolicyKwargs:
    """``policy_kwargs``: ``net_arch`` a list of layer widths (shared shape) or a mapping
    ``{pi: [...], qf: [...]}`` / ``{pi: [...], vf: [...]}``; ``activation_fn`` a name of
    :data:`ACTIVATIONS`; the other keys passed through when given (``n_critics``, ``n_quantiles``
    for TQC, ``lstm_hidden_size``, ``n_lstm_layers`` for ``ppo_lstm``)."""

    net_arch: Widths | dict[Literal["pi", "qf", "vf"], Widths] = (64, 64)
    activation_fn: Literal["relu", "tanh", "elu", "leaky_relu", "gelu", "silu"] = "relu"
    log_std_init: Num | None = None
    ortho_init: bool | None = None
    n_critics: PosInt | None = None
    n_quantiles: PosInt | None = None
    lstm_hidden_size: PosInt | None = None
    n_lstm_layers: PosInt | None = None

    def __post_init__(self) -> None:
        # YAML gives lists and mappings; the config holds tuples (hashable, frozen).
        if isinstance(self.net_arch, dict):
            if not self.net_arch:
                raise ValueError("net_arch: expected a non-empty mapping with keys among pi, qf, vf")
            object.__setattr__(self, "net_arch", tuple((k, tuple(v)) for k, v in self.net_arch.items()))
        else:
            object.__setattr__(self, "net_arch", tuple(self.net_arch))

    def to_sb3(self) -> dict[str, Any]:
        import torch.nn as nn

        arch: Any = (
            list(self.net_arch)
            if self.net_arch and isinstance(self.net_arch[0], int)
            else {k: list(v) for k, v in self.net_arch}
        )
        out: dict[str, Any] = {"net_arch": arch, "activation_fn": getattr(nn, ACTIVATIONS[self.activation_fn])}
        for k in ("log_std_init", "ortho_init", "n_critics", "n_quantiles", "lstm_hidden_size", "n_lstm_layers"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        return out


#: Policy keys each algorithm's policy accepts beyond net_arch, activation_fn.
_POLICY_EXTRAS = {
    "sac": {"log_std_init", "n_critics"},
    "td3": {"n_critics"},
    "tqc": {"log_std_init", "n_critics", "n_quantiles"},
    "crossq": {"log_std_init", "n_critics"},
    "ppo": {"log_std_init", "ortho_init"},
    "trpo": {"log_std_init", "ortho_init"},
    "ppo_lstm": {"log_std_init", "ortho_init", "lstm_hidden_size", "n_lstm_layers"},
}


@dataclass(frozen=True, config=_CONFIG)
class NormalizeConfig:
    """``VecNormalize`` settings (saved beside the model as ``vecnormalize.pkl``)."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: PosNum = 10.0
    clip_reward: PosNum = 10.0


@dataclass(frozen=True, config=_CONFIG)
class EnvKwargs:
    """How the training env is built.  ``scenario`` a name of ``usv_gym.SCENARIOS``; ``mix``
    ``None`` (that scenario only), ``"degraded"`` (:mod:`agents.envs`) or a mix of
    :data:`agents.envs.mixes.MIXES`; ``max_episode_steps`` the training time limit (``None``: the
    scenario's horizon).  Residual ids only: ``scale`` (N, N·m) or ``None`` for ``scale_fraction``
    of the actuator scale, ``saturation`` or ``None``, ``presaturate`` (see
    :class:`agents.envs.residual.ResidualCore`).  ``UnderactuatedUSV-ResidualAgent-v0`` only (and
    required there): ``base_agent``, the directory of the trained agent the residual acts around
    (:class:`agents.policies.agent_controller.AgentController`; a relative path is looked up from the
    working directory, then from the project root)."""

    scenario: str = "paper"
    mix: str | None = None
    max_episode_steps: PosInt | None = None
    terminate_on_violation: bool = False
    scale: Pair | None = None
    scale_fraction: PosNum | None = None
    saturation: Pair | None = None
    presaturate: bool = False
    base_agent: str | None = None

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario: expected one of {sorted(SCENARIOS)}")
        if self.mix is not None and self.mix not in ("degraded", *MIXES):
            raise ValueError(f"mix: expected None or one of {['degraded', *MIXES]}")
        for k in ("scale", "saturation"):
            if getattr(self, k) is not None:
                object.__setattr__(self, k, tuple(getattr(self, k)))

    def residual_kwargs(self) -> dict[str, Any]:
        out: dict[str, Any] = {"scale": self.scale, "saturation": self.saturation}
        if self.scale_fraction is not None:
            out["scale_fraction"] = self.scale_fraction
        if self.presaturate:
            out["presaturate"] = True
        if self.base_agent is not None:
            out["controller_kwargs"] = {"path": self.base_agent}
        return out


_RESIDUAL_ENV_KEYS = ("scale", "scale_fraction", "saturation", "presaturate", "base_agent")


@dataclass(frozen=True, config=_CONFIG)
class ShapingConfig:
    """Training-only reward shaping of :class:`agents.envs.VecShaping`."""

    margin_threshold: Unit = 0.2
    margin_weight: NonNeg = 0.0
    action_weight: NonNeg = 0.0
    alive_bonus: NonNeg = 0.0


# -- the algorithms' own keywords (a value given is passed to the SB3 constructor) -----------------
@dataclass(frozen=True, config=_CONFIG)
class _Common:
    learning_rate: Schedule | None = None
    gamma: Unit | None = None


@dataclass(frozen=True, config=_CONFIG)
class _OffPolicy(_Common):
    buffer_size: PosInt | None = None
    learning_starts: NonNegInt | None = None
    batch_size: PosInt | None = None
    train_freq: PosInt | None = None
    gradient_steps: Annotated[int, Field(ge=-1), AfterValidator(lambda v: _nonzero(v))] | None = None


def _nonzero(v: int) -> int:
    if v == 0:
        raise ValueError("expected an integer >= 1 or -1")
    return v


EntCoef = NonNeg | Annotated[str, AfterValidator(_auto)]
TargetEntropy = Num | Literal["auto"]


@dataclass(frozen=True, config=_CONFIG)
class SACKeys(_OffPolicy):
    use_sde: bool | None = None
    sde_sample_freq: Annotated[int, Field(ge=-1)] | None = None
    tau: Unit | None = None
    ent_coef: EntCoef | None = None
    target_update_interval: PosInt | None = None
    target_entropy: TargetEntropy | None = None


@dataclass(frozen=True, config=_CONFIG)
class TQCKeys(SACKeys):
    top_quantiles_to_drop_per_net: NonNegInt | None = None


@dataclass(frozen=True, config=_CONFIG)
class CrossQKeys(_OffPolicy):
    use_sde: bool | None = None
    sde_sample_freq: Annotated[int, Field(ge=-1)] | None = None
    ent_coef: EntCoef | None = None
    target_entropy: TargetEntropy | None = None
    policy_delay: PosInt | None = None


@dataclass(frozen=True, config=_CONFIG)
class TD3Keys(_OffPolicy):
    tau: Unit | None = None
    policy_delay: PosInt | None = None
    target_policy_noise: NonNeg | None = None
    target_noise_clip: NonNeg | None = None
    noise_type: Literal["normal", "ornstein-uhlenbeck"] | None = None
    noise_std: NonNeg | None = None


@dataclass(frozen=True, config=_CONFIG)
class _OnPolicy(_Common):
    use_sde: bool | None = None
    sde_sample_freq: Annotated[int, Field(ge=-1)] | None = None
    n_steps: Annotated[int, Field(ge=2)] | None = None
    batch_size: Annotated[int, Field(ge=2)] | None = None
    gae_lambda: Unit | None = None
    normalize_advantage: bool | None = None
    target_kl: PosNum | None = None


@dataclass(frozen=True, config=_CONFIG)
class PPOKeys(_OnPolicy):
    n_epochs: PosInt | None = None
    clip_range: Schedule | None = None
    ent_coef: NonNeg | None = None
    vf_coef: NonNeg | None = None
    max_grad_norm: PosNum | None = None


@dataclass(frozen=True, config=_CONFIG)
class TRPOKeys(_OnPolicy):
    cg_max_steps: PosInt | None = None
    cg_damping: PosNum | None = None
    line_search_shrinking_factor: Unit | None = None
    line_search_max_iter: PosInt | None = None
    n_critic_updates: PosInt | None = None
    sub_sampling_factor: PosInt | None = None


#: Each algorithm's keyword model.
ALGO_KEYS: dict[str, type] = {"sac": SACKeys, "tqc": TQCKeys, "crossq": CrossQKeys, "td3": TD3Keys, "ppo": PPOKeys,
                              "ppo_lstm": PPOKeys, "trpo": TRPOKeys}  # fmt: skip
#: The policy each algorithm trains with (rl_zoo3's name).
POLICIES = {a: ("MlpLstmPolicy" if a == "ppo_lstm" else "MlpPolicy") for a in ALGOS}
#: The env ids an entry may be keyed by: the bare env and the residual ids.
ENV_IDS = (
    "UnderactuatedUSV-v0",
    "UnderactuatedUSV-ResidualMBC-v0",
    "UnderactuatedUSV-ResidualANNC-v0",
    "UnderactuatedUSV-ResidualAgent-v0",
)
RESIDUAL_IDS = ENV_IDS[1:]


@dataclass(frozen=True, config=ConfigDict(extra="forbid", arbitrary_types_allowed=True))
class AgentConfig:
    """One validated entry: what to train, on what, for how long, with which SB3 keywords."""

    algo: Literal["sac", "ppo", "td3", "tqc", "crossq", "ppo_lstm", "trpo"]
    env_id: str
    n_timesteps: PosInt
    policy: str = "MlpPolicy"
    n_envs: PosInt = 1
    checkpoint_freq: PosInt = 10_000
    env_kwargs: EnvKwargs = dataclasses.field(default_factory=EnvKwargs)
    normalize: NormalizeConfig | None = dataclasses.field(default_factory=NormalizeConfig)
    shaping: ShapingConfig | None = None
    policy_kwargs: PolicyKwargs = dataclasses.field(default_factory=PolicyKwargs)
    hyperparams: tuple[tuple[str, Any], ...] = ()

    @property
    def controller(self) -> str | None:
        """``"mbc"``, ``"annc"``, ``"agent"`` (a trained agent, ``env_kwargs.base_agent``) or ``None``
        (the bare env)."""
        return {"UnderactuatedUSV-ResidualMBC-v0": "mbc", "UnderactuatedUSV-ResidualANNC-v0": "annc",
                "UnderactuatedUSV-ResidualAgent-v0": "agent"}.get(self.env_id)  # fmt: skip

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
        d = dataclasses.asdict(self)
        d["hyperparams"] = dict(self.hyperparams)
        return d


# -- rl_zoo3's Python-expression values, parsed without evaluation ----------------------------------
_NN_NAMES = {v: k for k, v in ACTIVATIONS.items()}


def parse_python_value(text: str) -> Any:
    """A value rl_zoo3 would ``eval`` (``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``,
    ``"{'norm_obs': True}"``), read without evaluating anything: numbers, strings, booleans,
    ``None``, lists, tuples, ``{...}`` and ``dict(key=...)`` mappings, and ``nn.<activation>``
    (returned as its name in :data:`ACTIVATIONS`).  Anything else raises ``ValueError``."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        raise ValueError(f"expected a Python literal or dict(...), got {text!r}") from None

    def conv(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            v = conv(node.operand)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return -v
        elif isinstance(node, (ast.List, ast.Tuple)):
            return [conv(e) for e in node.elts]
        elif isinstance(node, ast.Dict) and None not in node.keys:
            return {conv(k): conv(v) for k, v in zip(node.keys, node.values)}
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
              and not node.args and all(kw.arg for kw in node.keywords)):  # fmt: skip
            return {kw.arg: conv(kw.value) for kw in node.keywords}
        elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn"
              and node.attr in _NN_NAMES):  # fmt: skip
            return _NN_NAMES[node.attr]
        raise ValueError(f"{ast.unparse(node)!r} is not allowed (only literals, dict(...) and nn.<activation>)")

    return conv(tree.body)


# -- parsing ----------------------------------------------------------------------------------------
def _walk(raw: Any, loc: tuple) -> tuple[str, Any]:
    """The user's key path and value at pydantic's error location (union branches and list
    indices dropped: the message names the key and shows its whole value)."""
    path, value = [], raw
    for part in loc:
        if isinstance(value, Mapping) and part in value:
            path.append(str(part))
            value = value[part]
        elif isinstance(value, Mapping) and isinstance(part, str) and not path:
            continue
        else:
            break
    return ".".join(path), value


def _validate(where: str, cls: type, raw: Any, *, prefix: str = "", allowed_extra: tuple = ()) -> Any:
    """``cls`` built from the mapping ``raw``, or a ``ValueError`` naming the key and the value."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where}: {prefix.rstrip('.') or 'entry'} = {raw!r} is invalid: expected a mapping")
    try:
        return cls(**{str(k): v for k, v in raw.items()})
    except ValidationError as exc:
        err = exc.errors()[0]
        if err["type"] == "unexpected_keyword_argument" or err["type"] == "extra_forbidden":
            key = str(err["loc"][-1])
            allowed = sorted([f.name for f in dataclasses.fields(cls)] + list(allowed_extra))
            raise ValueError(f"{where}: unknown key {prefix}{key} (value {raw[key]!r}); allowed: {allowed}") from None
        path, value = _walk(raw, err["loc"])
        if not path and err["type"] == "value_error":  # a __post_init__ check names its field
            path, _, _ = err["msg"].removeprefix("Value error, ").partition(":")
            value = raw.get(path)
        msg = err["msg"].removeprefix("Value error, ")
        raise ValueError(f"{where}: {prefix}{path} = {value!r} is invalid: {msg}") from None


def _python_values(where: str, raw: dict[str, Any]) -> dict[str, Any]:
    out = dict(raw)
    for key in ("policy_kwargs", "normalize"):
        if isinstance(out.get(key), str):
            try:
                out[key] = parse_python_value(out[key])
            except ValueError as exc:
                raise ValueError(f"{where}: {key} = {raw[key]!r} is invalid: {exc}") from None
    return out


_SECTIONS = ("env_kwargs", "normalize", "shaping", "policy_kwargs")
_TOP = ("n_timesteps", "policy", "n_envs", "checkpoint_freq")


def parse_entry(algo: str, env_id: str, raw: Any, *, source: str = "<config>") -> AgentConfig:
    """Validate one YAML entry into an :class:`AgentConfig`."""
    if algo not in ALGOS:
        raise ValueError(f"{source}: algo = {algo!r} is invalid: expected one of {list(ALGOS)}")
    where = f"{source}[{env_id}]"
    if env_id not in ENV_IDS:
        raise ValueError(f"{source}: env id {env_id!r} is invalid: expected one of {list(ENV_IDS)}")
    if not isinstance(raw, Mapping):
        raise ValueError(f"{source}: {env_id} = {raw!r} is invalid: expected a mapping of hyperparameters")
    if "n_timesteps" not in raw:
        raise ValueError(f"{where}: missing key n_timesteps")
    raw = _python_values(where, raw)
    keys_cls = ALGO_KEYS[algo]
    algo_names = {f.name for f in dataclasses.fields(keys_cls)}
    for k, v in raw.items():
        if k not in (*_TOP, *_SECTIONS) and k not in algo_names:
            allowed = sorted([*_TOP, *_SECTIONS, *algo_names])
            raise ValueError(f"{where}: unknown key {k} (value {v!r}) for {algo}; allowed: {allowed}")
    hyper_raw = {k: v for k, v in raw.items() if k in algo_names}
    hyper_obj = _validate(where, keys_cls, hyper_raw)
    hyper = {k: getattr(hyper_obj, k) for k in hyper_raw}
    env_raw = raw.get("env_kwargs", {})
    if env_id not in RESIDUAL_IDS and isinstance(env_raw, Mapping):
        for k in _RESIDUAL_ENV_KEYS:
            if k in env_raw:
                raise ValueError(f"{where}: unknown key env_kwargs.{k} (value {env_raw[k]!r}): the bare env has no "
                                 "residual")  # fmt: skip
    env_kwargs = _validate(where, EnvKwargs, env_raw, prefix="env_kwargs.")
    agent_id = env_id == "UnderactuatedUSV-ResidualAgent-v0"
    if agent_id and env_kwargs.base_agent is None:
        raise ValueError(f"{where}: missing key env_kwargs.base_agent: {env_id} needs the directory of the trained "
                         "agent its residual acts around")  # fmt: skip
    if not agent_id and env_kwargs.base_agent is not None:
        raise ValueError(f"{where}: unknown key env_kwargs.base_agent (value {env_kwargs.base_agent!r}): only "
                         "UnderactuatedUSV-ResidualAgent-v0 acts around a trained agent")  # fmt: skip
    norm_raw = raw.get("normalize", True)
    if isinstance(norm_raw, bool):
        normalize = NormalizeConfig() if norm_raw else None
    else:
        normalize = _validate(where, NormalizeConfig, norm_raw, prefix="normalize.")
    shaping_raw = raw.get("shaping")
    shaping = None if shaping_raw is None else _validate(where, ShapingConfig, shaping_raw, prefix="shaping.")
    pk_raw = raw.get("policy_kwargs", {})
    policy_kwargs = _validate(where, PolicyKwargs, pk_raw, prefix="policy_kwargs.")
    for k in ("log_std_init", "ortho_init", "n_critics", "n_quantiles", "lstm_hidden_size", "n_lstm_layers"):
        if getattr(policy_kwargs, k) is not None and k not in _POLICY_EXTRAS[algo]:
            raise ValueError(f"{where}: unknown key policy_kwargs.{k} (value {pk_raw[k]!r}) for {algo}")
    top = {k: raw[k] for k in _TOP if k in raw}
    policy = top.get("policy", POLICIES[algo])
    if policy != POLICIES[algo]:
        raise ValueError(f"{where}: policy = {policy!r} is invalid: expected {POLICIES[algo]!r} for {algo}")
    if algo in ON_POLICY and "batch_size" in hyper:
        n_steps = hyper.get("n_steps", 2048) * top.get("n_envs", 1)
        if n_steps % hyper["batch_size"]:
            raise ValueError(
                f"{where}: batch_size = {hyper['batch_size']!r} is invalid: expected a divisor of n_steps * n_envs "
                f"= {n_steps}"
            )
    try:
        return AgentConfig(
            algo=algo, env_id=env_id, env_kwargs=env_kwargs, normalize=normalize, shaping=shaping,
            policy_kwargs=policy_kwargs, hyperparams=tuple(sorted(hyper.items())), **top,
        )  # fmt: skip
    except ValidationError as exc:
        err = exc.errors()[0]
        key = str(err["loc"][0]) if err["loc"] else "entry"
        raise ValueError(f"{where}: {key} = {raw.get(key)!r} is invalid: {err['msg']}") from None


def _merge(entry: Any, extra: Any) -> Any:
    """``entry`` with the ``agents.training.train`` keys of the same env id (mappings merged one level)."""
    if not isinstance(entry, Mapping) or not isinstance(extra, Mapping):
        return entry
    out = dict(entry)
    for k, v in extra.items():
        out[k] = {**out[k], **v} if isinstance(out.get(k), Mapping) and isinstance(v, Mapping) else v
    return out


def load_file(path: str | Path, algo: str) -> dict[str, AgentConfig]:
    """Every entry of one YAML file, validated (with its ``agents.training.train`` keys merged in)."""
    path = Path(path)
    raw = load_yaml(path, "hyperparameter file")
    if not isinstance(raw, Mapping):
        raise ValueError(f"{path}: the file must map env ids to hyperparameters, got {type(raw).__name__}")
    section = raw.get(TRAIN_SECTION, {})
    if not isinstance(section, Mapping):
        raise ValueError(f"{path}: {TRAIN_SECTION} = {section!r} is invalid: expected a mapping of env ids")
    for env_id in section:
        if env_id not in raw:
            raise ValueError(f"{path}: {TRAIN_SECTION} names env id {env_id!r}, which has no entry")
    return {
        env_id: parse_entry(algo, env_id, _merge(entry, section.get(env_id, {})), source=str(path))
        for env_id, entry in raw.items()
        if env_id != TRAIN_SECTION
    }


def load_config(algo: str, env_id: str, path: str | Path | None = None) -> AgentConfig:
    """The entry for ``env_id`` in ``path`` (default ``agents/training/hyperparams/<algo>.yml``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo = {algo!r} is invalid: expected one of {list(ALGOS)}")
    path = HYPERPARAMS_DIR / f"{algo}.yml" if path is None else Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such hyperparameter file (write one with an entry for {env_id!r})")
    entries = load_file(path, algo)
    if env_id not in entries:
        raise ValueError(f"{path}: no entry for env id {env_id!r}; entries: {sorted(entries)}")
    return entries[env_id]
