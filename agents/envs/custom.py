"""Your own scenario and import strings (``package.module:factory``); your own policy is in
:mod:`agents.policies.custom`.

A **scenario** is a ``usv_gym.Scenario``, named by a registered name (``paper``), by
``package.module:factory`` (``factory()`` returns a ``Scenario``, or the attribute is one), or by
a YAML file, validated field by field like every ``Scenario`` (:func:`scenario_from_mapping`)::

    name: circle-8m
    base: paper-calm                      # start from a named scenario (default: paper)
    reference: {type: Circle, radius: 8.0, omega: 0.1}
    bounds: {up0: [2, 2, 3.5], up_inf: [0.3, 0.3, 0.3], low0: [2, 2, 3.5], low_inf: [0.3, 0.3, 0.3]}
    disturbance: {type: ConstantDisturbance, force: [1.0, 0.5, 0.1]}
    eta0: [0.5, -0.5, 0.3]                # the circle starts at its origin, heading 0
    nu0: [0.8, 0.0, 0.1]
    horizon: 60.0

``reference`` and ``disturbance`` take ``type`` (a class of ``usv_gym``) and that class's fields;
``bounds``, ``noise``, ``actuator`` the fields of ``PerformanceBounds``, ``SensorNoise``,
``Actuator``; ``vessel`` and ``nominal`` ``PAPER_TABLE1``, ``SKJETNE_2004`` or ``VesselParams``
fields.  An unknown key or a bad value raises ``ValueError`` naming the file, the key and the value.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import usv_gym
from agents.envs.yaml_files import load_yaml
from usv_gym.scenarios import Scenario, get_scenario

__all__ = ["load_object", "load_scenario", "scenario_from_mapping", "scenario_from_yaml"]

_REFERENCES = ("PaperLineEllipse", "StraightLine", "Circle", "FigureEight", "FixedPoint")
_DISTURBANCES = ("NoDisturbance", "PaperDisturbance", "ConstantDisturbance", "GaussMarkovDisturbance",
                 "WaveDisturbance")  # fmt: skip
_VESSELS = {"PAPER_TABLE1": usv_gym.PAPER_TABLE1, "SKJETNE_2004": usv_gym.SKJETNE_2004}


def load_object(spec: str, *, what: str = "object") -> Any:
    """The attribute named by ``package.module:attr`` (``attr`` may be dotted)."""
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise ValueError(f"{what} = {spec!r} is invalid: expected 'package.module:name'")
    module_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"{what} = {spec!r} is invalid: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{what} = {spec!r} is invalid: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def load_scenario(spec: str | Scenario) -> Scenario:
    """A registered name, ``package.module:factory``, or a YAML file (``.yml``/``.yaml``)."""
    if isinstance(spec, Scenario):
        return spec
    if not isinstance(spec, str):
        raise ValueError(f"scenario = {spec!r} is invalid: expected a name, 'package.module:factory' or a YAML file")
    if spec.endswith((".yml", ".yaml")):
        return scenario_from_yaml(spec)
    if ":" in spec:
        obj = load_object(spec, what="scenario")
        scen = obj() if callable(obj) and not isinstance(obj, Scenario) else obj
        if not isinstance(scen, Scenario):
            raise ValueError(f"scenario = {spec!r} is invalid: expected a usv_gym.Scenario, got {scen!r}")
        return scen
    return get_scenario(spec)


def _build(where: str, key: str, cls: type, raw: Any) -> Any:
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where}: {key} = {raw!r} is invalid: expected a mapping of {cls.__name__} fields")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key {key}.{unknown[0]} (value {raw[unknown[0]]!r}); {cls.__name__} "
                         f"fields are {sorted(names)}")  # fmt: skip
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{where}: {key}: {exc}") from None


def _typed(where: str, key: str, raw: Any, allowed: tuple[str, ...]) -> Any:
    if not isinstance(raw, Mapping) or "type" not in raw:
        raise ValueError(
            f"{where}: {key} = {raw!r} is invalid: expected a mapping with 'type' (one of {list(allowed)})"
        )
    kind = raw["type"]
    if kind not in allowed:
        raise ValueError(f"{where}: {key}.type = {kind!r} is invalid: expected one of {list(allowed)}")
    return _build(where, key, getattr(usv_gym, kind), {k: v for k, v in raw.items() if k != "type"})


def _vessel(where: str, key: str, raw: Any) -> Any:
    if raw is None and key == "nominal":
        return None
    if isinstance(raw, str):
        if raw not in _VESSELS:
            raise ValueError(f"{where}: {key} = {raw!r} is invalid: expected one of {sorted(_VESSELS)} or a mapping")
        return _VESSELS[raw]
    return _build(where, key, usv_gym.VesselParams, raw)


def scenario_from_mapping(raw: Any, *, source: str = "<scenario>") -> Scenario:
    """A validated ``Scenario`` from a mapping (the layout of the module docstring)."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"{source}: a scenario file must be a mapping of Scenario fields, got {raw!r}")
    raw = dict(raw)
    base_name = raw.pop("base", "paper")
    try:
        base = get_scenario(base_name)
    except ValueError as exc:
        raise ValueError(f"{source}: base = {base_name!r} is invalid: {exc}") from None
    fields = {f.name for f in dataclasses.fields(Scenario)}
    changes: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in fields:
            raise ValueError(f"{source}: unknown key {key} (value {value!r}); Scenario fields are "
                             f"{sorted(fields | {'base'})}")  # fmt: skip
        if key == "reference":
            changes[key] = _typed(source, key, value, _REFERENCES)
        elif key == "disturbance":
            changes[key] = _typed(source, key, value, _DISTURBANCES)
        elif key == "bounds":
            changes[key] = _build(source, key, usv_gym.PerformanceBounds, value)
        elif key == "noise":
            changes[key] = _build(source, key, usv_gym.SensorNoise, value)
        elif key == "actuator":
            changes[key] = _build(source, key, usv_gym.Actuator, value)
        elif key in ("vessel", "nominal"):
            changes[key] = _vessel(source, key, value)
        else:
            changes[key] = tuple(value) if isinstance(value, list) else value
    try:
        return base.replace(**changes)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def scenario_from_yaml(path: str | Path) -> Scenario:
    """A validated ``Scenario`` from a YAML file (:func:`agents.envs.yaml_files.load_yaml`: nothing
    is constructed from tags, aliases are refused)."""
    return scenario_from_mapping(load_yaml(path, "scenario file"), source=str(path))
