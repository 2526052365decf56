"""f2f regress: every check fires on a real injected regression and stays quiet on reruns.

Injected regressions (each a change a user makes, run through the real simulators):
a perception setting that moves the grasp points (``--set panda.perception.s_min=150``),
a fault plugin (an ``f2f.faults`` entry point) made stronger, a predictor made worse, and a
slower detector. The unchanged tree is rerun 20 times on a tiny suite.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
from plugin_dist import smear_dist

from bench.regress import compare, load_suite, run_suite
from bench.regress import stats as S
from bench.regress.junit import write_junit
from bench.regress.suite import parse, split_overrides
from f2f.errors import InvalidNameError, InvalidParameterError

TESTS = Path(__file__).resolve().parent
PREDICTOR = "regress_predictors:pick_place"

# Two naive_rgb blur cases: at K=62 the rounds succeed (a perception change can break them),
# at K=68 about half collide (a predictor has something to predict). A tiny forest flight.
SUITE = """
name = "test"
[defaults.panda]
profile = "naive_rgb"
n = 12
seed = 1000
[[case]]
name = "blur62"
scene = "panda"
fault = "blur"
params = { k = 62 }
[[case]]
name = "blur68"
scene = "panda"
fault = "blur"
params = { k = 68 }
[[case]]
name = "forest"
scene = "forest"
seeds = [3]
frames = 6
skip = 2
overrides = ["planner.depth_source=true", "forest.length=20"]
"""

TINY = """
name = "tiny"
[[case]]
name = "noise"
scene = "panda"
fault = "gaussian_noise"
params = { sigma = 2.4, mode = "uint8_wrap" }
seeds = [1000, 1001]
[[case]]
name = "forest"
scene = "forest"
seeds = [3]
frames = 3
skip = 1
overrides = ["planner.depth_source=true", "forest.length=20"]
"""


def _suite(tmp: Path, text: str, name: str = "suite.toml") -> Path:
    p = tmp / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def suite_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _suite(tmp_path_factory.mktemp("regress"), SUITE)


@pytest.fixture(scope="module")
def baseline(suite_file: Path) -> dict[str, Any]:
    return run_suite(load_suite(str(suite_file)), predictor=PREDICTOR, progress=False)


def _only(path: Path, *names: str) -> Any:
    suite = load_suite(str(path))
    return dataclasses.replace(suite, cases=tuple(suite.case(n) for n in names))


def _fails(report: Any) -> set[tuple[str, str]]:
    return {(f.check, f.case) for f in report.findings if f.status == "fail"}


def test_baseline_records_rates_hashes_scores_and_timings(baseline: dict[str, Any]) -> None:
    c = baseline["cases"]["blur68"]
    assert c["n"] == 12 and 0 < c["k"] < 12 and sum(c["counts"].values()) == 12
    assert c["ci"][0] < c["rate"] < c["ci"][1]
    assert len(c["hash"]["images"]) == 16 and len({r["img"] for r in c["records"]}) == 12
    assert all(0.0 <= r["score"] <= 1.0 for r in c["records"])
    assert c["timing"]["ratio"] > 0 and c["predictor"]["ratio"] > 0
    assert baseline["predictor_summary"]["f1"] > 0.8  # the rule predicts these collisions
    f = baseline["cases"]["forest"]
    assert f["n"] == 4 and len(f["records"][0]["failed_frames"]) == 4
    assert baseline["env"]["gl"]["renderer"] and len(baseline["env_key"]) == 16


def test_perception_change_moving_grasp_points_fails_hash_and_rate(
        suite_file: Path, baseline: dict[str, Any]) -> None:
    run = run_suite(_only(suite_file, "blur62", "forest"), ("panda.perception.s_min=150",),
                    predictor=PREDICTOR, progress=False)
    rep = compare(run, baseline)
    assert rep.exit_code == 1
    assert {("hash", "blur62"), ("rate", "blur62")} <= _fails(rep)
    text = rep.text()
    assert "grasp point moved on" in text and "success -> collision" in text
    assert "overrides: [] -> ['panda.perception.s_min=150']" in text
    assert ("hash", "forest") not in _fails(rep)  # the forest was not touched
    # A user who changes perception on purpose fails only on a worse failure rate:
    rep = compare(run, baseline, warn=frozenset({"hash"}))
    assert _fails(rep) and all(check != "hash" for check, _ in _fails(rep))


def test_predictor_made_worse_fails_predictor_check_only(
        suite_file: Path, baseline: dict[str, Any]) -> None:
    run = run_suite(_only(suite_file, "blur62", "blur68"),
                    predictor="regress_predictors:pick_place_worse", progress=False)
    rep = compare(run, baseline)
    assert ("predictor", "predictor.f1") in _fails(rep)
    assert not any(check in ("hash", "rate") for check, _ in _fails(rep))
    assert "the change is the predictor's alone" in rep.text()


def test_slower_detector_fails_timing_only(suite_file: Path, baseline: dict[str, Any],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import sim.panda.episode as episode

    detect = episode.detect

    def slow_detect(*a: Any, **k: Any) -> Any:  # the same detector, with 0.25 s more work
        end = time.process_time() + 0.25
        while time.process_time() < end:
            pass
        return detect(*a, **k)

    monkeypatch.setattr(episode, "detect", slow_detect)
    run = run_suite(_only(suite_file, "blur62"), progress=False)
    rep = compare(run, baseline)
    assert ("timing", "blur62") in _fails(rep)
    assert not any(check in ("hash", "rate") for check, _ in _fails(rep))
    assert "slower than +50%" in rep.text()


def test_unchanged_tree_is_quiet_on_20_reruns(tmp_path: Path) -> None:
    """No hash, rate or predictor alarm on an unchanged tree. Timing is a warning here, not
    asserted: on a shared machine CPU time per frame moves by more than the tolerance (seen:
    +63 % beside another test run), and speed is measured in benchmarks, not in timed tests
    (the timing check's false-alarm rate is measured by `f2f bench regress`, docs/regress.md;
    test_slower_detector_fails_timing_only above checks that the check fires)."""
    suite = load_suite(str(_suite(tmp_path, TINY)))
    base = run_suite(suite, predictor=PREDICTOR, progress=False)
    for _ in range(20):
        rep = compare(run_suite(suite, predictor=PREDICTOR, progress=False), base,
                      warn=frozenset({"timing"}))
        alarms = [f for f in rep.findings if f.status in ("fail", "warn") and f.check != "timing"]
        assert rep.exit_code == 0 and not alarms, rep.text()


def _cli(args: list[str], pythonpath: list[Path]) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(str(p) for p in pythonpath))
    return subprocess.run([sys.executable, "-m", "bench.cli", "regress", *args],
                          capture_output=True, text=True, env=env, timeout=600, check=False)


SMEAR_SUITE = """
name = "plugin"
[[case]]
name = "smear"
scene = "panda"
profile = "naive_rgb"
fault = "test_smear"
params = { k = 40 }
seeds = [1000, 1001, 1002, 1003, 1004, 1005, 1006, 1007, 1008, 1009, 1010, 1011]
"""


def test_entry_point_fault_made_stronger_fails_and_junit_parses(tmp_path: Path) -> None:
    suite = str(_suite(tmp_path, SMEAR_SUITE))
    base, out, junit = tmp_path / "base.json", tmp_path / "run.json", tmp_path / "report.xml"
    v1, v2 = smear_dist(tmp_path / "v1", 1.0), smear_dist(tmp_path / "v2", 1.75)
    r = _cli(["bless", "--suite", suite, "--out", str(base), "--no-progress"], [v1])
    assert r.returncode == 0, r.stderr
    same = _cli(["run", "--suite", suite, "--baseline", str(base), "--no-progress",
                 "--workers", "2"], [v1])
    assert same.returncode == 0, same.stdout + same.stderr  # other processes: same bytes
    r = _cli(["run", "--suite", suite, "--baseline", str(base), "--out", str(out),
              "--junit", str(junit), "--no-progress"], [v2])
    assert r.returncode == 1, r.stdout + r.stderr
    assert "FAIL  rate" in r.stdout and "FAIL  hash" in r.stdout
    assert "images changed on seeds" in r.stdout  # the fault changed what detection saw
    doc = json.loads(out.read_text())
    assert doc["cases"]["smear"]["k"] > json.loads(base.read_text())["cases"]["smear"]["k"]
    # JUnit: testsuites > testsuite > testcase > failure | skipped, counts consistent
    root = ET.parse(junit).getroot()
    assert root.tag == "testsuites"
    (ts,) = root.findall("testsuite")
    cases = ts.findall("testcase")
    failed = [c for c in cases if c.find("failure") is not None]
    assert int(ts.get("tests", -1)) == len(cases) and int(ts.get("failures", -1)) == len(failed)
    assert int(ts.get("errors", -1)) == 0 and ts.get("timestamp") and ts.get("time")
    assert {(c.get("classname"), c.get("name")) for c in failed} >= {
        ("regress.smear", "rate"), ("regress.smear", "hash")}
    for c in failed:
        f = c.find("failure")
        assert f is not None and f.get("message") and f.get("type") and f.text
    # bless over the old baseline explains what changed
    r = _cli(["bless", "--from", str(out), "--out", str(base)], [v2])
    assert r.returncode == 0 and "changes since the old baseline" in r.stdout
    assert "success -> collision" in r.stdout or "success -> " in r.stdout
    assert json.loads(base.read_text())["blessed_over"]["changes"]


def test_other_renderer_compares_images_within_tolerance(baseline: dict[str, Any]) -> None:
    run = copy.deepcopy(baseline)
    run["env"]["gl"]["renderer"] = "NVIDIA H100/PCIe/SSE2"
    run["env_key"] = "0" * 16
    run["timing_key"] = "NVIDIA H100/PCIe/SSE2 | x86_64"
    cases = run["cases"]["blur68"]
    cases["records"][0]["img"] = "f" * 16  # a renderer changes bytes...
    cases["records"][0]["lab"] = "e" * 16
    rep = compare(run, baseline)
    assert rep.exit_code == 0, rep.text()
    assert "environment differs from the baseline (GL renderer" in rep.text()
    assert {f.check for f in rep.findings if f.case == "blur68"} >= {"images", "rate", "hash"}
    assert any(f.check == "hash" and f.status == "warn" for f in rep.findings)
    assert not any(f.check == "timing" for f in rep.findings)  # ratios need the same renderer
    key = cases["records"][0]["thumb"]
    run["thumbs"][key] = run["thumbs"][key][::-1]  # ...and a broken one changes the picture
    assert ("images", "blur68") in _fails(compare(run, baseline))


def test_junit_without_baseline_and_bad_inputs(tmp_path: Path, baseline: dict[str, Any]) -> None:
    path = write_junit(tmp_path / "r.xml", baseline, None)
    ts = ET.parse(path).getroot().find("testsuite")
    assert ts is not None and int(ts.get("tests", 0)) == 3 and ts.get("failures") == "0"
    with pytest.raises(InvalidParameterError, match="prefix the scene"):
        split_overrides(["perception.s_min=150"])
    bad = {"case": [{"name": "a", "scene": "panda", "n": 2, "colour": 1}]}
    with pytest.raises(InvalidParameterError, match="unknown key"):
        parse(bad)
    with pytest.raises(InvalidNameError, match="unknown fault"):
        parse({"case": [{"name": "a", "scene": "panda", "n": 2, "fault": "nope"}]})
    with pytest.raises(InvalidParameterError, match="seeds repeat"):
        parse({"case": [{"name": "a", "scene": "panda", "seeds": [1, 1]}]})
    with pytest.raises(InvalidNameError, match="shipped suites"):
        load_suite("no_such_suite")
    r = _cli(["run", "--suite", "no_such_suite"], [TESTS])
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "shipped suites" in r.stderr
    r = _cli(["run", "--suite", str(_suite(tmp_path, TINY)), "--predictor",
              "regress_predictors:nope"], [TESTS])
    assert r.returncode == 2 and "has no 'nope'" in r.stderr
    for args, what in ((["run", "--out", str(tmp_path / "r.txt")], "--out"),
                       (["run", "--junit", str(tmp_path)], "--junit"),
                       (["run", "--workers", "0"], "--workers"),
                       (["bless", "--out", str(tmp_path)], "--out")):
        r = _cli(args, [TESTS])  # refused before anything runs
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and what in r.stderr, r.stderr


def test_shipped_default_suite_loads() -> None:
    s = load_suite("default")
    assert {c.scene for c in s.cases} == {"panda", "forest"}
    assert {c.fault for c in s.cases} >= {"none", "blur", "gaussian_noise"}


def test_exact_tests_hold_their_level() -> None:
    assert S.paired_p(0, 0) == 1.0 and abs(S.paired_p(8, 0) - 0.5 ** 8) < 1e-12
    assert S.unpaired_p(5, 20, 5, 20) > 0.5 > S.unpaired_p(2, 40, 20, 40)
    for n, alpha in ((12, 0.005), (48, 0.00125)):
        assert 0 < S.paired_size(n, alpha) <= alpha
        assert 0 < S.unpaired_size(n, n, alpha) <= alpha
    lo, hi = S.wilson(12, 48)
    assert abs(lo - 0.1492) < 1e-3 and abs(hi - 0.3881) < 1e-3
    assert S.effective_n(100, 0.5) == pytest.approx(100 / 3)


def test_checkpoint_predictor_scores_through_the_training_pipeline(tmp_path: Path) -> None:
    import torch

    from bench.regress.predictor import load as load_predictor
    from learn.checkpoint import save_checkpoint
    from learn.errors import CheckpointError
    from learn.models.registry import build_model

    torch.manual_seed(0)
    data = {"data": {"height": 60, "width": 80}}
    save_checkpoint(tmp_path / "mfp", build_model("mfp", {"height": 60, "width": 80}), "mfp",
                    data, "none")
    suite = load_suite(str(_suite(tmp_path, TINY)))
    suite = dataclasses.replace(suite, cases=(suite.case("noise"),))
    doc = run_suite(suite, predictor=str(tmp_path / "mfp"), progress=False)
    scores = [r["score"] for r in doc["cases"]["noise"]["records"]]
    assert len(scores) == 2 and all(0.0 < s < 1.0 for s in scores)
    again = run_suite(suite, predictor=str(tmp_path / "mfp"), progress=False)
    assert [r["score"] for r in again["cases"]["noise"]["records"]] == scores
    save_checkpoint(tmp_path / "aead", build_model("aead", {"height": 64, "width": 80}), "aead",
                    data, "none")
    with pytest.raises(CheckpointError, match="not a failure predictor"):
        load_predictor(str(tmp_path / "aead"))
