"""Fly the forest quadrotor: perception failures, recovery maneuvers, interventions.

Examples::

    f2f fly --seed 0 --distance 200 --out runs/fly
    f2f fly --seed 1 --distance 100 --policy random --condition glare --out runs/glare
    f2f fly --seed 2 --distance 50 --policy rotate_left --no-video --out runs/rl \\
        --set flight.speed=1.5 --set failure.hold_frames=2

Writes to ``--out``: ``frames.csv`` (one row per frame: pose, failure flags and reasons,
chosen primitive, maneuver, events), ``summary.json`` (distance, interventions by kind,
maneuvers and recoveries, failure rate, timings), ``config.json`` (the whole SimConfig) and,
unless ``--no-video``, ``flight.mp4`` from the camera with overlays (estimated points
coloured by depth error, failure flag, mode, primitive).
Policies: ``random`` (the paper's baseline), ``none`` (no maneuvers: survey the failure
rate), a maneuver name (always that one), or ``learned:<path.pkl>`` (sim.forest.response).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sim.config import apply_overrides, to_dict
from sim.errors import InvalidNameError
from sim.forest import constants as C
from sim.forest.config import SimConfig, condition

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="forest and noise seed")
    parser.add_argument("--distance", type=float, default=100.0, help="route length [m]")
    parser.add_argument(
        "--policy", default="random", help="random | none | <maneuver> | learned:<model.pkl>"
    )
    parser.add_argument(
        "--condition",
        default="good",
        help=f"one of {list(C.CONDITIONS)} or fault:<family>[@severity]",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--no-video", action="store_true", help="skip flight.mp4")
    parser.add_argument("--max-frames", type=int, default=0, help="stop after this many frames")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, e.g. flight.speed=1.5 (repeatable)",
    )


def make_policy(spec: str) -> Any:
    from sim.forest.flight import fixed_policy, random_policy

    if spec == "none":
        return None
    if spec == "random":
        return random_policy
    if spec in C.MANEUVERS:
        return fixed_policy(spec)
    if spec.startswith("learned:"):
        from sim.forest.response import load_policy

        return load_policy(Path(spec.removeprefix("learned:")))
    raise InvalidNameError(
        f"unknown policy {spec!r}; use random, none, one of {list(C.MANEUVERS)} or learned:<pkl>"
    )


def overlay(image: np.ndarray, obs: Any, row: dict[str, Any]) -> np.ndarray:
    """The camera frame with estimated points (green good, red bad) and a status line."""
    from sim.forest.failure import point_errors

    img = np.ascontiguousarray(image.copy())
    err = point_errors(obs.estimate, obs.depth)
    for (u, v), e in zip(obs.estimate.uv, err):
        col = (0, 255, 0) if e < 0.1 else (255, 0, 0)
        cv2.circle(img, (int(u), int(v)), 2, col, -1)
    flag = "FAIL" if row.get("failed") else "ok"
    mode = f"{row['mode']} {row.get('maneuver') or ''}"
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


def main(args: argparse.Namespace) -> int:
    import imageio.v2 as imageio
    from tqdm import tqdm

    from sim.forest.flight import ForestFlight

    cfg = condition(args.condition, apply_overrides(SimConfig(), args.set))
    policy = make_policy(args.policy)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "config.json").write_text(json.dumps(to_dict(cfg), indent=1, sort_keys=True))
    flight = ForestFlight(cfg, seed=args.seed, distance=args.distance)
    writer = None
    if not args.no_video:
        writer = imageio.get_writer(
            str(args.out / "flight.mp4"), fps=cfg.camera.fps, macro_block_size=8
        )

        def on_frame(obs: Any, row: dict[str, Any]) -> None:
            writer.append_data(overlay(obs.image, obs, row))

        flight.on_frame = on_frame
    t0 = time.perf_counter()
    bar = tqdm(total=int(args.distance), unit="m", desc="fly", leave=False)
    last = 0
    try:
        while flight.progress() < args.distance:
            flight.step(policy)
            x = int(max(flight.progress(), 0))
            bar.update(max(x - last, 0))
            last = max(last, x)
            if args.max_frames and flight.frame >= args.max_frames:
                break
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    flight.stats.wall_s = time.perf_counter() - t0
    n = max(flight.stats.flight_frames, 1)
    flight.stats.render_ms /= n
    flight.stats.perception_ms /= n
    rows = flight.log
    if rows:
        with open(args.out / "frames.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    summary = dict(
        seed=args.seed,
        condition=args.condition,
        policy=args.policy,
        route=args.distance,
        **flight.stats.as_dict(),
    )
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    log.info(
        "flew %.1f m, %d interventions, %d/%d maneuvers recovered, failure rate %.2f",
        flight.stats.distance,
        flight.stats.interventions,
        flight.stats.recovered,
        flight.stats.maneuvers,
        summary["failure_rate"],
    )
    flight.close()
    return 0
