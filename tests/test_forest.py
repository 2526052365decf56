"""Forest quadrotor: scene, controller, perception, failure label, planner, branching, CLI."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

import sim
from sim.forest import constants as C
from sim.forest import failure as F
from sim.forest import maneuvers as M
from sim.forest.config import ForestConfig, ManeuverConfig, SimConfig, condition
from sim.forest.forest import build_forest, poisson_disc
from sim.forest.perception import DepthEstimate
from sim.forest.planner import PrimitivePlanner, make_primitives
from sim.forest.quadrotor import Quadrotor, Reference

SMALL = ForestConfig(length=30.0, width=16.0)


@pytest.fixture(scope="module")
def forest():
    return build_forest(SMALL, np.random.default_rng(0))


@pytest.fixture(scope="module")
def flight():
    from sim.forest.flight import ForestFlight

    mc = ManeuverConfig(hover_before=0.25, duration=1.0, hover_after=0.25, probe_every=4)
    cfg = dataclasses.replace(SimConfig(forest=SMALL), maneuver=mc)
    fl = ForestFlight(cfg, seed=3, distance=20.0)
    yield fl
    fl.close()


def test_poisson_disc_spacing_and_density():
    rng = np.random.default_rng(1)
    lo, hi = np.array([0.0, 0.0]), np.array([40.0, 40.0])
    pts = poisson_disc(rng, lo, hi, 200, 1.6)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts)) * 1e9
    assert d.min() >= 1.6
    assert len(pts) == 200  # 2 trees per 16 m^2 fits at this spacing


def test_forest_builds_with_density_and_flat_twin(forest):
    area = (SMALL.length + 14.0) * SMALL.width
    assert abs(len(forest.trunks) - SMALL.density * area) < 0.1 * SMALL.density * area
    m = forest.model
    assert m.ntex >= 3 and m.camera(C.CAMERA).id >= 0 and m.nu == 4
    flat = build_forest(dataclasses.replace(SMALL, textured=False), np.random.default_rng(0))
    bark = flat.model.material("bark").id
    assert flat.model.mat_texid[bark].max() < 0  # no texture in the flat twin
    assert np.allclose(flat.trunks, forest.trunks)  # same seed, same trees


def test_camera_renders_rgb_and_depth(forest):
    from sim.forest.camera import ForestCamera
    from sim.forest.config import CameraConfig

    d = mujoco.MjData(forest.model)
    mujoco.mj_forward(forest.model, d)
    cam = ForestCamera(forest, CameraConfig())
    rgb, depth = cam.render(d)
    cam.close()
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320)
    assert np.isfinite(depth).all() and depth.min() > 0.1
    assert (depth < 20).mean() > 0.3  # trees fill the view


def test_view_cone_outside_is_conservative():
    from sim.forest.forest import ViewCone

    # camera at the origin looking along +x (OpenCV z forward = world x), 90 deg wide
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    v = ViewCone(R, np.zeros(3), tan_x=1.0, tan_y=0.5, margin=0.0)
    centres = np.array([[5.0, 0.0, 0.0],  # ahead
                        [-5.0, 0.0, 0.0],  # behind
                        [5.0, 7.0, 0.0],  # left of the 45 deg side plane by 1.41 m
                        [5.0, 7.0, 0.0],  # ... with a radius that reaches into the view
                        [5.0, 0.0, 4.0]])  # above the vertical half-angle (26.6 deg)
    out = v.outside(centres, np.array([0.5, 0.5, 1.0, 1.5, 0.5]))
    assert out.tolist() == [False, True, True, False, True]
    assert not ViewCone(R, np.zeros(3), 1.0, 0.5, margin=0.5).outside(
        centres[2:3], np.array([1.0]))[0]  # the margin keeps it


def test_view_cull_changes_no_pixel_and_draws_fewer_geoms(forest, monkeypatch):
    """Geoms out of the camera's view (and of the stereo right camera's) are not drawn; the
    colour, depth and right-camera images are the same as with the distance cull alone."""
    import sim.forest.camera as CAM
    from sim.forest import forest as FO
    from sim.forest.config import CameraConfig

    d = mujoco.MjData(forest.model)
    d.qpos[:3] = [2.0, 1.0, 1.5]
    d.qpos[3:7] = [math.cos(0.3), 0.0, 0.0, math.sin(0.3)]  # yawed 0.6 rad
    mujoco.mj_forward(forest.model, d)
    cam = CAM.ForestCamera(forest, CameraConfig(antialias=0))
    try:
        rgb, depth = cam.render(d)
        right = cam.render_right(d)
        drawn = cam.renderer.scene.ngeom
        with monkeypatch.context() as mp:  # the distance cull alone
            mp.setattr(CAM, "cull", lambda f, m, xy, view=None, xpos=None: FO.cull(f, m, xy))
            rgb0, depth0 = cam.render(d)
            right0 = cam.render_right(d)
            drawn0 = cam.renderer.scene.ngeom
    finally:
        cam.close()
    assert np.array_equal(rgb, rgb0) and np.array_equal(depth, depth0)
    assert np.array_equal(right, right0)
    assert drawn < 0.7 * drawn0  # most geoms within the cull distance are out of view


def _rms_on(ref_fn, seconds: float = 16.0) -> float:
    f = build_forest(ForestConfig(length=5.0, width=4.0, density=0.01), np.random.default_rng(0))
    m, d = f.model, mujoco.MjData(f.model)
    q = Quadrotor(m, SimConfig().controller)
    r0 = ref_fn(0.0)
    q.place(d, r0.pos, r0.yaw)
    d.qvel[:3] = r0.vel
    errs = []
    for i in range(int(seconds / m.opt.timestep)):
        ref = ref_fn(i * m.opt.timestep)
        q.step(d, ref)
        if i * m.opt.timestep > 2.0:
            errs.append(np.linalg.norm(d.qpos[:3] - ref.pos))
    return float(np.sqrt(np.mean(np.square(errs))))


def test_controller_tracks_curved_reference_at_1p5():
    V, R = 1.5, 4.0  # circle of radius 4 m at 1.5 m/s

    def circle(t: float) -> Reference:
        a = V * t / R
        return Reference(
            np.array([R * math.sin(a), R - R * math.cos(a), 1.5]),
            np.array([V * math.cos(a), V * math.sin(a), 0.0]),
            np.array([-V * V / R * math.sin(a), V * V / R * math.cos(a), 0.0]),
            a,
            V / R,
        )

    def weave(t: float) -> Reference:  # y = A sin(k x) with x = V t
        A, k = 1.5, 2 * math.pi / 8.0
        x = V * t
        vy = A * k * V * math.cos(k * x)
        return Reference(
            np.array([x, A * math.sin(k * x), 1.5]),
            np.array([V, vy, 0.0]),
            np.array([0.0, -A * k * k * V * V * math.sin(k * x), 0.0]),
            math.atan2(vy, V),
        )

    assert _rms_on(circle) <= 0.15
    assert _rms_on(weave) <= 0.15


def test_maneuver_references():
    mc = ManeuverConfig()
    T = M.total_duration(mc)
    p0 = np.array([1.0, 2.0, 1.5])
    end = M.reference("translate_left", T, p0, math.pi / 2, mc)
    assert np.allclose(end.pos, p0 + [-0.5, 0.0, 0.0])  # 5 s at 0.1 m/s, left of +y is -x
    end = M.reference("rotate_right", T, p0, 0.0, mc)
    assert math.isclose(end.yaw, -math.radians(45.0)) and np.allclose(end.pos, p0)
    mid = M.reference("rotate_left", mc.hover_before + 1.0, p0, 0.0, mc)
    assert math.isclose(mid.yaw_rate, math.radians(45.0) / 5.0)


def test_failure_label_discriminates():
    cfg = SimConfig().failure
    depth = np.full((240, 320), 5.0, np.float32)
    v, u = np.mgrid[5:240:10, 5:320:10]
    uv = np.stack([u.ravel(), v.ravel()], 1).astype(float)
    n = len(uv)
    good = DepthEstimate(uv, np.full(n, 5.1), np.zeros((n, 3)), n, 0.5)
    assert not F.label(good, depth, cfg).failed
    bad = good._replace(depth=np.full(n, 6.5))
    assert F.label(bad, depth, cfg).reason == "error"
    sparse = good._replace(uv=uv[uv[:, 0] < 40], depth=np.full(int((uv[:, 0] < 40).sum()), 5.0))
    assert F.label(sparse, depth, cfg).reason == "coverage"
    assert F.label(DepthEstimate.empty(), depth, cfg).reason == "points"
    mon = F.FailureMonitor(dataclasses.replace(cfg, hold_frames=2))
    flags = [mon(F.FailureLabel(x, 0, 0, 0, "")) for x in (True, False, False, False)]
    assert flags == [True, True, True, False]


def test_planner_avoids_a_wall_and_seeks_the_goal():
    cfg = SimConfig().planner
    assert len(make_primitives(cfg).turn) == 78
    pl = PrimitivePlanner(cfg)
    free = pl.plan(np.zeros((0, 3)), np.zeros(3), 0.0, 0.3, 1.5)
    assert abs(pl.prims.turn[free.choice] - 0.3) < 0.05
    wall = np.array([[5.0, y, 1.5] for y in np.linspace(-0.6, 0.6, 30)])
    p = pl.plan(wall, np.zeros(3), 0.0, 0.0, 1.5)
    assert p.p_collision[p.choice] < 0.1 and abs(pl.prims.turn[p.choice]) > 0.3
    straight = np.argmin(np.abs(pl.prims.turn))
    # discounted by exp(-t / tau): the inflated wall is ~4.75 m ahead
    assert p.p_collision[straight] > 0.8 * math.exp(-4.75 / (cfg.speed * cfg.tau))
    mx = PrimitivePlanner(dataclasses.replace(cfg, collision="max"))  # the first version
    assert mx.plan(wall, np.zeros(3), 0.0, 0.0, 1.5).p_collision[straight] > 0.9


def test_conditions_are_named():
    for name in C.CONDITIONS:
        assert isinstance(condition(name), SimConfig)
    with pytest.raises(sim.InvalidNameError):
        condition("foggy")


def test_perception_in_good_light(flight):
    labs = []
    for _ in range(14):
        obs = flight.step(None, record=False)
        labs.append(obs.label)
    ok = [not lab.failed for lab in labs[6:]]
    assert np.mean(ok) >= 0.6
    errs = [lab.rel_error for lab in labs[6:] if lab.n_points]
    assert np.median(errs) < 0.1


def test_branching_replays_bit_exactly(flight):
    snap = flight.snapshot()
    a = flight.run_maneuver("rotate_left")
    qa = flight.data.qpos.copy()
    flight.restore(snap)
    st = np.empty_like(snap.mj)
    mujoco.mj_getState(flight.model, flight.data, st, mujoco.mjtState.mjSTATE_INTEGRATION)
    assert np.array_equal(st, snap.mj)
    b = flight.run_maneuver("rotate_left")
    assert np.array_equal(qa, flight.data.qpos)
    assert a.labels == b.labels and a.recovered == b.recovered
    res = flight.counterfactual(snap, stop_on_recovery=False)
    assert set(res) == set(C.MANEUVERS)
    assert res["rotate_left"].labels == a.labels
    st2 = np.empty_like(snap.mj)
    mujoco.mj_getState(flight.model, flight.data, st2, mujoco.mjtState.mjSTATE_INTEGRATION)
    assert np.array_equal(st2, snap.mj)  # counterfactual leaves the state where it was


def test_fly_cli_writes_logs(tmp_path):
    from bench.commands import fly

    p = argparse.ArgumentParser()
    fly.add_arguments(p)
    args = p.parse_args(
        [
            "--seed",
            "0",
            "--distance",
            "3",
            "--out",
            str(tmp_path),
            "--max-frames",
            "12",
            "--set",
            "forest.length=20",
        ]
    )
    assert fly.main(args) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["frames"] >= 1 and "interventions" in s
    from datagen.forest import FRAME_COLUMNS

    head = (tmp_path / "frames.csv").read_text().splitlines()[0]
    assert head.split(",") == list(FRAME_COLUMNS)
    assert (tmp_path / "flight.mp4").stat().st_size > 1000


def _rate(name: str, frames: int = 40, skip: int = 16) -> float:
    from sim.forest.flight import ForestFlight

    cfg = condition(name, SimConfig(forest=SMALL))
    cfg = dataclasses.replace(cfg, planner=dataclasses.replace(cfg.planner, depth_source="true"))
    fl = ForestFlight(cfg, seed=5, distance=20.0)
    flags = [fl.step(None, record=False).label.failed for _ in range(skip + frames)][skip:]
    fl.close()
    return float(np.mean(flags))


def test_failure_rate_low_in_good_light_high_when_overexposed():
    assert _rate("good") <= 0.10
    assert _rate("gain") >= 0.60


def test_goal_on_the_centre_line_ahead():
    """The planner steers for a point flight.goal_lookahead ahead on y = 0, so a vehicle
    off the centre line is pulled back (the first goal, the route's end + 50 m, pulled a
    vehicle at the forest's edge back by ~1 deg and flights flew along the edge)."""
    from sim.forest.flight import ForestFlight

    cfg = SimConfig(forest=SMALL)
    fl = ForestFlight(cfg, seed=3, distance=20.0)
    try:
        assert fl.map_extent[1] == (-SMALL.width / 2.0, SMALL.width / 2.0)  # the fence
        fl.place(np.array([5.0, 6.0, 1.5]), 0.0)
        assert fl.plan_heading() == pytest.approx(math.atan2(-6.0, 30.0))
        fl.cfg = dataclasses.replace(cfg, flight=dataclasses.replace(cfg.flight,
                                                                     goal_lookahead=0.0))
        assert fl.plan_heading() == pytest.approx(math.atan2(-6.0, 20.0 + 50.0 - 5.0))
    finally:
        fl.close()


def test_distance_counts_only_inside_the_forest():
    """Distance between interventions counts the metres flown inside the trees' band
    (|y| <= width / 2 - edge_margin); beyond it the metres go to outside_distance."""
    from sim.forest.flight import ForestFlight

    cfg = SimConfig(forest=SMALL)
    cfg = dataclasses.replace(
        cfg, planner=dataclasses.replace(cfg.planner, depth_source="true"),
        failure=dataclasses.replace(cfg.failure, depth_label=False, band_quality=False,
                                    trajectory_label=False),
        flight=dataclasses.replace(cfg.flight, edge_margin=2.0))
    fl = ForestFlight(cfg, seed=3, distance=20.0)
    try:
        # in the outermost 2 m of the trees' band (the map, and so the fence, ends at it)
        fl.place(np.array([2.0, SMALL.width / 2.0 - 0.6, 1.5]), 0.0)
        for _ in range(40):
            fl.step(None, record=False)
        st = fl.stats
        assert st.distance == 0.0 and st.outside_distance > 0.2
        assert st.distance_flown == st.outside_distance
        out = st.outside_distance
        fl.place(np.array([2.0, 0.0, 1.5]), 0.0)
        for _ in range(40):
            fl.step(None, record=False)
        assert st.distance > 0.2 and st.outside_distance == out
        assert st.distance_flown == pytest.approx(st.distance + st.outside_distance)
        assert fl.stats.as_dict()["distance"] == st.distance
    finally:
        fl.close()
