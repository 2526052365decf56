"""Render a scene and its episode so a person can see what happened.

Examples::

    f2f view --scene panda --seed 0 --out panda.png    # wrist (look pose) | overview, labeled
    f2f view --scene panda --seed 3 --out panda.mp4    # the episode from the overview camera
    f2f view --scene panda --seed 3 --out blur.png --blur 60
    f2f view --profile naive_rgb --seed 1003 --noise 3.0 --out noise.png

The PNG shows the wrist image used for detection (with the target mask inset and the pick
and place points) beside the overview camera at the end of the round, with the outcome.
"""

from __future__ import annotations

import argparse
import logging

from f2f.errors import InvalidParameterError
from f2f.paths import output_file
from sim.panda.config import DEFAULT_PROFILE
from sim.scenes import VIEWABLE, check_scene

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="panda", help=f"scene name, one of {VIEWABLE}")
    parser.add_argument("--seed", type=int, default=0, help="sample seed (layout, target, planner)")
    parser.add_argument("--out", required=True, help="output file: .png (stills) or .mp4 (episode)")
    parser.add_argument("--blur", type=int, default=0, help="box-blur the detection image, K px")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="the paper's uint8_wrap Gaussian noise on the detection image, sigma")
    parser.add_argument("--profile", default=DEFAULT_PROFILE,
                        help="scene profile (default paper; calibrated, naive_rgb, paper_retry: "
                             "see f2f generate --help)")
    parser.add_argument("--fps", type=int, default=30, help="MP4 frame rate")


def main(args: argparse.Namespace) -> int:
    from bench.view import panda_mp4, panda_png

    check_scene(args.scene, VIEWABLE)
    out = output_file(args.out, "--out", suffixes=(".png", ".mp4"))
    if args.seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.blur < 0 or args.noise < 0:
        raise InvalidParameterError(
            f"--blur and --noise are fault severities (kernel px, sigma): use values >= 0, got "
            f"--blur {args.blur} --noise {args.noise}")
    if args.fps < 1:
        raise InvalidParameterError(f"--fps must be at least 1, got {args.fps}")
    suffix = out.suffix.lower()
    if suffix == ".png":
        outcome = panda_png(args.seed, out, args.blur, args.noise, args.profile)
    elif suffix == ".mp4":
        outcome = panda_mp4(args.seed, out, args.fps, args.blur, args.noise, args.profile)
    else:
        raise InvalidParameterError(f"--out must end in .png or .mp4, got {out.name!r}.")
    log.info("seed %d: %s -> %s", args.seed, outcome, out)
    return 0
