"""Flying a recovery maneuver and judging it: :func:`run_maneuver` and
:func:`counterfactual`.

A maneuver (:mod:`sim.forest.maneuvers`: its reference, hovers included) is tracked frame by
frame; from the end of the first hover, every ``probe_every`` frames a probe
(:mod:`sim.forest.probe`) judges the view. The maneuver has *recovered* when perception
succeeds at any probe during it; a contact on the vehicle ends it as crashed.
:func:`counterfactual` replays every maneuver from one :class:`~sim.forest.snapshot.Snapshot`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from sim.forest import constants as C
from sim.forest import failure as F
from sim.forest import maneuvers as M
from sim.forest.snapshot import Snapshot

if TYPE_CHECKING:
    from sim.forest.flight import ForestFlight


class ManeuverResult(NamedTuple):
    name: str
    recovered: bool
    recovery_frame: int  # frames into the maneuver of the first successful probe (-1: none)
    frames: int  # frames flown
    crashed: bool
    labels: tuple[F.FailureLabel, ...]  # one per probe


def run_maneuver(
    fl: ForestFlight, name: str, stop_on_recovery: bool = False, record: bool = False
) -> ManeuverResult:
    """Fly maneuver ``name`` from the current state of ``fl``; judge recovery by probes
    during it (``record``: log each probe frame, mode ``maneuver``)."""
    mc = fl.cfg.maneuver
    start = hover_point(fl)
    start_yaw = fl.yaw()
    n = int(round(M.total_duration(mc) / fl.frame_dt))
    first_judged = int(round(mc.hover_before / fl.frame_dt))
    labels: list[F.FailureLabel] = []
    recovery = -1
    crashed = False
    for k in range(n):
        if k >= first_judged and (k - first_judged) % mc.probe_every == 0:
            # the observation is read only when logged, its true depth only by an on_frame
            # that reads it (ForestFlight.on_frame_depth)
            lab, obs = fl.probe(depth=record and fl.on_frame is not None and fl.on_frame_depth)
            labels.append(lab)
            if recovery < 0 and not lab.failed:
                recovery = k
            if record:
                fl.log_frame(obs, mode="maneuver", maneuver=name, failed=lab.failed)
            if stop_on_recovery and recovery >= 0:
                return ManeuverResult(name, True, recovery, k + 1, crashed, tuple(labels))
        for _ in range(fl.steps_per_frame):
            t = (k * fl.steps_per_frame + _) * fl.dt
            ref = M.reference(name, t, start, start_yaw, mc)  # type: ignore[arg-type]
            fl.quad.step(fl.data, ref)
        fl.frame += 1
        if fl.crashed():
            crashed = True
            break
    return ManeuverResult(name, recovery >= 0, recovery, k + 1, crashed, tuple(labels))


def hover_point(fl: ForestFlight) -> np.ndarray:
    """Where a maneuver hovers: clearance-aware. The position controller stopping from
    flight speed on a fixed point overshoots it by about ``speed * maneuver.overshoot_s``
    (0.26 m at 1.5 m/s, measured), so the point is pulled back along the velocity by that
    much; then, while the vehicle's own obstacle map (not the simulator's trunks) puts the
    point within ``planner.robot_radius`` of an obstacle, back by 0.1 m more, at most 1 m."""
    p, v, _, _ = fl.quad.state(fl.data)
    v[2] = 0.0
    speed = float(np.linalg.norm(v))
    if speed < 1e-3:
        return p
    back = -v / speed
    q = p + back * speed * fl.cfg.maneuver.overshoot_s
    r = fl.cfg.planner.robot_radius
    for _ in range(10):
        if fl.nav.map_clearance(q) >= r:
            break
        q = q + 0.1 * back
    q[2] = p[2]
    return q


def counterfactual(
    fl: ForestFlight,
    snap: Snapshot,
    names: tuple[str, ...] = C.MANEUVERS,
    stop_on_recovery: bool = True,
) -> dict[str, ManeuverResult]:
    """Replay every maneuver from ``snap``; ``fl`` is restored to ``snap`` afterwards."""
    out = {}
    for name in names:
        fl.restore(snap)
        out[name] = run_maneuver(fl, name, stop_on_recovery=stop_on_recovery)
    fl.restore(snap)
    return out
