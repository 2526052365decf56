"""The paper profile: per-seed appearance (deterministic, the clean image of a seed is one
image), the contour detector, and the grip force knob."""

from __future__ import annotations

import numpy as np
import pytest

import faults
from sim.config import apply_overrides
from sim.panda.appearance import active
from sim.panda.config import PandaConfig, profile_overrides
from sim.panda.episode import PandaSim
from sim.panda.perception import PerceptionResult, detect
from sim.panda.scene import Layout, build_scene


@pytest.fixture(scope="module")
def paper() -> PandaSim:
    return PandaSim(apply_overrides(PandaConfig(), profile_overrides("paper")))


def _clean(sim: PandaSim, seed: int) -> np.ndarray:
    return sim.begin(seed).partial.clean_rgb


def test_appearance_is_per_seed_and_deterministic(paper: PandaSim) -> None:
    assert active(paper.config) and not active(PandaConfig())
    a = _clean(paper, 3)
    b = _clean(paper, 4)
    again = _clean(paper, 3)  # after another seed changed the light and the tint
    assert np.array_equal(a, again)
    assert not np.array_equal(a, b)
    info = paper.begin(3).partial.info["appearance"]
    sc, cc = paper.config.scene, paper.config.camera
    assert sc.light_diffuse[0] <= info["light"] <= sc.light_diffuse[1]
    assert 1 / cc.exposure <= info["exposure"] <= cc.exposure
    assert np.degrees(np.arccos(-info["light_dir"][2])) <= sc.light_tilt_deg + 1e-9


def test_sensor_noise_is_there_and_small(paper: PandaSim) -> None:
    paper.reset(5)
    raw = paper.cameras.wrist_rgb(paper.data)
    img = _clean(paper, 5)
    diff = img.astype(np.float64) - raw
    d = paper.begin(5).partial.info["appearance"]
    # Remove the gains: what is left is the sensor noise (and rounding).
    resid = img.astype(np.float64) - np.clip(raw * d["exposure"]
                                             * np.asarray(d["white_balance"]), 0, 255)
    assert np.abs(diff).mean() > 0.5
    assert 0.8 < resid[raw.max(axis=2) < 200].std() < 6.0


def test_contours_find_every_object_on_clean_images(paper: PandaSim) -> None:
    cfg = paper.config
    cube_err, cyl_err, yaw_err = [], [], []
    for seed in range(8):
        lay, _ = paper.reset(seed)
        d = paper.data
        img = paper.appearance.sensor(paper.cameras.wrist_rgb(d), paper._look)
        res = detect(img, paper.cameras.wrist_depth(d), paper.cameras.K,
                     paper.cameras.wrist_pose(d), cfg.perception, cfg.scene)
        for j, color in enumerate(lay.colors):
            det = res.detections[color]
            assert det is not None and np.all(np.isfinite(det.cube_xyz)), (seed, color)
            assert np.all(np.isfinite(det.cylinder_xyz)), (seed, color, res.reasons)
            cube_err.append(np.linalg.norm(det.cube_xyz[:2] - lay.cube_xy[j]))
            cyl_err.append(np.linalg.norm(det.cylinder_xyz[:2] - lay.cylinder_xy[j]))
            e = (det.cube_yaw - lay.cube_yaw[j] + np.pi / 4) % (np.pi / 2) - np.pi / 4
            yaw_err.append(abs(np.degrees(e)))
    assert np.median(cube_err) < 0.008 and np.max(cube_err) < 0.015, np.max(cube_err)
    assert np.median(cyl_err) < 0.008, np.median(cyl_err)
    assert np.median(yaw_err) < 5.0, np.median(yaw_err)


def test_grip_force_sets_the_finger_servos() -> None:
    sim = PandaSim(apply_overrides(PandaConfig(), ("executor.grip_force=7.5",)))
    assert np.allclose(sim.model.actuator_forcerange[sim.executor.finger_act], [-7.5, 7.5])


def _detect(sim: PandaSim, seed: int, cfg: PandaConfig, k: int = 0,
            ) -> tuple[Layout, PerceptionResult]:
    lay, target = sim.reset(seed)
    d = sim.data
    img = sim.appearance.sensor(sim.cameras.wrist_rgb(d), sim._look)
    if k:
        img = faults.make_transform("blur", k=k)(img, np.random.default_rng([seed, 1]))
    res = detect(img, sim.cameras.wrist_depth(d), sim.cameras.K, sim.cameras.wrist_pose(d),
                 cfg.perception, cfg.scene)
    return lay, res


def test_retry_keeps_a_blurred_cube_at_a_lower_saturation_bound(paper: PandaSim) -> None:
    # Seed 0, K 70: the blue cube's saturation (~120 at its centre) is under s_min 140, so
    # the first pass misses it; the retry at s >= 100 finds it, centred, as a rounded blob.
    off = paper.config
    on = apply_overrides(off, ("perception.retry_s_min=100",))
    lay, res_off = _detect(paper, 0, off, k=70)
    _, res_on = _detect(paper, 0, on, k=70)
    j = lay.colors.index("blue")
    det_off, det_on = res_off.detections["blue"], res_on.detections["blue"]
    assert det_off is not None and not np.all(np.isfinite(det_off.cube_xyz))
    assert det_on is not None and np.all(np.isfinite(det_on.cube_xyz))
    assert np.linalg.norm(det_on.cube_xyz[:2] - lay.cube_xy[j]) < 0.008
    assert np.allclose(det_on.cylinder_xyz, det_off.cylinder_xyz)  # the kept role is kept
    assert "low confidence" in res_on.reasons["blue_cube"]
    # The retry's blob joins the color's mask (the masked image shows what was used).
    assert res_on.color_masks["blue"].sum() > res_off.color_masks["blue"].sum()
    assert np.all(res_on.color_masks["blue"] >= res_off.color_masks["blue"])


def test_retry_changes_nothing_when_every_role_is_found(paper: PandaSim) -> None:
    on = apply_overrides(paper.config, ("perception.retry_s_min=100",))
    for seed in range(3):
        _, a = _detect(paper, seed, paper.config)
        _, b = _detect(paper, seed, on)
        for color, det in a.detections.items():
            other = b.detections[color]
            assert det is not None and other is not None
            assert np.array_equal(det.cube_xyz, other.cube_xyz), (seed, color)
            assert np.array_equal(det.cylinder_xyz, other.cylinder_xyz), (seed, color)
            assert np.array_equal(a.color_masks[color], b.color_masks[color])


def _yellow_and_table(sim: PandaSim, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Rendered (before the sensor) median RGB of the yellow cube's top face and the table."""
    import cv2

    from sim.panda.camera import project

    lay, _ = sim.reset(seed)
    d = sim.data
    raw = sim.cameras.wrist_rgb(d).astype(np.float64)
    j = lay.colors.index("yellow")
    top = np.array([*lay.cube_xy[j], sim.config.scene.table_height + sim.config.scene.cube_size])
    u, v = np.rint(project(sim.cameras.K, sim.cameras.wrist_pose(d), top)).astype(int)
    face = np.median(raw[v - 3:v + 4, u - 3:u + 4].reshape(-1, 3), axis=0)
    low_sat = cv2.cvtColor(raw.astype(np.uint8), cv2.COLOR_RGB2HSV)[..., 1] < 50
    return face, np.median(raw[low_sat], axis=0)


def test_light_scale_is_an_exposure_below_the_clip(paper: PandaSim) -> None:
    """At scene.light_scale 0.55 (the variant of docs/dataset.md, "Light below the clip")
    nothing clamps: the yellow face and the textured table scale together with the light
    (halving it halves both), and the face's R and G stay below 255; at 1.0 (the paper
    profile: the light sum 1.25-1.5) R and G clip and the table, clamped before its
    texture, does not follow the light."""
    assert paper.config.scene.light_scale == 1.0
    scale = 0.55
    low = PandaSim(apply_overrides(paper.config, (f"scene.light_scale={scale}",)))
    half = PandaSim(apply_overrides(paper.config, (f"scene.light_scale={scale / 2}",)))
    full = paper
    plain = build_scene(PandaConfig()).vis.headlight
    assert np.allclose(full.model.vis.headlight.ambient, plain.ambient)
    assert np.allclose(low.model.vis.headlight.diffuse, plain.diffuse * scale)
    for seed in (0, 1, 2):
        face, table = _yellow_and_table(low, seed)
        face_h, table_h = _yellow_and_table(half, seed)
        face_f, table_f = _yellow_and_table(full, seed)
        assert face[0] < 250 and face[1] < 250, face
        assert np.allclose(face[:2] / face_h[:2], 2.0, rtol=0.04), (face, face_h)
        assert np.allclose(table / table_h, 2.0, rtol=0.06), (table, table_h)
        assert face_f[0] >= 254 and face_f[1] >= 254, face_f
        assert table_f[0] / table[0] < 0.9 / scale, (table_f, table)  # clamped: not 1 / scale


def test_paper_unclipped_is_paper_with_the_evaluated_overrides(paper: PandaSim) -> None:
    """The named variant resolves to the config the evaluation ran with (`--profile paper
    --set scene.light_scale=0.55 --set perception.s_min=135`)."""
    named = apply_overrides(PandaConfig(), profile_overrides("paper_unclipped"))
    assert named == apply_overrides(paper.config, ("scene.light_scale=0.55",
                                                   "perception.s_min=135"))
    assert named.scene.light_scale == 0.55 and named.perception.s_min == 135
