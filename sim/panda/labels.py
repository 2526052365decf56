"""Ground-truth outcome labels from simulator state (never from fault size or detections).

Decision order, first match wins (thresholds in :class:`~sim.panda.config.LabelConfig`):

1. ``plan_failure``: no plan (decided before execution, not here).
2. ``collision``: during execution a robot geom touched anything except the target cube
   (table, floor, other cubes, any cylinder) with normal force >= ``collision_force_min``.
3. ``grasp_failure``: the target cube never rose ``lift_min`` above its start while the
   gripper was closed (also used, without motion, when the target cube was not detected).
4. on the cylinder: the cube bottom is within ``on_top_tol`` of the target cylinder's top,
   it touches that cylinder, and it tilts less than ``tilt_max_deg``. Then ``success`` if
   every bottom corner lies inside the top circle (``max_corner_radius <= radius``), else
   ``inaccurate_place``.
5. ``place_failure``: lifted, but not resting on its cylinder at the end.
"""

from __future__ import annotations

import numpy as np

from sim._mujoco import mujoco
from sim.panda import constants as C
from sim.panda.config import PandaConfig
from sim.panda.executor import ExecutionLog
from sim.panda.types import Outcome, OutcomeMeasurements

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def measure(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    cfg: PandaConfig,
    target: str,
    log: ExecutionLog | None,
) -> OutcomeMeasurements:
    """Measurements of the final state of ``target``'s cube (``log``: None without motion)."""
    sc = cfg.scene
    body = model.body(C.cube_body(target)).id
    pos = data.xpos[body].copy()
    R = data.xmat[body].reshape(3, 3)
    corners = pos + (_CORNERS * (sc.cube_size / 2)) @ R.T
    bottom = corners[np.argsort(corners[:, 2])[:4]]
    axis = data.mocap_pos[model.body(C.cylinder_body(target)).mocapid[0]][:2]
    offset = float(np.linalg.norm(pos[:2] - axis))
    max_r = float(np.max(np.linalg.norm(bottom[:, :2] - axis, axis=1)))
    tilt = float(np.degrees(np.arccos(np.clip(np.max(np.abs(R[2, :])), -1.0, 1.0))))
    bottom_z = float(np.min(corners[:, 2]))
    cube_h = bottom_z - sc.table_height
    cg, yg = model.geom(C.cube_geom(target)).id, model.geom(C.cylinder_geom(target)).id
    touching = any(
        {int(data.contact[i].geom1), int(data.contact[i].geom2)} == {cg, yg}
        for i in range(data.ncon)
    )
    on = (
        touching
        and abs(cube_h - sc.cylinder_height) < cfg.labels.on_top_tol
        and tilt < cfg.labels.tilt_max_deg
    )
    return OutcomeMeasurements(
        offset_xy=offset,
        max_corner_radius=max_r,
        tilt_deg=tilt,
        lift_height=float(log.max_cube_rise_closed) if log else 0.0,
        cube_height=cube_h,
        on_cylinder=bool(on),
        contact_pairs=tuple(sorted(log.contact_pairs)) if log else (),
        max_contact_force=float(log.max_contact_force) if log else 0.0,
        hand_rotation_deg=float(log.max_hand_rotation_deg) if log else 0.0,
    )


def label(meas: OutcomeMeasurements, cfg: PandaConfig) -> Outcome:
    """Outcome of an executed round from its measurements (see module docstring)."""
    if meas.contact_pairs:
        return Outcome.COLLISION
    if meas.lift_height < cfg.labels.lift_min:
        return Outcome.GRASP_FAILURE
    if meas.on_cylinder:
        if meas.max_corner_radius <= cfg.scene.cylinder_radius:
            return Outcome.SUCCESS
        return Outcome.INACCURATE_PLACE
    return Outcome.PLACE_FAILURE
