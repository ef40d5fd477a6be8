"""What an agent needs beyond the env's own observation and schedule, as records of the agent
format (``manifest.json`` field ``augmentations``).

Each kind is a subclass of :class:`Augmentation` in the module of the wrapper it applies
(:mod:`agents.envs.held`, :mod:`agents.envs.observer`, :mod:`agents.envs.preview`), registered
by :func:`register`; :mod:`agents.envs` imports them all, so a new augmentation is one new
module and one import line there.  A kind declares its record's fields (``FIELDS``) and checks
their values in ``__init__``; it wraps the env the agent acts in (:meth:`Augmentation.wrap_env`,
in the order of the records) and/or the policy (:meth:`Augmentation.wrap_policy`).

>>> import agents.envs
>>> type(parse([{"kind": "hold", "periods": 5}])[0]).__name__
'HoldDecisions'
>>> parse([{"kind": "hold", "periods": 0}])
Traceback (most recent call last):
...
ValueError: augmentations[0] (hold): field 'periods' must be an integer >= 1 (env periods per decision), got 0
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:  # annotations only: this module imports without Stable-Baselines3 (a CLI's --help)
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["Augmentation", "REGISTRY", "BUILTIN", "kinds", "register", "parse", "records", "wrap_env", "wrap_policy"]


class Augmentation:
    """One record of ``augmentations``: its ``kind``, its fields, what it wraps.

    Subclasses set ``KIND`` and ``FIELDS`` and check the record's values in ``__init__``,
    raising a ``ValueError`` whose message names the field and the value.
    """

    KIND: ClassVar[str] = ""
    FIELDS: ClassVar[tuple[str, ...]] = ()

    def record(self) -> dict[str, Any]:
        """The record as the manifest stores it (JSON)."""
        raise NotImplementedError

    def wrap_env(self, venv: VecEnv) -> VecEnv:
        """The env the policy acts in, given the one below this augmentation (default: unchanged)."""
        return venv

    def wrap_policy(self, policy: Any) -> Any:
        """The policy as it acts, given the rebuilt one (default: unchanged)."""
        return policy


#: Augmentation classes by ``kind`` (the built-in ones once :func:`kinds` has run).
REGISTRY: dict[str, type[Augmentation]] = {}
#: The modules of the built-in kinds, each registering its class when imported (they wrap SB3
#: envs, so they are imported where an augmentation is first looked up, not with the package).
BUILTIN = ("agents.envs.held", "agents.envs.observer", "agents.envs.preview")


def kinds() -> dict[str, type[Augmentation]]:
    """:data:`REGISTRY`, the built-in kinds imported first."""
    for name in BUILTIN:
        importlib.import_module(name)
    return REGISTRY


def register(cls: type[Augmentation]) -> type[Augmentation]:
    """Class decorator: make ``cls`` the augmentation of records of kind ``cls.KIND``."""
    if not cls.KIND or cls.KIND in REGISTRY and REGISTRY[cls.KIND] is not cls:
        raise ValueError(f"augmentation kind {cls.KIND!r} is empty or registered twice")
    REGISTRY[cls.KIND] = cls
    return cls


def parse(items: Sequence[dict[str, Any]], fields: Sequence[str] | None = None) -> list[Augmentation]:
    """The records ``items`` as augmentations, each checked by its kind; ``fields`` names where
    each record stands (for messages; default ``augmentations[i]``)."""
    out = []
    known = kinds()
    for i, item in enumerate(items):
        where = fields[i] if fields is not None else f"augmentations[{i}]"
        kind = item.get("kind") if isinstance(item, dict) else None
        if kind not in known:
            raise ValueError(f"{where}: unknown augmentation kind {kind!r}; known: {sorted(known)}")
        cls = known[kind]
        unknown = sorted(set(item) - {"kind", *cls.FIELDS})
        missing = sorted(set(cls.FIELDS) - set(item))
        if unknown or missing:
            raise ValueError(f"{where} ({kind}): fields must be {list(cls.FIELDS)}, missing {missing}, "
                             f"unexpected {unknown}")  # fmt: skip
        try:
            out.append(cls(**{k: item[k] for k in cls.FIELDS}))
        except ValueError as exc:
            raise ValueError(f"{where} ({kind}): {exc}") from None
    return out


def records(augmentations: Sequence[Augmentation]) -> list[dict[str, Any]]:
    """The manifest's ``augmentations`` field for ``augmentations``."""
    return [{"kind": a.KIND, **a.record()} for a in augmentations]


def wrap_env(venv: VecEnv, augmentations: Sequence[Augmentation]) -> VecEnv:
    """``venv`` wrapped by every augmentation, in order."""
    for a in augmentations:
        venv = a.wrap_env(venv)
    return venv


def wrap_policy(policy: Any, augmentations: Sequence[Augmentation]) -> Any:
    """``policy`` wrapped by every augmentation, in order."""
    for a in augmentations:
        policy = a.wrap_policy(policy)
    return policy
