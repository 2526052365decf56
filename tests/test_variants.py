"""One rule for variants: a named profile or condition first, then ``--set``; values parsed by
the field's type; one error type per kind of mistake."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import pytest

from f2f.errors import InvalidNameError, InvalidParameterError
from sim.config import apply_overrides
from sim.forest.config import SimConfig


def test_set_is_parsed_by_the_field_type() -> None:
    cfg = apply_overrides(SimConfig(), ["planner.depth_source=true", "fault.name=true",
                                        "flight.speed=2", "fault.severity=4"])
    assert cfg.planner.depth_source == "true"  # a Literal of strings: not JSON true
    assert cfg.fault.name == "true"  # a str field keeps the string
    assert cfg.flight.speed == 2.0 and isinstance(cfg.flight.speed, float)
    assert cfg.fault.severity == 4 and isinstance(cfg.fault.severity, int)


@pytest.mark.parametrize("override, message", [
    ("flight.speed=fast", "flight.speed: expected float, got 'fast'"),
    ("fault.severity=true", "fault.severity: expected int, got True"),
    ("planner.depth_source=maybe", "planner.depth_source: 'maybe' is not one of"),
])
def test_a_value_that_does_not_parse_names_field_and_type(override: str, message: str) -> None:
    with pytest.raises(InvalidParameterError) as e:
        apply_overrides(SimConfig(), [override])
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_fly_applies_the_condition_then_set(tmp_path: Path) -> None:
    from bench.cli import main

    out = tmp_path / "glare"
    assert main(["fly", "--condition", "glare", "--set", "forest.sun_elevation=20",
                 "--set", "forest.length=20", "--set", "forest.width=12", "--distance", "2",
                 "--max-frames", "1", "--no-video", "--policy", "none", "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["forest"]["sun_elevation"] == 20.0  # glare alone flies at 12 deg
    s = json.loads((out / "summary.json").read_text())  # labels on: both rates measured
    assert s["depth_labelled"] and 0 <= s["failure_rate"] <= 1
    assert 0 <= s["trajectory_failure_rate"] <= 1 and s["recovery_rate"] == 0.0
    row = next(csv.DictReader(open(out / "frames.csv")))
    assert row["raw_failed"] in ("True", "False") and float(row["coverage"]) >= 0


def test_fly_no_labels_switches_every_label_off_and_set_still_wins(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from bench.cli import main

    caplog.set_level(logging.INFO, logger="datagen.forest")

    out = tmp_path / "nl"
    assert main(["fly", "--no-labels", "--depth", "true", "--set", "failure.band_quality=true",
                 "--set", "forest.length=20", "--set", "forest.width=12", "--distance", "2",
                 "--max-frames", "1", "--no-video", "--policy", "none", "--out", str(out)]) == 0
    f = json.loads((out / "config.json").read_text())["failure"]
    assert (f["depth_label"], f["trajectory_label"], f["band_quality"]) == (False, False, True)
    # the labels' rates are not measured, not 0
    s = json.loads((out / "summary.json").read_text())
    assert (s["failure_rate"], s["trajectory_failure_rate"], s["depth_labelled"]) == (
        None, None, False)
    assert s["recovery_rate"] is None  # no maneuver can fly without the label
    # frames.csv: the label's cells are empty (not measured), not False / nan
    row = next(csv.DictReader(open(out / "frames.csv")))
    assert (row["raw_failed"], row["coverage"], row["failed"]) == ("", "", "False")
    assert "failure rate n/a (labels off), trajectory failure rate n/a (labels off)" in (
        caplog.text)



def test_fly_refuses_a_policy_without_the_label_before_flying(tmp_path: Path) -> None:
    from bench.cli import main

    out = tmp_path / "nl"
    assert main(["fly", "--no-labels", "--policy", "random", "--distance", "2",
                 "--max-frames", "1", "--no-video", "--out", str(out)]) == 2
    assert not (out / "config.json").exists()  # refused before the flight wrote anything

def test_an_unknown_scene_is_one_error_everywhere(tmp_path: Path) -> None:
    from bench.commands import view
    from datagen.sample import make_spec

    with pytest.raises(InvalidNameError) as a:
        make_spec(scene="kitchen", preset="blur", n=1, seed=0)
    import argparse

    p = argparse.ArgumentParser()
    view.add_arguments(p)
    with pytest.raises(InvalidNameError) as b:
        view.main(p.parse_args(["--scene", "kitchen", "--out", str(tmp_path / "x.png")]))
    assert str(a.value) == str(b.value) == "unknown scene 'kitchen'; available scenes: ['panda']"
    assert isinstance(a.value, InvalidParameterError)  # a name is a parameter too
