"""Panda episode: clean reliability, determinism, the hooks, and reachability of every label."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from sim.panda.config import PandaConfig
from sim.panda.episode import PandaSim, detections_equal, offset_detection, run_episode
from sim.panda.planning import grasp_yaw
from sim.panda.types import Outcome


@pytest.fixture(scope="module")
def psim() -> PandaSim:
    return PandaSim()


def _digest(res) -> dict[str, str]:  # type: ignore[no-untyped-def]
    h = {
        k: hashlib.sha256(np.ascontiguousarray(getattr(res, k)).tobytes()).hexdigest()
        for k in ("clean_rgb", "faulty_rgb", "depth", "mask", "waypoints")
    }
    h["outcome"] = res.outcome.value
    return h


def _noise(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return np.clip(rgb + rng.normal(0, 8, rgb.shape), 0, 255).astype(np.uint8)


@pytest.mark.slow
def test_clean_success_rate_200_seeds(psim: PandaSim) -> None:
    outcomes = Counter(psim.run(seed).outcome for seed in range(200))
    assert outcomes[Outcome.SUCCESS] >= 196, outcomes


def test_result_contract(psim: PandaSim) -> None:
    r = psim.run(1)
    assert r.outcome is Outcome.SUCCESS
    assert r.clean_rgb.shape == (480, 640, 3) and r.clean_rgb.dtype == np.uint8
    assert np.array_equal(r.clean_rgb, r.faulty_rgb)
    assert r.depth.shape == (480, 640)
    assert r.ik_targets.shape == (5, 7) and np.all(np.isfinite(r.ik_targets))
    n = len(r.waypoints)
    assert r.waypoints.shape == (n, 7) and r.waypoint_times.shape == (n,) and n > 20
    assert np.all(np.diff(r.waypoint_times) >= 0) and r.waypoint_times[0] == 0
    assert set(np.unique(r.gripper_commands)) == {0, 1}
    assert np.allclose(r.waypoints[0], r.look_qpos)
    assert np.all(np.isfinite(r.pick_px)) and np.all(np.isfinite(r.place_px))
    assert r.measurements is not None and r.measurements.lift_height > 0.05
    assert r.measurements.max_corner_radius <= PandaConfig().scene.cylinder_radius
    json.dumps(r.info)  # JSON-able diagnostics


def test_same_seed_same_bytes_in_process(psim: PandaSim) -> None:
    a = _digest(psim.run(7, image_transform=_noise))
    psim.run(8)  # whatever runs in between must not matter
    psim.run(3, image_transform=_noise)
    b = _digest(psim.run(7, image_transform=_noise))
    assert a == b


def test_same_seed_same_bytes_across_processes(psim: PandaSim) -> None:
    code = (
        "import json, sys, numpy as np\n"
        "sys.path.insert(0, 'tests')\n"
        "from test_panda_episode import _digest, _noise\n"
        "from sim.panda.episode import run_episode\n"
        "print(json.dumps(_digest(run_episode(None, 7, _noise))))\n"
    )
    p = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=180
    )
    assert p.returncode == 0, p.stderr[-2000:]
    other = json.loads(p.stdout.strip().splitlines()[-1])
    assert other == _digest(psim.run(7, image_transform=_noise))


def test_image_transform_gets_the_seed_stream(psim: PandaSim) -> None:
    seen: list[float] = []

    def tf(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        seen.append(float(rng.random()))
        return rgb

    psim.run(11, image_transform=tf)
    assert seen == [float(np.random.default_rng([11, 1]).random())]


def test_equal_detections_give_equal_outcome(psim: PandaSim) -> None:
    # An image change that leaves the detections unchanged changes nothing downstream.
    def speck(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        out = rgb.copy()
        out[0, 0] = 255 - out[0, 0]
        return out

    a, b = psim.run(4), psim.run(4, image_transform=speck)
    assert not np.array_equal(a.faulty_rgb, b.faulty_rgb)
    assert detections_equal(a.detections, b.detections)
    assert a.outcome == b.outcome and np.array_equal(a.waypoints, b.waypoints)
    assert a.measurements == b.measurements


def test_bad_image_transform_is_rejected(psim: PandaSim) -> None:
    from f2f.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="uint8"):
        psim.run(0, image_transform=lambda rgb, rng: rgb.astype(np.float32))


def _shift_cube(d: tuple[float, float, float]):  # type: ignore[no-untyped-def]
    return lambda dets, t: {**dets, t: offset_detection(dets[t], cube=d)}


def _shift_cylinder(d: tuple[float, float, float]):  # type: ignore[no-untyped-def]
    return lambda dets, t: {**dets, t: offset_detection(dets[t], cylinder=d)}


def _beside_cube(dist: float):  # type: ignore[no-untyped-def]
    # offset across the finger-closing axis: fingers come down beside the cube
    def f(dets, t):  # type: ignore[no-untyped-def]
        a = grasp_yaw(dets[t].cube_yaw)
        return {
            **dets,
            t: offset_detection(dets[t], cube=(-np.sin(a) * dist, np.cos(a) * dist, 0.0)),
        }

    return f


@pytest.mark.parametrize(
    ("name", "transform", "expected"),
    [
        ("grasp 4.5 cm beside the cube", _beside_cube(0.045), Outcome.GRASP_FAILURE),
        ("target cube not detected", lambda dets, t: {**dets, t: None}, Outcome.GRASP_FAILURE),
        (
            # the cube (4 cm) then overhangs the 5 cm radius top circle, its center still on it
            "cylinder detected 3.5 cm off",
            _shift_cylinder((0.035, 0.0, 0.0)),
            Outcome.INACCURATE_PLACE,
        ),
        ("cylinder detected 8 cm off", _shift_cylinder((0.08, 0.0, 0.0)), Outcome.PLACE_FAILURE),
        ("grasp 3 cm too low", _shift_cube((0.0, 0.0, -0.03)), Outcome.COLLISION),
        ("cube detected out of reach", _shift_cube((1.5, 0.0, 0.0)), Outcome.PLAN_FAILURE),
    ],
)
def test_each_label_reachable_by_detection_perturbation(
    psim: PandaSim, name, transform, expected
) -> None:  # type: ignore[no-untyped-def]
    for seed in (0, 2):
        res = psim.run(seed, detection_transform=transform)
        assert res.outcome is expected, (
            name,
            seed,
            res.outcome,
            res.info.get("reason"),
            res.measurements,
        )
    if expected is Outcome.COLLISION:
        assert res.measurements is not None
        assert any("table" in p for p in res.measurements.contact_pairs)


def test_plan_failure_when_the_planner_budget_is_exhausted() -> None:
    cfg = PandaConfig()
    cfg = replace(cfg, planner=replace(cfg.planner, max_validity_checks=1))
    res = run_episode(cfg, 0)
    assert res.outcome is Outcome.PLAN_FAILURE
    assert str(res.info["reason"]).startswith("no_path")
    assert res.measurements is None and len(res.waypoints) == 0
