"""The flight's reference path: a point moving at the flight speed along the planner's arc.

:class:`ReferencePath` holds the reference position, heading, speed and the curvature of the
primitive the planner chose (``kappa``); :meth:`ReferencePath.advance` moves it one physics
step, ramping the speed up after a hover, and returns the controller's
:class:`~sim.forest.quadrotor.Reference`, with the optional yaw weave on top.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.forest.config import FlightConfig
from sim.forest.quadrotor import Reference

ACCEL = 1.5  # speed ramp after a hover [m/s^2]
DECEL = 3.0  # braking [m/s^2]


class ReferencePath:
    """The moving reference of the flight (see module docstring)."""

    def __init__(self, pos: np.ndarray, heading: float) -> None:
        self.reset(pos, heading)

    def reset(self, pos: np.ndarray, heading: float) -> None:
        """Hover at ``pos`` facing ``heading`` [rad]: speed and curvature zero."""
        self.pos = np.asarray(pos, float).copy()  # (3,) [m]
        self.heading = float(heading)  # [rad]
        self.speed = 0.0  # [m/s]
        self.kappa = 0.0  # curvature of the chosen primitive [1/m]
        self.target: float | None = None  # speed to approach (None: the flight speed) [m/s]

    def advance(self, fl: FlightConfig, dt: float, t: float) -> Reference:
        """Move the reference by one physics step ``dt`` [s]; ``t`` [s]: the physics time."""
        v_prev = self.speed
        target = fl.speed if self.target is None else self.target
        v = min(target, v_prev + ACCEL * dt) if target >= v_prev else max(
            target, v_prev - DECEL * dt)
        self.speed = v
        # the heading follows the arc at its rate at the flight speed, so a braking vehicle
        # turns tighter (down to turning on the spot)
        w = self.kappa * (fl.speed if self.target is not None else v)  # heading rate
        self.heading += w * dt
        c, s = math.cos(self.heading), math.sin(self.heading)
        self.pos = self.pos + v * dt * np.array([c, s, 0.0])
        self.pos[2] = fl.altitude
        vel = v * np.array([c, s, 0.0])
        acc = v * w * np.array([-s, c, 0.0]) + (v - v_prev) / dt * np.array([c, s, 0.0])
        yaw, rate, yacc = self.heading, w, 0.0
        if fl.yaw_weave_deg > 0:
            A = math.radians(fl.yaw_weave_deg)
            w = 2 * math.pi / fl.yaw_weave_period
            yaw += A * math.sin(w * t)
            rate += A * w * math.cos(w * t)
            yacc = -A * w * w * math.sin(w * t)
        return Reference(self.pos.copy(), vel, acc, yaw, rate, yacc)

    def get_state(self) -> tuple[Any, ...]:
        return (self.pos.copy(), self.heading, self.speed, self.kappa, self.target)

    def set_state(self, state: tuple[Any, ...]) -> None:
        pos, self.heading, self.speed, self.kappa, self.target = state
        self.pos = pos.copy()
