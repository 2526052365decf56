"""The forest flight with its camera fault, and a logged flight run (``f2f fly``:
:mod:`bench.commands.fly`).

Where ``sim`` and ``faults`` meet for the quadrotor, as :mod:`datagen.sample` is for the
Panda: ``sim`` takes a frame transform and builds no faults, so :func:`make_flight` builds
the configured fault's stream (``faults.camera_schedule``) and hands it to
:class:`~sim.forest.flight.ForestFlight`. :func:`fly` flies a route and writes to ``out``:
``frames.csv`` (one row per frame: pose, failure flags and reasons, chosen primitive,
maneuver, events; the layout is this module's, :data:`FRAME_COLUMNS` and
:func:`frame_row`, from the flight's :class:`~sim.forest.record.FrameRecord` log),
``summary.json`` (distance, interventions by kind and each with its cause, maneuvers and
recoveries, failure rates, timings), ``config.json`` (the whole SimConfig) and, with
``video``, ``flight.mp4`` from the camera with overlays (estimated points coloured by depth
error, failure flag, mode, primitive).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from f2f import jsonio
from sim.config import to_dict
from sim.forest.config import SimConfig
from sim.forest.record import rate_text

if TYPE_CHECKING:
    from sim.forest.flight import ForestFlight, Policy
    from sim.forest.record import FrameRecord
    from sim.forest.transform import FrameTransform

log = logging.getLogger(__name__)

# The columns of frames.csv, in order (one row per logged frame: flight frames, and in a
# maneuver each probe frame; see frame_row for the units and empty cells).
FRAME_COLUMNS = (
    "frame", "t", "x", "y", "z", "yaw", "raw_failed", "rel_error", "coverage", "n_points",
    "reason", "render_ms", "perception_ms", "mode", "failed", "primitive", "p_collision",
    "maneuver", "event", "traj_failed", "traj_reason", "band_coverage", "band_rel_error",
)


def frame_row(rec: FrameRecord) -> dict[str, Any]:
    """The ``frames.csv`` row of a flight's record, keyed by :data:`FRAME_COLUMNS`.

    Times [s], positions [m] and yaw [rad] to 4 decimals, timings [ms] to 2; ``rel_error``
    is empty with no points and ``p_collision`` empty where the planner did not choose
    (maneuver frames, triggers); ``raw_failed`` is the frame's label, ``failed`` the flag
    the flight acted on (with ``failure.hold_frames``; in a maneuver, the probe's label).
    With the depth-quality label off (``failure.depth_label``) ``raw_failed`` and
    ``coverage`` are empty (not measured), ``failed`` is False (nothing to act on);
    likewise ``traj_*`` and ``band_*`` without their labels.
    """
    lab = rec.label
    q = rec.quality
    labelled = not math.isnan(lab.coverage)  # nan: the depth-quality label was off
    return dict(
        frame=rec.frame,
        t=round(rec.t, 4),
        x=round(rec.x, 4),
        y=round(rec.y, 4),
        z=round(rec.z, 4),
        yaw=round(rec.yaw, 4),
        raw_failed=bool(lab.failed) if labelled else "",
        rel_error=round(lab.rel_error, 4) if lab.n_points else "",
        coverage=round(lab.coverage, 4) if labelled else "",
        n_points=lab.n_points,
        reason=lab.reason,
        render_ms=round(rec.render_ms, 2),
        perception_ms=round(rec.perception_ms, 2),
        mode=rec.mode,
        failed=rec.failed,
        primitive=rec.primitive,
        p_collision="" if rec.p_collision is None else round(rec.p_collision, 4),
        maneuver=rec.maneuver,
        event=rec.event,
        traj_failed="" if rec.traj is None else bool(rec.traj.failed),
        traj_reason="" if rec.traj is None else rec.traj.reason,
        band_coverage=_r4(None if q is None else q.coverage),
        band_rel_error=_r4(None if q is None else q.rel_error),
    )


def _r4(x: float | None) -> float | str:
    """4 decimals; empty for None or nan."""
    return "" if x is None or math.isnan(x) else round(x, 4)


def run_fields(cfg: SimConfig, condition: str, policy: str, route: float | None = None
               ) -> dict[str, Any]:
    """What was flown, as a flight's ``summary.json`` and the ``--seeds`` total
    (:func:`datagen.forest_fly.fly_many`) record it: condition, policy, the route [m] (a
    flight's), the planner's depth source."""
    return dict(condition=condition, policy=policy,
                **({} if route is None else dict(route=route)),
                depth_source=cfg.planner.depth_source)


def fault_stream(cfg: SimConfig, seed: int) -> FrameTransform | None:
    """The camera stream of ``cfg.fault`` for the flight of ``seed`` (None: no fault).

    Raises:
        InvalidNameError: ``cfg.fault.name`` is not a fault of ``faults`` (listed).
    """
    if not cfg.fault.name:
        return None
    import faults

    return faults.camera_schedule(
        cfg.fault.name, cfg.fault.severity, seed=seed, width=cfg.camera.width
    )


def make_flight(cfg: SimConfig, seed: int, distance: float = 100.0) -> ForestFlight:
    """A :class:`~sim.forest.flight.ForestFlight` with the camera fault ``cfg.fault``."""
    from sim.forest.flight import ForestFlight

    return ForestFlight(cfg, seed=seed, distance=distance,
                        frame_transform=fault_stream(cfg, seed))


def make_policy(spec: str) -> Any:
    """The recovery policy named ``spec``: ``random`` (the paper's baseline), ``none`` (no
    maneuvers), a maneuver name (always that one), or ``learned:<model.pkl>``.

    Raises:
        InvalidNameError: ``spec`` names none of these.
    """
    from sim.errors import InvalidNameError
    from sim.forest import constants as C
    from sim.forest.flight import fixed_policy, random_policy

    if spec == "none":
        return None
    if spec == "random":
        return random_policy
    if spec in C.MANEUVERS:
        return fixed_policy(spec)
    if spec.startswith("learned:"):
        from learn.forest_response import load_policy

        return load_policy(Path(spec.removeprefix("learned:")))
    raise InvalidNameError(
        f"unknown policy {spec!r}; use random, none, one of {list(C.MANEUVERS)} or learned:<pkl>"
    )


def overlay(image: np.ndarray, obs: Any, row: dict[str, Any]) -> np.ndarray:
    """The camera frame with estimated points (green good, red bad) and a status line
    (``row``: the frame's :func:`frame_row`)."""
    from sim.forest.failure import point_errors

    img = np.ascontiguousarray(image.copy())
    err = point_errors(obs.estimate, obs.depth)
    for (u, v), e in zip(obs.estimate.uv, err):
        col = (0, 255, 0) if e < 0.1 else (255, 0, 0)
        cv2.circle(img, (int(u), int(v)), 2, col, -1)
    mode = f"{row['mode']} {row.get('maneuver') or ''}"
    if row["coverage"] == "":  # the depth-quality label was off: nothing to show
        text = f"{mode} f{row['frame']} label n/a"
    else:
        flag = "FAIL" if row.get("failed") else "ok"
        text = f"{mode} f{row['frame']} {flag} cov {row['coverage']:.2f}"
    if row.get("primitive", -1) >= 0:
        text += f" prim {row['primitive']}"
    cv2.rectangle(img, (0, 0), (img.shape[1], 14), (0, 0, 0), -1)
    cv2.putText(
        img,
        text,
        (2, 11),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.35,
        (255, 80, 80) if row.get("failed") else (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    if row.get("event"):
        cv2.putText(
            img,
            row["event"],
            (2, img.shape[0] - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (255, 255, 0),
            1,
            cv2.LINE_AA,
        )
    return img


def fly(
    cfg: SimConfig,
    seed: int,
    distance: float,
    policy: Policy | None,
    out: Path,
    *,
    video: bool = True,
    max_frames: int = 0,
    condition: str = "",
    policy_name: str = "",
    progress: bool = True,
) -> dict[str, Any]:
    """Fly ``distance`` meters of forest ``seed`` with ``policy`` (None: no maneuvers),
    at most ``max_frames`` frames (0: no limit); write the logs to ``out``.

    ``condition`` and ``policy_name`` are recorded in ``summary.json``; returns the summary.
    """
    import imageio.v2 as imageio
    from tqdm import tqdm

    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(to_dict(cfg), indent=1, sort_keys=True))
    flight = make_flight(cfg, seed=seed, distance=distance)
    writer = None
    if video:
        writer = imageio.get_writer(str(out / "flight.mp4"), fps=cfg.camera.fps,
                                    macro_block_size=8)

        def on_frame(obs: Any, rec: FrameRecord) -> None:
            writer.append_data(overlay(obs.image, obs, frame_row(rec)))

        flight.on_frame = on_frame
    t0 = time.perf_counter()
    bar = tqdm(total=int(distance), unit="m", desc="fly", leave=False, disable=not progress)
    last = 0
    try:
        while flight.progress() < distance:
            flight.step(policy)
            x = int(max(flight.progress(), 0))
            bar.update(max(x - last, 0))
            last = max(last, x)
            if max_frames and flight.frame >= max_frames:
                break
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    flight.stats.wall_s = time.perf_counter() - t0
    flight.stats.per_frame()
    rows = [frame_row(r) for r in flight.log]
    if rows:
        with open(out / "frames.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FRAME_COLUMNS)
            w.writeheader()
            w.writerows(rows)
    stats = flight.stats.as_dict()
    summary = dict(
        seed=seed,
        **run_fields(cfg, condition, policy_name, route=distance),
        **stats,
        intervention_log=flight.intervention_log,
        safety_distance_from_centre=flight.safety_distance,
    )
    (out / "summary.json").write_text(jsonio.dumps(summary, indent=1))
    log.info(
        "flew %.1f m in the forest (%.1f m beyond its edge), %d interventions, %d/%d "
        "maneuvers recovered, failure rate %s, trajectory failure rate %s",
        flight.stats.distance,
        flight.stats.outside_distance,
        flight.stats.interventions,
        flight.stats.recovered,
        flight.stats.maneuvers,
        rate_text(stats["failure_rate"]),
        rate_text(stats["trajectory_failure_rate"]),
    )
    flight.close()
    return summary
