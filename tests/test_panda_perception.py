"""Panda perception: HSV masks and 3D detections from clean depth; misses are results."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim.panda.config import PandaConfig
from sim.panda.episode import PandaSim
from sim.panda.perception import detect


@pytest.fixture(scope="module")
def psim() -> PandaSim:
    """The base values (profile calibrated): the depth-band detector these tests pin down."""
    return PandaSim(PandaConfig())


def _errors(psim: PandaSim, seed: int) -> tuple[list[float], list[float], list[float]]:
    lay, _ = psim.reset(seed)
    d = psim.data
    rgb, depth = psim.cameras.wrist_rgb(d), psim.cameras.wrist_depth(d)
    res = detect(
        rgb,
        depth,
        psim.cameras.K,
        psim.cameras.wrist_pose(d),
        psim.config.perception,
        psim.config.scene,
    )
    sc = psim.config.scene
    cube_err, cyl_err, yaw_err = [], [], []
    for j, color in enumerate(lay.colors):
        det = res.detections[color]
        assert det is not None, (seed, color, res.reasons)
        truth = np.array([*lay.cube_xy[j], sc.table_height + sc.cube_size])
        cube_err.append(float(np.linalg.norm(det.cube_xyz - truth)))
        ctruth = np.array([*lay.cylinder_xy[j], sc.table_height + sc.cylinder_height])
        cyl_err.append(float(np.linalg.norm(det.cylinder_xyz - ctruth)))
        dy = (det.cube_yaw - lay.cube_yaw[j] + np.pi / 4) % (np.pi / 2) - np.pi / 4
        yaw_err.append(abs(float(dy)))
    return cube_err, cyl_err, yaw_err


def _median_errors(psim: PandaSim, seeds: range) -> tuple[float, float, float, float]:
    """Median cube and cylinder position errors [m], cube 95th percentile [m], median yaw
    error [deg] of the clean image's detections over ``seeds``."""
    cube, cyl, yaw = [], [], []
    for seed in seeds:
        a, b, c = _errors(psim, seed)
        cube += a
        cyl += b
        yaw += c
    return (float(np.median(cube)), float(np.median(cyl)), float(np.percentile(cube, 95)),
            float(np.degrees(np.median(yaw))))


def test_clean_detection_error_median_below_2mm(psim: PandaSim) -> None:
    cube, cyl, cube95, yaw = _median_errors(psim, range(100))
    assert cube <= 0.002 and cyl <= 0.002, (cube, cyl)
    assert cube95 <= 0.005 and yaw < 2.0, (cube95, yaw)


def test_default_pipeline_clean_detection_error() -> None:
    """The default pipeline (profile paper): the contour centroid of a cube's visible faces,
    depth read there, under the camera's noise and tint. Measured on seeds 0-99: cube median
    4.5 mm (95th percentile 7.2 mm), cylinder 2.5 mm, yaw 0.0 deg; bounds with margin."""
    psim = PandaSim()  # None: the default pipeline
    assert psim.config.perception.method == "contours"
    cube, cyl, cube95, yaw = _median_errors(psim, range(0, 100, 2))
    assert cube <= 0.006 and cyl <= 0.004, (cube, cyl)
    assert cube95 <= 0.010 and yaw < 2.0, (cube95, yaw)


def test_masks_and_target_masked_image(psim: PandaSim) -> None:
    res = psim.run(0)
    assert set(res.color_masks) == {"red", "green", "blue", "yellow"}
    m = res.color_masks[res.target_color]
    assert m.dtype == bool and m.shape == (480, 640) and m.sum() > 500
    assert np.all(res.mask[~m] == 0)
    assert np.array_equal(res.mask[m], res.faulty_rgb[m])
    # masks of different colors do not overlap
    total = sum(mm.astype(int) for mm in res.color_masks.values())
    assert total.max() == 1


def test_cube_and_cylinder_told_apart_by_height(psim: PandaSim) -> None:
    lay, _ = psim.reset(5)
    res = psim.run(5)
    sc = psim.config.scene
    for color in lay.colors:
        det = res.detections[color]
        assert det is not None
        assert det.cube_xyz[2] - sc.table_height == pytest.approx(sc.cube_size, abs=0.002)
        assert det.cylinder_xyz[2] - sc.table_height == pytest.approx(sc.cylinder_height, abs=0.002)
        assert det.cylinder_area_px > det.cube_area_px  # 8 cm disc vs 4 cm square


def test_misses_are_results_not_exceptions(psim: PandaSim) -> None:
    psim.reset(0)
    d = psim.data
    depth = psim.cameras.wrist_depth(d)
    grey = np.full((480, 640, 3), 128, np.uint8)
    res = detect(
        grey,
        depth,
        psim.cameras.K,
        psim.cameras.wrist_pose(d),
        psim.config.perception,
        psim.config.scene,
    )
    assert all(v is None for v in res.detections.values())
    assert len(res.reasons) == 8


def test_blur_degrades_detection(psim: PandaSim) -> None:
    # A strong box blur (the paper's fault) washes saturation out: objects get missed,
    # and the episode reports it as an outcome.
    res = psim.run(0, image_transform=lambda rgb, rng: cv2.blur(rgb, (120, 120)))
    # cube top faces (small) vanish; the larger cylinder tops may survive as blobs
    missed = [c for c, det in res.detections.items() if det is None or det.cube_area_px == 0]
    assert missed, "a 120 px box blur should make detections fail"
    assert res.target_color in missed and res.failure


def test_short_contours_are_skipped_exactly_when_they_cannot_reach_the_area() -> None:
    """measured_contours keeps the same contours as measuring every one (salt-noise masks,
    blobs of every size, min_px at and around the isoperimetric cut)."""
    import cv2

    from sim.panda.perception import measured_contours

    rng = np.random.default_rng(0)
    for trial in range(20):
        on = (rng.random((60, 80)) < 0.08).astype(np.uint8)
        for _ in range(6):  # blobs from 1 px to ~20x20
            r, c = rng.integers(0, 60), rng.integers(0, 80)
            h, w = rng.integers(1, 20, size=2)
            on[r : r + h, c : c + w] = 1
        found, _ = cv2.findContours(on, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        for min_px in (0, 1, 5, 29, 30, 31, 100):
            naive = [i for i, c in enumerate(found)
                     if cv2.contourArea(c) >= min_px and cv2.moments(c)["m00"] > 0]
            kept = measured_contours(found, min_px)
            ids = [next(i for i, c in enumerate(found) if c is k[0]) for k in kept]
            assert ids == naive, (trial, min_px)
            assert all(a == cv2.contourArea(c) for c, a, _ in kept)
