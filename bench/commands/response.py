"""Learn the forest's failure response (the second paper's Sec. IV) from counterfactual
maneuvers: collect failures, score the learned choice leave-one-forest-out, save the model.

Examples::

    f2f response --forests 12 --seconds 20 --out forest_response.pkl
    f2f response --cases forest_cases.pkl --out model.pkl      # reuse collected failures
    f2f fly --policy learned:forest_response.pkl --out runs/learned

Flies ``--forests`` forests (seeds 100, 101, ...) under sampled situational conditions and,
at every triggered failure, replays all four maneuvers from the saved state. The collected
failures are kept in ``--cases`` (reused when it exists). Prints the recovery rates as
JSON: the learned choice (on held-out forests), random, oracle and always-<maneuver>.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from f2f.errors import InvalidParameterError
from f2f.paths import output_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--forests", type=int, default=12, help="forests to fly")
    parser.add_argument("--seconds", type=float, default=20.0, help="flight time per forest")
    parser.add_argument("--cases", type=Path, default=Path("forest_cases.pkl"),
                        help="collected failures: read when present, else written")
    parser.add_argument("--out", type=Path, default=Path("forest_response.pkl"),
                        help="the trained response model (for fly --policy learned:OUT)")


def main(args: argparse.Namespace) -> int:
    from learn.forest_response import experiment

    if args.forests < 1 or not args.seconds > 0:
        raise InvalidParameterError(
            f"--forests must be >= 1 and --seconds > 0, got {args.forests} and {args.seconds}")
    output_file(args.out, "--out", suffixes=(".pkl",), parent_must_exist=True)
    if not args.cases.exists():
        output_file(args.cases, "--cases", suffixes=(".pkl",), parent_must_exist=True)
    elif args.cases.is_dir():
        raise InvalidParameterError(f"--cases {args.cases} is a directory; name a .pkl file")

    print(json.dumps(experiment(args.forests, args.seconds, args.cases, args.out), indent=1))
    return 0
