"""Stands: low light and low texture that hold in discs of the forest, not the whole flight."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from datagen.forest_conditions import MIXTURES, draw
from f2f.errors import InvalidNameError
from sim.config import ConfigValueError
from sim.forest.camera import CameraPose, intrinsics
from sim.forest.config import CameraConfig, ForestConfig, SimConfig
from sim.forest.forest import build_forest, in_stands
from sim.forest.illumination import StandLight, apply_illumination

SMALL = ForestConfig(length=30.0, width=16.0)


def _with(kind: str, **kw: object) -> ForestConfig:
    return dataclasses.replace(SMALL, stands=kind, stand_seed=4, **kw)  # type: ignore[arg-type]


def test_stands_leave_the_trees_alone_and_cover_about_what_is_asked():
    plain = build_forest(SMALL, np.random.default_rng(0))
    flat = build_forest(_with("flat", stand_cover=0.4), np.random.default_rng(0))
    assert len(plain.stands) == 0
    assert np.array_equal(flat.trunks, plain.trunks)  # their own generator
    again = build_forest(_with("flat", stand_cover=0.4), np.random.default_rng(0))
    assert np.array_equal(flat.stands, again.stands)
    lo, hi = np.array([-4.0, -8.0]), np.array([40.0, 8.0])
    grid = lo + np.random.default_rng(1).random((20000, 2)) * (hi - lo)
    covered = in_stands(grid, flat.stands).mean()
    # 0.4 counted without overlap: 1 - exp(-0.4) = 0.33 for uniform centres, within noise
    assert 0.15 < covered < 0.45
    r = flat.stands[:, 2]
    assert r.min() >= SMALL.stand_radius[0] and r.max() <= SMALL.stand_radius[1]


def test_flat_stands_flatten_only_the_trees_inside():
    f = build_forest(_with("flat", stand_cover=0.4), np.random.default_rng(0))
    m = f.model
    flat_bark = m.material("bark_flat").id
    assert m.mat_texid[flat_bark].max() < 0 and m.mat_texid[m.material("bark").id].max() >= 0
    inside = in_stands(f.trunks[:, :2], f.stands)
    assert 0 < inside.sum() < len(inside)
    for i, is_in in enumerate(inside):
        gid = m.geom(f"tree{i}_trunk").id
        assert (m.geom_matid[gid] == flat_bark) == is_in
    # the stand's ground: no contacts, not an obstacle
    disc = m.geom("stand0_ground").id
    assert m.geom_contype[disc] == 0 and m.geom_conaffinity[disc] == 0
    assert disc not in set(f.obstacle_geoms.tolist())


def test_stand_irradiance_darkens_what_lies_in_a_stand_and_meters_the_rest():
    cam = CameraConfig(width=64, height=48)
    K = intrinsics(cam)
    # camera at the origin looking along +x (OpenCV axes: x right = -y world, y down = -z)
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    pose = CameraPose(R=R, t=np.array([0.0, 0.0, 1.5]))
    far = 100.0
    depth = np.full((48, 64), 5.0, np.float32)
    depth[:12] = far  # sky on top
    stand = np.array([[5.0, -10.0, 10.0]])  # covers the right half of the view at 5 m
    irr, gain = StandLight(stand, 0.01, edge=0.1)(depth, pose, K, far)
    assert np.all(irr[:12] == 1.0)  # the sky keeps its light
    right, left = irr[24:, 40:], irr[24:, :24]
    assert np.allclose(right, 0.01, rtol=1e-3) and np.allclose(left, 1.0)
    metered = irr[12:].mean()
    assert gain == pytest.approx(1.0 / metered) and 1.0 < gain < 1.0 / 0.01
    none, g0 = StandLight(np.zeros((0, 3)), 0.01)(depth, pose, K, far)
    assert np.all(none == 1.0) and g0 == 1.0
    allin, g1 = StandLight(np.array([[5.0, 0.0, 50.0]]), 0.01)(depth[12:], pose, K, far)
    assert g1 == pytest.approx(100.0, rel=1e-3)  # nothing lit in view: full auto gain
    # applied: the dark half is dark, the lit half as without stands
    il = SimConfig().illumination
    rgb = np.full((48, 64, 3), 120, np.uint8)
    img = apply_illumination(rgb, il, np.random.default_rng(0), irradiance=irr, auto_gain=1.0)
    ref = apply_illumination(rgb, il, np.random.default_rng(0))
    assert img[24:, 40:].mean() < 10 and abs(img[24:, :24].mean() - ref[24:, :24].mean()) < 1


def test_a_rendered_view_into_a_dark_stand_is_darker_there():
    from sim.forest.flight import ForestFlight

    base = SimConfig(forest=SMALL)
    dark = dataclasses.replace(base, forest=_with("dark", stand_cover=0.4))
    fl = ForestFlight(dark, seed=2, distance=20.0)
    plain = ForestFlight(base, seed=2, distance=20.0)
    try:
        s = fl.forest.stands
        near = s[np.argmin(np.linalg.norm(s[:, :2] - [10.0, 0.0], axis=1))]
        p = fl.clear_spot(float(near[0] - near[2] - 1.0), float(near[1]))
        for f in (fl, plain):
            f.place(p, 0.0)
        a, b = fl.observe(), plain.observe()
        uv = np.stack(np.meshgrid(np.arange(320), np.arange(240)), -1).reshape(-1, 2)
        from sim.forest.camera import backproject

        uv1 = np.column_stack([uv, np.ones(len(uv))])
        w = backproject(uv1, a.depth.ravel().astype(float), np.linalg.inv(fl.camera.K), a.pose)
        mask = in_stands(w[:, :2], s).reshape(240, 320) & (a.depth < 0.98 * fl.far)
        assert mask.mean() > 0.05
        assert a.image[mask].mean() < 0.3 * b.image[mask].mean()
    finally:
        fl.close()
        plain.close()


def test_draw_with_stands_changes_only_low_light_and_low_texture():
    fams = {"low_light", "textureless"}
    seen = set()
    for s in range(300):
        a = draw("failures", np.random.default_rng([s, 5]))
        b = draw("failures", np.random.default_rng([s, 5]), extent="stands")
        assert a.family == b.family
        if a.family in fams:
            seen.add(a.family)
            assert a.cfg.forest.stands == "none" and b.cfg.forest.stands != "none"
            assert b.params["stands"] == ("dark" if a.family == "low_light" else "flat")
            assert b.cfg.illumination == SimConfig().illumination  # the light is local now
            assert b.cfg.forest.textured
        else:
            assert a == b
    assert seen == fams
    assert "failures" in MIXTURES


def test_bad_extent_and_bad_stand_kind_are_named():
    with pytest.raises(InvalidNameError, match="extent"):
        draw("failures", np.random.default_rng(0), extent="patches")
    with pytest.raises(ConfigValueError):
        ForestConfig(stands="spots")  # type: ignore[arg-type]
    with pytest.raises(ConfigValueError):
        ForestConfig(stand_radius=(5.0, 2.0))
