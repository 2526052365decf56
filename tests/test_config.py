"""Dotted overrides and JSON round trip of frozen-dataclass configs."""

import dataclasses
import json
from enum import Enum
from typing import Literal

import pytest

from f2f.errors import InvalidParameterError
from sim.config import apply_overrides, from_dict, to_dict, to_json


class Mode(str, Enum):
    A = "a"
    B = "b"


@dataclasses.dataclass(frozen=True)
class Inner:
    size: float = 0.04
    count: int = 3
    name: str = "x"
    flag: bool = False
    rgb: tuple[float, float, float] = (1.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Outer:
    inner: Inner = Inner()
    mode: Mode = Mode.A
    kind: Literal["rrt", "prm"] = "rrt"
    opt: float | None = None


def test_overrides_convert_types():
    cfg = apply_overrides(
        Outer(),
        ["inner.size=0.05", "inner.count=4", "inner.flag=true", "mode=b", "kind=prm",
         "inner.rgb=[0, 1, 0]", "opt=2.5", "inner.name=abc"],
    )
    assert cfg.inner == Inner(size=0.05, count=4, name="abc", flag=True, rgb=(0.0, 1.0, 0.0))
    assert cfg.mode is Mode.B and cfg.kind == "prm" and cfg.opt == 2.5
    assert Outer().inner.size == 0.04  # the default is untouched (frozen)


@pytest.mark.parametrize(
    "bad, match",
    [("inner.nope=1", "unknown config field 'nope'"), ("inner.count=1.5", "expected int"),
     ("mode=c", "not one of"), ("kind=x", "not one of"), ("inner.size", "must look like"),
     ("inner.rgb=[1,2]", "expected 3 values")],
)
def test_bad_overrides_name_the_fix(bad, match):
    with pytest.raises(InvalidParameterError, match=match):
        apply_overrides(Outer(), [bad])


def test_json_round_trip():
    cfg = apply_overrides(Outer(), ["inner.size=0.03", "mode=b"])
    data = json.loads(to_json(cfg))
    assert data == to_dict(cfg)
    assert from_dict(Outer, data) == cfg
    with pytest.raises(InvalidParameterError, match="unknown field"):
        from_dict(Outer, {**data, "extra": 1})
