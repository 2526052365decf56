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
rate), a maneuver name (always that one), or ``learned:<path.pkl>`` (learn.forest_response).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from f2f.errors import InvalidNameError, InvalidParameterError
from f2f.paths import output_dir
from sim.forest import constants as C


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
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-video", action="store_true", help="skip flight.mp4")
    parser.add_argument("--max-frames", type=int, default=0, help="stop after this many frames")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override applied after --condition, e.g. flight.speed=1.5 (repeatable)",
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
        from learn.forest_response import load_policy

        return load_policy(Path(spec.removeprefix("learned:")))
    raise InvalidNameError(
        f"unknown policy {spec!r}; use random, none, one of {list(C.MANEUVERS)} or learned:<pkl>"
    )


def main(args: argparse.Namespace) -> int:
    from datagen.forest import fly
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    out = output_dir(args.out, "--out")
    if args.seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    if not args.distance > 0:
        raise InvalidParameterError(f"--distance is the route length: use > 0 m, got "
                                    f"{args.distance}")
    if args.max_frames < 0:
        raise InvalidParameterError(f"--max-frames must be >= 0 (0: no limit), got "
                                    f"{args.max_frames}")
    # The named condition first, then --set (the rule of every command): a --set wins.
    cfg = apply_overrides(condition(args.condition, SimConfig()), args.set)
    policy = make_policy(args.policy)
    args.out = out
    fly(cfg, args.seed, args.distance, policy, args.out, video=not args.no_video,
        max_frames=args.max_frames, condition=args.condition, policy_name=args.policy)
    return 0
