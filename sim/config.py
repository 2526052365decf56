"""Frozen-dataclass configuration helpers: dotted overrides, JSON round trip.

Every component's configuration is a frozen dataclass with defaults. Users change it with
``dataclasses.replace`` in code, or from the CLI with dotted overrides::

    f2f generate ... --set scene.cube_size=0.04 --set planner.name=RRTstar

The whole configuration is serialized with :func:`to_dict` into every dataset produced.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Iterable
from enum import Enum
from typing import Any, TypeVar

from sim.errors import InvalidParameterError

T = TypeVar("T")


def to_dict(cfg: Any) -> Any:
    """Recursively convert a dataclass config (with tuples, enums) to JSON-able values."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, Enum):
        return cfg.value
    if isinstance(cfg, (list, tuple)):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {str(k): to_dict(v) for k, v in cfg.items()}
    return cfg


def to_json(cfg: Any) -> str:
    """The config as canonical JSON (sorted keys), as stored in datasets."""
    return json.dumps(to_dict(cfg), sort_keys=True)


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Convert a JSON/CLI value to the annotated field type ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(value, a, where)
            except (InvalidParameterError, TypeError, ValueError) as e:
                errors.append(str(e))
        raise InvalidParameterError(f"{where}: cannot read {value!r} as {tp}")
    if origin is typing.Literal:
        if value not in args:
            raise InvalidParameterError(f"{where}: {value!r} is not one of {list(args)}")
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = json.loads(value) if value.strip().startswith("[") else value.split(",")
        if not isinstance(value, (list, tuple)):
            raise InvalidParameterError(f"{where}: expected a list, got {value!r}")
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], where) for v in value)
        if origin is tuple and args:
            if len(args) != len(value):
                raise InvalidParameterError(f"{where}: expected {len(args)} values, got {value!r}")
            return tuple(_coerce(v, a, where) for v, a in zip(value, args))
        return type(value)(value) if origin is list else tuple(value)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if isinstance(value, str):
            value = json.loads(value)
        return from_dict(tp, value)
    if isinstance(tp, type) and issubclass(tp, Enum):
        try:
            return tp(value)
        except ValueError:
            raise InvalidParameterError(
                f"{where}: {value!r} is not one of {[m.value for m in tp]}"
            ) from None
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
            return False
        raise InvalidParameterError(f"{where}: expected true/false, got {value!r}")
    if tp in (int, float, str):
        try:
            if tp is int and isinstance(value, float) and not value.is_integer():
                raise ValueError
            return tp(value)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                f"{where}: expected {tp.__name__}, got {value!r}"
            ) from None
    return value


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Build dataclass ``cls`` from a dict as written by :func:`to_dict` (unknown keys error)."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - names
    if unknown:
        raise InvalidParameterError(
            f"{cls.__name__}: unknown field(s) {sorted(unknown)}; valid fields: {sorted(names)}"
        )
    kwargs = {k: _coerce(v, hints[k], f"{cls.__name__}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def replace_path(cfg: T, path: str, value: Any) -> T:
    """Return ``cfg`` with the (dotted) field ``path`` set to ``value`` (converted to its type)."""
    head, _, rest = path.partition(".")
    if not dataclasses.is_dataclass(cfg):
        raise InvalidParameterError(f"cannot set {path!r}: {type(cfg).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(cfg)]
    if head not in names:
        raise InvalidParameterError(
            f"unknown config field {head!r} in {type(cfg).__name__}; valid fields: {names}"
        )
    current = getattr(cfg, head)
    if rest:
        new = replace_path(current, rest, value)
    else:
        hints = typing.get_type_hints(type(cfg))
        new = _coerce(value, hints[head], f"{type(cfg).__name__}.{head}")
    return dataclasses.replace(cfg, **{head: new})  # type: ignore[type-var]


def apply_overrides(cfg: T, overrides: Iterable[str]) -> T:
    """Apply ``key.sub=value`` strings (values parsed as JSON when they parse, else strings)."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise InvalidParameterError(f"override {item!r} must look like 'section.field=value'")
        try:
            value: Any = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        cfg = replace_path(cfg, key.strip(), value)
    return cfg
