"""What an intervention checks and where it puts the vehicle back.

:func:`crashed`: a MuJoCo contact on the vehicle's body. :func:`trunk_clearance`: the
horizontal distance from the body centre to the nearest trunk surface (the flight intervenes
when a rotor tip comes closer than ``flight.tip_clearance``: below :func:`rotor_tip_radius`
+ ``tip_clearance`` from the centre). :func:`clear_spot`: where the vehicle resumes after an
intervention.
"""

from __future__ import annotations

import math

import numpy as np

from sim._mujoco import mujoco


def crashed(model: mujoco.MjModel, data: mujoco.MjData, body_id: int) -> bool:
    """Whether any active contact touches body ``body_id``."""
    body = model.geom_bodyid
    for i in range(data.ncon):
        c = data.contact[i]
        if body[c.geom1] == body_id or body[c.geom2] == body_id:
            return True
    return False


def trunk_clearance(trunks: np.ndarray, pos: np.ndarray) -> float:
    """Horizontal distance from ``pos`` to the nearest trunk surface [m] (inf: no trunks).

    ``trunks``: (n, 3) trunk centres x, y and radii [m].
    """
    tr = trunks
    if len(tr) == 0:
        return math.inf
    p = pos
    return float(np.min(np.hypot(tr[:, 0] - p[0], tr[:, 1] - p[1]) - tr[:, 2]))


def clear_spot(
    trunks: np.ndarray,
    half_width: float,
    altitude: float,
    x: float,
    y_near: float,
    clearance: float = 1.0,
) -> np.ndarray:
    """A point at x (or up to 10 m farther) with ``clearance`` [m] from every trunk, the
    closest to ``y_near`` within ``half_width`` of the centre line, at ``altitude``; the
    centre line at x when there is none."""
    tr = trunks
    for dx in np.arange(0.0, 10.0, 0.5):
        ys = np.linspace(-half_width, half_width, 81)
        ys = ys[np.argsort(np.abs(ys - y_near))]
        for y in ys:
            d = np.hypot(tr[:, 0] - (x + dx), tr[:, 1] - y) - tr[:, 2]
            if len(tr) == 0 or d.min() > clearance:
                return np.array([x + dx, y, altitude])
    return np.array([x, 0.0, altitude])


def rotor_tip_radius(model: mujoco.MjModel) -> float:
    """Horizontal distance from the body centre to the farthest rotor tip [m] (the rotor
    geoms' offsets plus their radius; 0.23 m for assets/forest/quadrotor.xml)."""
    r = 0.0
    for i in range(1, 5):
        g = model.geom(f"quad_rotor_{i}")
        r = max(r, float(np.hypot(g.pos[0], g.pos[1]) + g.size[0]))
    return r
