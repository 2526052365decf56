"""The paper's four recovery maneuvers (Sec. IV-A), sandwiched between hovers.

*translate left/right*: translate sideways (body frame) at ``translate_speed`` (0.1 m/s) for
``duration`` (5 s). *rotate left/right*: yaw by ``rotate_deg`` (45 deg) at constant rate over
``duration``. Each is preceded by ``hover_before`` and followed by ``hover_after`` of hover.
Left is +y in the body frame / counter-clockwise yaw.
"""

from __future__ import annotations

import math

import numpy as np

from sim.errors import InvalidNameError
from sim.forest.config import ManeuverConfig
from sim.forest.constants import MANEUVERS, Maneuver
from sim.forest.quadrotor import Reference


def total_duration(cfg: ManeuverConfig) -> float:
    return cfg.hover_before + cfg.duration + cfg.hover_after


def reference(
    name: Maneuver, t: float, start_pos: np.ndarray, start_yaw: float, cfg: ManeuverConfig
) -> Reference:
    """The maneuver's reference ``t`` seconds after it began from a hover at ``start_pos``."""
    if name not in MANEUVERS:
        raise InvalidNameError(f"unknown maneuver {name!r}; use one of {list(MANEUVERS)}")
    z = np.zeros(3)
    tau = min(max(t - cfg.hover_before, 0.0), cfg.duration)  # time into the motion
    moving = cfg.hover_before <= t < cfg.hover_before + cfg.duration
    pos = np.asarray(start_pos, float).copy()
    if name.startswith("translate"):
        sign = 1.0 if name == "translate_left" else -1.0
        left = np.array([-math.sin(start_yaw), math.cos(start_yaw), 0.0])
        pos += sign * cfg.translate_speed * tau * left
        vel = sign * cfg.translate_speed * left if moving else z
        return Reference(pos, vel, z.copy(), start_yaw)
    sign = 1.0 if name == "rotate_left" else -1.0
    rate = sign * math.radians(cfg.rotate_deg) / cfg.duration
    return Reference(pos, z, z.copy(), start_yaw + rate * tau, rate if moving else 0.0)
