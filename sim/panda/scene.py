"""Scene construction: the static MJCF in ``assets/panda`` plus per-seed objects via MjSpec.

Two compiled models come from here:

* the **scene model** (:func:`build_scene`): robot, table, cameras, one free-jointed cube
  and one static (mocap) cylinder per color. Cylinders are mocap bodies so a layout can be
  applied to a compiled model by state alone (moving a static world geom after compile
  breaks MuJoCo's collision tree); :class:`~sim.panda.episode.PandaSim` compiles once and
  calls :func:`apply_layout` per seed. ``build_scene(cfg, layout)`` compiles a model with a
  given layout baked in (used by tools that want one self-contained model).
* the **robot model** (:func:`build_robot_model`): robot, table and floor, with no free
  joints (``mink.Configuration`` spans the whole qpos), plus mocap obstacle *proxies*
  (inflated boxes and cylinders placed at *detected* positions) and a held-cube geom on the
  hand that is switched on while transporting. IK, FK and planning use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim._mujoco import mujoco
from sim.errors import InvalidParameterError
from sim.panda import constants as C
from sim.panda.config import PandaConfig, SceneConfig

# Contact bits (see assets/panda/panda.xml): robot geoms contype=2 conaffinity=1,
# world/object geoms contype=1 conaffinity=3.
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
# Planning proxies touch only robot geoms (and the held cube), never the table or each other.
PROXY_CONTYPE, PROXY_CONAFFINITY = 0, 2
# executor.pad_contact="tip": the round's target cube takes contype 4 / conaffinity 1, which
# the box pads (2 / 1) do not touch; the fingertip spheres and every other robot geom get
# conaffinity 1 | 4 and do (set_grasp_target). Every other pair is as above.
TARGET_CONTYPE, TARGET_CONAFFINITY = 4, 1
TIP_CONTYPE, TIP_CONAFFINITY = 2, 1 | 4
# Fingertip spheres, one per finger pad (executor.pad_contact="tip"), level with the TCP.
TIP_GEOMS: tuple[str, ...] = ("left_finger_tip", "right_finger_tip")
_TIP_Z = 0.045  # [m] TCP height in the finger frame (hand 0.1034 - finger origin 0.0584)


@dataclass(frozen=True)
class Layout:
    """Object placement of one seed (world frame, meters / radians)."""

    colors: tuple[str, ...]  # order of the rows below
    cube_xy: np.ndarray  # (n_colors, 2) cube centers
    cube_yaw: np.ndarray  # (n_colors,) cube yaw about world z [rad]
    cylinder_xy: np.ndarray  # (n_colors, 2) cylinder axes


def color_rgb(cfg: SceneConfig) -> dict[str, tuple[float, float, float]]:
    return dict(cfg.rgb)


LAYOUT_RESTARTS = 20  # fresh placements tried after the first one gets stuck


def sample_layout(cfg: SceneConfig, rng: np.random.Generator) -> Layout:
    """Random layout: 2 objects per color, uniform in the area, min center spacing.

    Cube and cylinder centers: =U(area_x) x U(area_y), rejected while closer than
    ``min_spacing`` to any object already placed. Cube yaw: =U(-pi/4, pi/4). Sequential
    placement can paint itself into a corner (no room left for the last objects): after
    ``layout_max_tries`` draws the placement restarts from scratch on the same stream, up
    to ``LAYOUT_RESTARTS`` times, so a seed that places at once keeps its layout.
    """
    colors = tuple(name for name, _ in cfg.rgb)
    n = 2 * len(colors)
    lo = np.array([cfg.area_x[0], cfg.area_y[0]])
    hi = np.array([cfg.area_x[1], cfg.area_y[1]])
    pts: list[np.ndarray] = []
    tries = 0
    restarts = 0
    while len(pts) < n:
        tries += 1
        if tries > cfg.layout_max_tries and restarts < LAYOUT_RESTARTS:
            pts, tries, restarts = [], 1, restarts + 1
        elif tries > cfg.layout_max_tries:
            raise InvalidParameterError(
                f"Could not place {n} objects {cfg.min_spacing} m apart in area x={cfg.area_x},"
                f" y={cfg.area_y} in {LAYOUT_RESTARTS + 1} attempts of {cfg.layout_max_tries}"
                " draws; enlarge the area or reduce scene.min_spacing."
            )
        p = rng.uniform(lo, hi)
        if all(np.linalg.norm(p - q) >= cfg.min_spacing for q in pts):
            pts.append(p)
    arr = np.array(pts)
    yaw = rng.uniform(-np.pi / 4, np.pi / 4, size=len(colors))
    return Layout(
        colors=colors, cube_xy=arr[0::2].copy(), cube_yaw=yaw, cylinder_xy=arr[1::2].copy()
    )


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _load_spec(cfg: PandaConfig) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(C.PANDA_XML))
    cc = cfg.camera
    spec.camera(C.WRIST_CAMERA).fovy = cc.fovy
    spec.visual.global_.offwidth = max(cc.width, cc.overview_width)  # offscreen buffer [px]
    spec.visual.global_.offheight = max(cc.height, cc.overview_height)
    th = cfg.scene.table_height
    spec.body(C.ROBOT_ROOT_BODY).pos = [0.0, 0.0, th]
    spec.geom(C.TABLE_GEOM).pos = [0.0, 0.0, th]
    body = spec.geom(C.TABLE_BODY_GEOM)
    body.size = [body.size[0], body.size[1], th / 2 - 0.0005]
    body.pos = [0.0, 0.0, th / 2 - 0.0005]
    from sim.panda.appearance import texture_spec

    texture_spec(spec, cfg.scene)
    return spec


def build_scene(cfg: PandaConfig, layout: Layout | None = None) -> mujoco.MjModel:
    """Compile the scene model; objects at ``layout`` or parked in a row when None."""
    return scene_spec(cfg, layout).compile()


def scene_xml(cfg: PandaConfig, layout: Layout | None = None) -> str:
    """The whole scene (static MJCF plus the objects of ``cfg``) as one MJCF string."""
    spec = scene_spec(cfg, layout)
    spec.compile()
    return str(spec.to_xml())


def scene_spec(cfg: PandaConfig, layout: Layout | None = None) -> mujoco.MjSpec:
    """The scene's MjSpec (see :func:`build_scene`)."""
    sc = cfg.scene
    if abs(sc.cylinder_height - sc.cube_size) < 0.005:
        raise InvalidParameterError(
            "scene.cylinder_height must differ from scene.cube_size by >= 5 mm: perception tells "
            "a cube from its same-colored cylinder by height."
        )
    spec = _load_spec(cfg)
    if cfg.executor.pad_contact == "tip":
        _add_fingertips(spec, cfg)
    half = sc.cube_size / 2
    th = sc.table_height
    for i, (color, rgb) in enumerate(sc.rgb):
        if layout is None:
            cube_xy, yaw, cyl_xy = (
                np.array([0.4, -0.2 + 0.12 * i]),
                0.0,
                np.array([0.6, -0.2 + 0.12 * i]),
            )
        else:
            j = layout.colors.index(color)
            cube_xy, yaw, cyl_xy = (
                layout.cube_xy[j],
                float(layout.cube_yaw[j]),
                layout.cylinder_xy[j],
            )
        rgba = [*rgb, 1.0]
        cube = spec.worldbody.add_body(
            name=C.cube_body(color), pos=[cube_xy[0], cube_xy[1], th + half], quat=_yaw_quat(yaw)
        )
        cube.add_freejoint(name=C.cube_joint(color))
        cube.add_geom(
            name=C.cube_geom(color),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half] * 3,
            rgba=rgba,
            density=sc.cube_density,
            friction=[sc.cube_friction, 0.005, 0.0001],
            condim=3,  # the finger pads' condim 4 (torsional) applies to grasp contacts
            contype=WORLD_CONTYPE,
            conaffinity=WORLD_CONAFFINITY,
        )
        cyl = spec.worldbody.add_body(
            name=C.cylinder_body(color),
            mocap=True,
            pos=[cyl_xy[0], cyl_xy[1], th + sc.cylinder_height / 2],
        )
        cyl.add_geom(
            name=C.cylinder_geom(color),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[sc.cylinder_radius, sc.cylinder_height / 2, 0],
            rgba=rgba,
            friction=[0.8, 0.005, 0.0001],
            contype=WORLD_CONTYPE,
            conaffinity=WORLD_CONAFFINITY,
        )
    return spec


def _add_fingertips(spec: mujoco.MjSpec, cfg: PandaConfig) -> None:
    """Fingertip contact spheres inside the pad boxes (``executor.pad_contact="tip"``).

    Each sphere's surface is at its pad's inner face, level with the TCP; it takes the
    contact with the target cube (priority 1: its friction, condim, solref and solimp),
    invisible (alpha 0) and massless (the fingers' inertia is explicit in the asset).
    """
    ec = cfg.executor
    r = ec.pad_tip_radius
    pad_names = set(C.FINGER_PAD_GEOMS)
    for g in spec.geoms:
        if g.contype == ROBOT_CONTYPE and g.name not in pad_names:
            g.conaffinity = TIP_CONAFFINITY
    for finger, pad, tip in zip(C.FINGER_BODIES, C.FINGER_PAD_GEOMS, TIP_GEOMS, strict=True):
        side = 1.0 if spec.geom(pad).pos[1] > 0 else -1.0
        spec.body(finger).add_geom(
            name=tip, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
            pos=[0.0, side * r, _TIP_Z], rgba=[0, 0, 0, 0], contype=TIP_CONTYPE,
            conaffinity=TIP_CONAFFINITY, condim=ec.pad_tip_condim,
            friction=list(ec.pad_tip_friction), priority=1,
            solref=list(spec.geom(pad).solref), solimp=list(spec.geom(pad).solimp),
        )


def set_grasp_target(model: mujoco.MjModel, cfg: PandaConfig, target: str) -> None:
    """Contact bits of the cubes for a round with ``target`` (``pad_contact="tip"`` only):
    the target cube touches the fingertips and the arm, not the box pads."""
    if cfg.executor.pad_contact != "tip":
        return
    for color, _ in cfg.scene.rgb:
        g = int(model.geom(C.cube_geom(color)).id)
        tgt = color == target
        model.geom_contype[g] = TARGET_CONTYPE if tgt else WORLD_CONTYPE
        model.geom_conaffinity[g] = TARGET_CONAFFINITY if tgt else WORLD_CONAFFINITY


def apply_layout(
    model: mujoco.MjModel, data: mujoco.MjData, layout: Layout, cfg: SceneConfig
) -> None:
    """Place cubes (free-joint qpos, zero velocity) and cylinders (mocap) of a scene model."""
    half = cfg.cube_size / 2
    for j, color in enumerate(layout.colors):
        jnt = model.joint(C.cube_joint(color))
        adr, dadr = int(jnt.qposadr[0]), int(jnt.dofadr[0])
        data.qpos[adr : adr + 3] = [
            layout.cube_xy[j, 0],
            layout.cube_xy[j, 1],
            cfg.table_height + half,
        ]
        data.qpos[adr + 3 : adr + 7] = _yaw_quat(float(layout.cube_yaw[j]))
        data.qvel[dadr : dadr + 6] = 0.0
        mid = int(model.body(C.cylinder_body(color)).mocapid[0])
        data.mocap_pos[mid] = [
            layout.cylinder_xy[j, 0],
            layout.cylinder_xy[j, 1],
            cfg.table_height + cfg.cylinder_height / 2,
        ]
        data.mocap_quat[mid] = [1.0, 0.0, 0.0, 0.0]


def build_robot_model(cfg: PandaConfig) -> mujoco.MjModel:
    """Robot + table without free joints, with inflated mocap obstacle proxies per color.

    Proxies start far below the floor (inactive); the planner moves them to detections.
    """
    sc = cfg.scene
    m = cfg.planner.collision_margin
    spec = _load_spec(cfg)
    far = [0.0, 0.0, -10.0]
    for color, _ in sc.rgb:
        b = spec.worldbody.add_body(name=C.cube_body(color), mocap=True, pos=far)
        b.add_geom(
            name=C.cube_geom(color),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sc.cube_size / 2 + m] * 3,
            contype=PROXY_CONTYPE,
            conaffinity=PROXY_CONAFFINITY,
            rgba=[1, 1, 1, 0.3],
        )
        c = spec.worldbody.add_body(name=C.cylinder_body(color), mocap=True, pos=far)
        c.add_geom(
            name=C.cylinder_geom(color),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[sc.cylinder_radius + m, sc.cylinder_height / 2 + m, 0],
            contype=PROXY_CONTYPE,
            conaffinity=PROXY_CONAFFINITY,
            rgba=[1, 1, 1, 0.3],
        )
    hand = spec.body(C.HAND_BODY)
    tcp = spec.site(C.TCP_SITE)
    held = hand.add_body(name=C.HELD_CUBE_BODY, pos=list(tcp.pos))
    held.add_geom(
        name=C.HELD_CUBE_GEOM,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[sc.cube_size / 2 + m] * 3,
        contype=0,
        conaffinity=0,
        mass=1e-3,
        rgba=[1, 1, 1, 0.3],
    )
    return spec.compile()
