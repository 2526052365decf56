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


# ---------------------------------------------------------------- value ranges (issue 11)

def _sections(root):
    """(dotted name, config instance) of every Checked section under ``root``."""
    from sim.config import Checked

    out = []
    for f in dataclasses.fields(root):
        v = getattr(root, f.name)
        if isinstance(v, Checked):
            out.append((f.name, v))
    return out


def _roots():
    from sim.forest.config import SimConfig
    from sim.panda.config import PandaConfig

    return [PandaConfig(), SimConfig()]


def _numeric_fields():
    cases = []
    for root in _roots():
        for section, cfg in _sections(root):
            for f in dataclasses.fields(cfg):
                v = getattr(cfg, f.name)
                if isinstance(v, bool) or isinstance(v, str):
                    continue
                if isinstance(v, (int, float)) or (isinstance(v, tuple) and v and all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                    cases.append((root, f"{section}.{f.name}", v))
    return cases


@pytest.mark.parametrize("root, path, default", _numeric_fields(),
                         ids=lambda x: x if isinstance(x, str) else "")
def test_every_numeric_field_refuses_nan_naming_itself(root, path, default):
    """Every numeric field is checked, declared or not (new fields too): NaN never passes."""
    from sim.config import ConfigValueError

    bad = "NaN" if not isinstance(default, tuple) else json.dumps([float("nan")] * len(default))
    if isinstance(default, int) or (isinstance(default, tuple) and isinstance(default[0], int)):
        bad = "-1" if not isinstance(default, tuple) else json.dumps([-1] * len(default))
        from sim.config import Range  # an int field whose range admits -1 is not refused
        cls = type(dict(_sections(root))[path.split(".")[0]])
        r = getattr(cls, "RANGES", {}).get(path.split(".")[1], Range())
        if r.contains(-1):
            pytest.skip(f"{path} admits -1")
    with pytest.raises(ConfigValueError, match=f"^{path}=.* is out of range; valid: "):
        apply_overrides(root, [f"{path}={bad}"])


def test_ranges_name_real_fields():
    from sim.config import Checked

    for root in _roots():
        for _, cfg in [("", root), *_sections(root)]:
            assert isinstance(cfg, Checked)
            names = {f.name for f in dataclasses.fields(cfg)}
            assert set(type(cfg).RANGES) <= names, type(cfg).__name__


@pytest.mark.parametrize("override, message", [
    ("camera.fovy=-5", "camera.fovy=-5.0 is out of range; valid: (0, 180) deg"),
    ("camera.width=8", "camera.width=8 is out of range; valid: [64, 4096] px"),
    ("perception.median_px=-3", "perception.median_px=-3 is out of range; valid: [0, 255] px"),
    ("perception.median_px=4",
     "perception.median_px=4 is out of range; valid: 0 (off) or an odd aperture in [3, 255] px"),
    ("scene.cube_size=-0.04", "scene.cube_size=-0.04 is out of range; valid: (0, 0.08] m"),
    ("scene.cylinder_height=0.04", "scene.cylinder_height=0.04 is out of range; valid: != "
     "scene.cube_size (0.04): depth tells a cube from a cylinder by height"),
    ("scene.area_y=[0.2,-0.2]", "scene.area_y=(0.2, -0.2) is out of range; valid: (low, high) "
     "with low < high [m]"),
    ("camera=3", "camera is a section (CameraConfig), not a value; set one of its fields, e.g. "
     "camera.height=...; its fields: ['height', 'width', 'fovy', 'look_xy', 'look_height', "
     "'overview_height', 'overview_width', 'exposure', 'white_balance', 'read_noise', "
     "'shot_noise']"),
    ('camera={"fovy": -3}', "camera.fovy=-3.0 is out of range; valid: (0, 180) deg"),
])
def test_panda_values_out_of_range_name_field_and_range(override, message):
    from sim.panda.config import PandaConfig

    with pytest.raises(InvalidParameterError) as e:
        apply_overrides(PandaConfig(), [override])
    assert str(e.value) == message


def test_direct_construction_is_checked_too():
    """dataclasses.replace and plain construction go through the same check."""
    from sim.forest.config import FlightConfig
    from sim.panda.config import CameraConfig

    with pytest.raises(InvalidParameterError, match=r"^CameraConfig.fovy=-1 is out of range"):
        CameraConfig(fovy=-1)
    with pytest.raises(InvalidParameterError, match=r"^FlightConfig.speed=0.0 is out of range"):
        dataclasses.replace(FlightConfig(), speed=0.0)


def test_profiles_and_conditions_are_valid():
    from sim.forest.config import condition
    from sim.forest.constants import CONDITIONS
    from sim.panda.config import PROFILES, PandaConfig, profile_overrides

    for name in PROFILES:
        apply_overrides(PandaConfig(), profile_overrides(name))
    for name in CONDITIONS:
        condition(name)
