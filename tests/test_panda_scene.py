"""Panda scene: kinematics from Franka's DH table, layouts, physics smoke, rendering by content."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from sim.gl import library_loads
from sim.panda import constants as C
from sim.panda.camera import project
from sim.panda.config import PandaConfig, SceneConfig
from sim.panda.episode import PandaSim
from sim.panda.kinematics import tcp_position
from sim.panda.scene import build_robot_model, build_scene, sample_layout


@pytest.fixture(scope="module")
def psim() -> PandaSim:
    return PandaSim()


def test_fk_matches_franka_ready_pose() -> None:
    # Franka's documented "ready" pose puts the TCP (0.1034 m below the flange) at
    # (0.307, 0, 0.487) m in the base frame, gripper pointing down.
    q = [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]
    th = PandaConfig().scene.table_height
    np.testing.assert_allclose(tcp_position(q), [0.3069, 0.0, 0.4869 + th], atol=5e-4)
    batch = tcp_position(np.zeros((3, 7)))
    assert batch.shape == (3, 3)
    # zero pose: arm straight up, TCP at 0.333+0.316+0.384-0.107-0.1034 with x = 0.088
    np.testing.assert_allclose(
        batch[0], [0.088, 0.0, th + 0.333 + 0.316 + 0.384 - 0.107 - 0.1034], atol=1e-6
    )


def test_joint_limits_are_frankas() -> None:
    m = build_robot_model(PandaConfig())
    lo = [m.joint(j).range[0] for j in C.ARM_JOINTS]
    hi = [m.joint(j).range[1] for j in C.ARM_JOINTS]
    np.testing.assert_allclose(lo, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(hi, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    assert m.nq == 9  # no free joints: mink.Configuration spans only the robot


@pytest.mark.parametrize("seed", range(20))
def test_layout_inside_area_and_spaced(seed: int) -> None:
    cfg = SceneConfig()
    lay = sample_layout(cfg, np.random.default_rng([seed, 0]))
    pts = np.concatenate([lay.cube_xy, lay.cylinder_xy])
    assert pts.shape == (8, 2)
    assert np.all(pts[:, 0] >= cfg.area_x[0]) and np.all(pts[:, 0] <= cfg.area_x[1])
    assert np.all(pts[:, 1] >= cfg.area_y[0]) and np.all(pts[:, 1] <= cfg.area_y[1])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(8)
    assert d.min() >= cfg.min_spacing


def test_scene_steps_without_nan() -> None:
    import mujoco

    cfg = PandaConfig()
    lay = sample_layout(cfg.scene, np.random.default_rng([0, 0]))
    m = build_scene(cfg, lay)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    z0 = d.body(C.cube_body("red")).xpos[2]
    mujoco.mj_step(m, d, nstep=200)
    assert np.all(np.isfinite(d.qpos))
    assert d.body(C.cube_body("red")).xpos[2] == pytest.approx(z0, abs=2e-3)  # rests on table


def test_red_cube_renders_red(psim: PandaSim) -> None:
    psim.reset(0)
    rgb = psim.cameras.wrist_rgb(psim.data)
    seg = psim.cameras.wrist_segmentation(psim.data)
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    red = seg == psim.model.geom(C.cube_geom("red")).id
    assert red.sum() > 300
    px = rgb[red].astype(int)
    assert np.median(px[:, 0]) > 150 and np.median(px[:, 1]) < 80 and np.median(px[:, 2]) < 80
    table = rgb[seg == psim.model.geom(C.TABLE_GEOM).id].astype(int)
    assert np.median(np.ptp(table, axis=1)) < 20  # the table is grey, not a color


def test_projection_hits_the_object(psim: PandaSim) -> None:
    lay, _ = psim.reset(3)
    seg = psim.cameras.wrist_segmentation(psim.data)
    T = psim.cameras.wrist_pose(psim.data)
    sc = psim.config.scene
    for j, color in enumerate(lay.colors):
        top = [*lay.cube_xy[j], sc.table_height + sc.cube_size]
        u, v = np.round(project(psim.cameras.K, T, top)).astype(int)
        assert seg[v, u] == psim.model.geom(C.cube_geom(color)).id


def test_depth_is_z_depth(psim: PandaSim) -> None:
    psim.reset(0)
    depth = psim.cameras.wrist_depth(psim.data)
    T = psim.cameras.wrist_pose(psim.data)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    # camera looks straight down at look_height above the table: the table's depth
    expected = T[2, 3] - psim.config.scene.table_height
    assert np.median(depth) == pytest.approx(expected, abs=0.01)


@pytest.mark.skipif(
    library_loads("osmesa"), reason="OSMesa is installed here; the error path needs it absent"
)
def test_missing_gl_backend_names_the_fix() -> None:
    env = dict(os.environ, MUJOCO_GL="osmesa")
    code = "import sim; from sim.panda.episode import PandaSim; PandaSim()"
    p = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode != 0
    assert "RenderBackendError" in p.stderr
    assert "libosmesa6" in p.stderr and "MUJOCO_GL=egl" in p.stderr


def test_scene_xml_round_trips() -> None:
    import mujoco

    from sim.panda.scene import scene_xml

    cfg = PandaConfig()
    m = mujoco.MjModel.from_xml_string(scene_xml(cfg))
    ref = build_scene(cfg)
    assert (m.nq, m.nbody, m.ngeom, m.nmocap, m.nu) == (
        ref.nq,
        ref.nbody,
        ref.ngeom,
        ref.nmocap,
        ref.nu,
    )


def test_stuck_layout_restarts_instead_of_stopping_a_job(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """Sample 1042 of job seed 11 paints itself into a corner on its first placement."""
    import sim.panda.scene as scene
    from f2f.errors import InvalidParameterError

    rng_seed = [861599532, 0]
    lay = sample_layout(SceneConfig(), np.random.default_rng(rng_seed))
    pts = np.concatenate([lay.cube_xy, lay.cylinder_xy])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts))
    assert d.min() >= SceneConfig().min_spacing
    monkeypatch.setattr(scene, "LAYOUT_RESTARTS", 0)
    with pytest.raises(InvalidParameterError, match="min_spacing"):
        sample_layout(SceneConfig(), np.random.default_rng(rng_seed))
    with pytest.raises(InvalidParameterError, match="enlarge the area"):
        sample_layout(SceneConfig(min_spacing=0.3, layout_max_tries=50),
                      np.random.default_rng(0))
