"""Frozen-dataclass configuration helpers: dotted overrides, JSON round trip.

Every component's configuration is a frozen dataclass with defaults. Users change it with
``dataclasses.replace`` in code, or from the CLI with dotted overrides::

    f2f generate ... --set scene.cube_size=0.04 --set planner.name=RRTstar

The whole configuration is serialized with :func:`to_dict` into every dataset produced.

Values are checked by the dataclass itself: a config class derives from :class:`Checked`,
whose ``__post_init__`` checks every numeric field (tuple fields element-wise) against the
class's ``RANGES`` (a :class:`Range` per field name) and requires an undeclared numeric field
to be finite and non-negative (sizes, times, counts, gains, thresholds), then runs the
class's own cross-field :meth:`Checked.check`. Construction, ``dataclasses.replace``,
:func:`from_dict` and :func:`replace_path` all build through ``__init__``, so every command
gets the same error: ``camera.fovy=-5.0 is out of range; valid: (0, 180) deg``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import numbers
import types
import typing
from collections.abc import Iterable, Iterator, Mapping
from enum import Enum
from typing import Any, ClassVar, TypeVar

from sim.errors import InvalidParameterError

T = TypeVar("T")


class ConfigValueError(InvalidParameterError):
    """A config field holds a value outside its valid range; names the field and the range.

    ``field`` is dotted relative to ``owner`` (the class that refused the value) until
    :func:`replace_path` names it from the root of the config the user addressed.
    """

    def __init__(self, field: str, value: Any, valid: str, owner: str = ""):
        name = f"{owner}.{field}" if owner else field
        super().__init__(f"{name}={value!r} is out of range; valid: {valid}")
        self.field, self.value, self.valid, self.owner = field, value, valid, owner

    def within(self, section: str) -> ConfigValueError:
        """The same error with the field named from ``section`` (``camera`` + ``fovy``)."""
        return ConfigValueError(f"{section}.{self.field}", self.value, self.valid)

    def relative(self) -> ConfigValueError:
        """The same error without the class name (the field as a dotted override names it)."""
        return ConfigValueError(self.field, self.value, self.valid)


@dataclasses.dataclass(frozen=True)
class Range:
    """Valid values of a numeric config field (each element of a tuple field)."""

    low: float = 0.0
    high: float = math.inf
    low_open: bool = False  # ``low`` itself is not valid
    high_open: bool = False  # ``high`` itself is not valid
    unit: str = ""
    integer: bool = False  # the value must be a whole number (an int field is one anyway)

    def contains(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.integer and x != math.floor(x):
            return False
        lo_ok = x > self.low if self.low_open else x >= self.low
        hi_ok = x < self.high if self.high_open else x <= self.high
        return lo_ok and hi_ok

    def __str__(self) -> str:
        def num(v: float) -> str:
            return str(int(v)) if float(v).is_integer() else repr(v)

        if self.high == math.inf and self.low == -math.inf:
            text = "any finite number"
        elif self.high == math.inf:
            text = f"{'>' if self.low_open else '>='} {num(self.low)}"
        elif self.low == -math.inf:
            text = f"{'<' if self.high_open else '<='} {num(self.high)}"
        else:
            text = (f"{'(' if self.low_open else '['}{num(self.low)}, {num(self.high)}"
                    f"{')' if self.high_open else ']'}")
        return text + (f" {self.unit}" if self.unit else "")


def positive(unit: str = "") -> Range:
    """``> 0``: lengths, durations, rates, gains that cannot be zero."""
    return Range(0.0, low_open=True, unit=unit)


def at_least(low: float, unit: str = "") -> Range:
    return Range(low, unit=unit)


def between(low: float, high: float, unit: str = "", *, low_open: bool = False,
            high_open: bool = False) -> Range:
    return Range(low, high, low_open, high_open, unit)


ANY = Range(-math.inf, math.inf)
FRACTION = Range(0.0, 1.0)
NON_NEGATIVE = Range()  # the rule of every numeric field that declares no range


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _leaves(value: Any) -> Iterator[float]:
    """The numbers inside a field value (tuples and lists recursively; bools and str skipped)."""
    if isinstance(value, bool) or value is None or isinstance(value, (str, Enum)):
        return
    if isinstance(value, numbers.Real):
        yield float(value)
    elif isinstance(value, (tuple, list)):
        for v in value:
            yield from _leaves(v)


class Checked:
    """Mixin of a frozen config dataclass: its values are checked when it is built.

    ``RANGES`` maps field names to their :class:`Range`; every other numeric field must be
    finite and non-negative (so a new field is checked too). Subclasses add cross-field
    rules in :meth:`check`, raising :class:`ConfigValueError` for the field at fault.
    """

    RANGES: ClassVar[Mapping[str, Range]] = {}

    def __post_init__(self) -> None:
        check_fields(self)
        self.check()

    def check(self) -> None:
        """Cross-field rules (none by default)."""


def check_fields(cfg: Any) -> None:
    """Check every field of dataclass ``cfg`` against its class's ``RANGES`` (or >= 0).

    Raises:
        ConfigValueError: naming ``Class.field``, the value and its valid range.
    """
    cls: type = type(cfg)
    ranges: Mapping[str, Range] = getattr(cls, "RANGES", {})
    hints = _hints(cls)
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        hint = hints.get(f.name)
        if typing.get_origin(hint) is typing.Literal and value not in typing.get_args(hint):
            raise ConfigValueError(f.name, value, "one of " + ", ".join(
                map(repr, typing.get_args(hint))), owner=cls.__name__)
        if dataclasses.is_dataclass(value):
            continue  # a section checked itself when it was built
        r = ranges.get(f.name, NON_NEGATIVE)
        if hint is int and not isinstance(value, bool) and isinstance(value, numbers.Real):
            r = dataclasses.replace(r, integer=True)
        for x in _leaves(value):
            if not r.contains(x):
                raise ConfigValueError(f.name, value, str(r), owner=cls.__name__)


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


def _parsed(value: Any) -> Any:
    """The JSON a command-line string holds, else the string itself."""
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Convert a JSON value or a command-line string to the annotated field type ``tp``.

    A string is read as the field's type wants it: as is for a ``str`` field (so
    ``--set name=true`` stays the string "true"), as a number for a number, as JSON for a
    section or ``Any``; an error names the field and the type it expected.
    """
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return _parsed(value)
    if origin in (typing.Union, types.UnionType):
        if type(None) in args and (value is None or (
                isinstance(value, str) and value.strip().lower() in ("null", "none"))):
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
        if value not in args and _parsed(value) in args and not isinstance(_parsed(value), str):
            value = _parsed(value)  # a Literal of numbers or booleans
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
            try:
                return tp(value)
            except ValueError:
                return tp(_parsed(value))  # an Enum of numbers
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
        if tp is not str:
            value = _parsed(value)
        try:
            if isinstance(value, (str, bool)) and tp is not str:
                raise ValueError  # a number field takes a number, not "abc" or true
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


def _json_object(value: Any) -> Any:
    """``value``, or the JSON it holds when it is a string (None when it is not JSON)."""
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return None


def replace_path(cfg: T, path: str, value: Any, _where: str = "") -> T:
    """Return ``cfg`` with the (dotted) field ``path`` set to ``value`` (converted to its type:
    a string is parsed by the field's type, see :func:`_coerce`)."""
    head, _, rest = path.partition(".")
    where = f"{_where}.{head}" if _where else head
    if not dataclasses.is_dataclass(cfg):
        raise InvalidParameterError(f"cannot set {path!r}: {type(cfg).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(cfg)]
    if head not in names:
        raise InvalidParameterError(
            f"unknown config field {head!r} in {type(cfg).__name__}; valid fields: {names}"
        )
    current = getattr(cfg, head)
    try:
        if rest:
            new = replace_path(current, rest, value, where)
        else:
            if dataclasses.is_dataclass(current) and not isinstance(_json_object(value), dict):
                sub = [f.name for f in dataclasses.fields(current)]
                raise InvalidParameterError(
                    f"{head} is a section ({type(current).__name__}), not a value; set one of "
                    f"its fields, e.g. {head}.{sub[0]}=...; its fields: {sub}"
                )
            hints = typing.get_type_hints(type(cfg))
            new = _coerce(value, hints[head], where)
    except ConfigValueError as e:  # refused inside the section: name it from here
        raise (e.within(head) if rest or e.owner else e) from None
    try:
        return dataclasses.replace(cfg, **{head: new})  # type: ignore[type-var]
    except ConfigValueError as e:  # refused by cfg itself (a field or a cross-field rule)
        raise e.relative() from None


def apply_overrides(cfg: T, overrides: Iterable[str]) -> T:
    """Apply ``key.sub=value`` strings in order; each value is parsed by its field's type
    (``planner.depth_source=true`` sets the string "true", ``flight.speed=1.5`` a float)."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise InvalidParameterError(f"override {item!r} must look like 'section.field=value'")
        cfg = replace_path(cfg, key.strip(), raw)
    return cfg
