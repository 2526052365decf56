"""The naive_rgb profile: blob-centroid detection, and faults that move points, not remove them."""

from __future__ import annotations

import numpy as np
import pytest

import faults
from f2f.errors import InvalidNameError, InvalidParameterError
from sim.config import apply_overrides
from sim.panda.config import PROFILES, PandaConfig, PerceptionConfig, profile_overrides
from sim.panda.episode import PandaSim
from sim.panda.perception import detect
from sim.panda.types import Outcome


@pytest.fixture(scope="module")
def naive() -> PandaSim:
    return PandaSim(apply_overrides(PandaConfig(), profile_overrides("naive_rgb")))


def test_profile_and_config_errors_name_the_fix() -> None:
    assert profile_overrides("calibrated") == ()
    assert "perception.method=blob_centroid" in PROFILES["naive_rgb"]
    with pytest.raises(InvalidNameError, match="available profiles"):
        profile_overrides("nope")
    with pytest.raises(InvalidNameError, match="blob_centroid"):
        PerceptionConfig(method="yolo")
    with pytest.raises(InvalidParameterError, match="4 or 8"):
        PerceptionConfig(blob_connectivity=6)


def test_clean_centroids_land_on_the_objects(naive: PandaSim) -> None:
    sc = naive.config.scene
    cube_err, cyl_err = [], []
    for seed in range(20):
        lay, _ = naive.reset(seed)
        d = naive.data
        res = detect(naive.cameras.wrist_rgb(d), naive.cameras.wrist_depth(d), naive.cameras.K,
                     naive.cameras.wrist_pose(d), naive.config.perception, sc)
        for j, color in enumerate(lay.colors):
            det = res.detections[color]
            assert det is not None, (seed, color, res.reasons)
            cube_err.append(np.linalg.norm(det.cube_xyz[:2] - lay.cube_xy[j]))
            cyl_err.append(np.linalg.norm(det.cylinder_xyz[:2] - lay.cylinder_xy[j]))
    # A centroid is biased toward the side faces a camera sees at the image border: ~1 cm.
    assert np.median(cube_err) < 0.012, np.median(cube_err)
    assert np.median(cyl_err) < 0.012, np.median(cyl_err)
    assert np.max(cube_err) < 0.02


def test_heavy_blur_fails_with_a_plan(naive: PandaSim) -> None:
    """K=69 wipes the cube's saturation: the color's largest blob stands in and the round
    fails in physics, with waypoints a predictor can read, instead of having no plan."""
    blur = faults.make_transform("blur", k=69)
    outcomes = []
    for seed in range(1000, 1024):
        r = naive.run(seed, image_transform=blur)
        assert len(r.waypoints) > 0, (seed, r.info.get("reason"))
        outcomes.append(r.outcome)
    n_fail = sum(o != Outcome.SUCCESS for o in outcomes)
    assert n_fail >= 3, outcomes
    assert all(o != Outcome.PLAN_FAILURE for o in outcomes)


def test_default_profile_is_unchanged() -> None:
    cfg = PandaConfig()
    assert cfg.perception.method == "depth_band"
    assert not cfg.planner.approach_ignores_objects
