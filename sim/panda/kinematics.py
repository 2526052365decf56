"""Forward kinematics of the Panda on the robot-only model (no objects, no free joints)."""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from sim._mujoco import mujoco
from sim.panda import constants as C
from sim.panda.config import PandaConfig
from sim.panda.scene import build_robot_model


@functools.lru_cache(maxsize=4)
def _robot(table_height: float) -> tuple[mujoco.MjModel, mujoco.MjData, int]:
    cfg = PandaConfig()
    cfg = replace(cfg, scene=replace(cfg.scene, table_height=table_height))
    model = build_robot_model(cfg)
    return model, mujoco.MjData(model), int(model.site(C.TCP_SITE).id)


def tcp_position(
    qpos7: npt.ArrayLike, table_height: float = PandaConfig().scene.table_height
) -> np.ndarray:
    """World TCP position [m] of arm joints ``qpos7``: (7,) -> (3,), or (n, 7) -> (n, 3).

    ``table_height`` [m] is the world z of the arm base (``SceneConfig.table_height``).
    Not thread-safe (one cached MjData per table height).
    """
    q = np.asarray(qpos7, dtype=float)
    model, data, site = _robot(float(table_height))
    flat = q.reshape(-1, 7)
    out = np.empty((len(flat), 3))
    for i, qi in enumerate(flat):
        data.qpos[:7] = qi
        mujoco.mj_kinematics(model, data)
        out[i] = data.site_xpos[site]
    return out.reshape(q.shape[:-1] + (3,))
