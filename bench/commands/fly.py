"""Fly the forest quadrotor: perception failures, recovery maneuvers, interventions.

Examples::

    f2f fly --seed 0 --distance 200 --out runs/fly
    f2f fly --seed 1 --distance 100 --policy random --condition glare --out runs/glare
    f2f fly --seed 2 --distance 50 --policy rotate_left --no-video --out runs/rl \\
        --set flight.speed=1.5 --set failure.hold_frames=2
    f2f fly --seeds 5000 5001 --distance 500 --depth true --policy none --no-labels \
        --no-video --out runs/dist        # distance between interventions, depth-only render

Writes to ``--out``: ``frames.csv`` (one row per frame: pose, failure flags and reasons,
chosen primitive, maneuver, events), ``summary.json`` (distance, interventions by kind,
maneuvers and recoveries, failure rates, timings; a rate whose label is off, as with
``--no-labels``, is null and the log says ``n/a (labels off)``), ``config.json`` (the
whole SimConfig) and, unless ``--no-video``, ``flight.mp4`` from the camera with overlays
(estimated points coloured by depth error, failure flag, mode, primitive).
Policies: ``random`` (the paper's baseline), ``none`` (no maneuvers: survey the failure
rate), a maneuver name (always that one), or ``learned:<path.pkl>`` (learn.forest_response).
"""

from __future__ import annotations

import argparse
from typing import Any

from f2f.errors import InvalidParameterError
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
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=None,
        help="fly these forests (out/seed_<s>/ each, out/summary.json with the distance "
        "between interventions and its CIs); overrides --seed",
    )
    parser.add_argument(
        "--depth", default=None, choices=C.DEPTH_SOURCES,
        help="the planner's depth (= --set planner.depth_source=...; default semidense)",
    )
    parser.add_argument("--workers", type=int, default=1,
                        help="processes flying forests in parallel (local backend)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (ray backend)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--no-video", action="store_true", help="skip flight.mp4")
    parser.add_argument("--no-labels", action="store_true",
                        help="no ground-truth labels (= --set failure.depth_label=false --set "
                        "failure.band_quality=false --set failure.trajectory_label=false): "
                        "render "
                        "only what the planner needs; needs --policy none")
    parser.add_argument("--max-frames", type=int, default=0, help="stop after this many frames")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override applied after --condition, e.g. flight.speed=1.5 (repeatable)",
    )


NO_LABELS = ["failure.depth_label=false", "failure.band_quality=false",
             "failure.trajectory_label=false"]


def make_policy(spec: str) -> Any:
    from datagen.forest import make_policy as mk

    return mk(spec)


def distance_line(tot: dict[str, Any]) -> str:
    """The one-line result of ``--seeds``; with no intervention the mean is infinite and
    the exact interval's lower bound says what was measured (``sim.forest.metrics``)."""
    head = f"{len(tot['seeds'])} forests, {tot['distance']:.0f} m in the forest"
    out = float(tot.get("outside_distance", 0.0))
    head += f" ({out:.0f} m beyond its edge, not counted), " if out else ", "
    if not tot["interventions"]:
        return (head + "no intervention: more than "
                f"{tot['ci95_poisson'][0]:.0f} m between interventions (95% lower bound)")
    lo, hi = tot["ci95_bootstrap_over_forests"]
    return (head + f"{tot['interventions']} interventions: "
            f"{tot['distance_between_interventions']:.0f} m between interventions (95% "
            f"bootstrap CI over forests {lo:.0f}-{hi:.0f} m)")


def main(args: argparse.Namespace) -> int:
    from datagen.forest import fly
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition
    from sim.forest.flight import check_policy

    out = output_dir(args.out, "--out")
    if args.seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    if not args.distance > 0:
        raise InvalidParameterError(f"--distance is the route length: use > 0 m, got "
                                    f"{args.distance}")
    if args.max_frames < 0:
        raise InvalidParameterError(f"--max-frames must be >= 0 (0: no limit), got "
                                    f"{args.max_frames}")
    if args.workers < 1:
        raise InvalidParameterError(f"--workers must be >= 1, got {args.workers}")
    seeds = args.seeds
    if seeds is None and (args.workers != 1 or args.backend != "local"):
        raise InvalidParameterError("--workers and --backend fly several forests: give "
                                    "--seeds S1 S2 ... (one --seed flies in this process)")
    if args.ray_address and args.backend != "ray":
        raise InvalidParameterError("--ray-address is for --backend ray; add --backend ray")
    if seeds is not None and (min(seeds) < 0 or len(set(seeds)) != len(seeds)):
        raise InvalidParameterError(f"--seeds must be distinct non-negative integers, got "
                                    f"{seeds}")
    # The named condition first, then --depth, then --set (the rule of every command: a
    # --set wins).
    sets = ([f"planner.depth_source={args.depth}"] if args.depth else []) + (
        NO_LABELS if args.no_labels else []) + list(args.set)
    cfg = apply_overrides(condition(args.condition, SimConfig()), sets)
    policy = make_policy(args.policy)
    check_policy(cfg, policy)  # before any flight starts
    args.out = out
    if seeds is not None:
        from datagen.forest_fly import fly_many

        tot = fly_many(cfg, seeds, args.distance, args.policy, out, workers=args.workers,
                       backend=args.backend, video=not args.no_video,
                       max_frames=args.max_frames, condition=args.condition,
                       ray_address=args.ray_address)
        print(distance_line(tot))
        return 0
    fly(cfg, args.seed, args.distance, policy, args.out, video=not args.no_video,
        max_frames=args.max_frames, condition=args.condition, policy_name=args.policy)
    return 0
