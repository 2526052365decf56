"""Response features from an introspection net trained without mirroring (issue 16;
:mod:`bench.paper2.noflip`): train it, select on the training failures, evaluate once.

Examples::

    f2f bench paper2_noflip train --data-dir DATA --work-dir W
    f2f bench paper2_noflip cv    --data-dir DATA --work-dir W
    f2f bench paper2_noflip eval  --data-dir DATA --work-dir W   # after cv, once

``--data-dir`` (a ``f2f bench paper2`` data directory) is only read; the net, the feature
cache and the results go to ``--work-dir``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("step", choices=("train", "cv", "eval"),
                        help="train the net, select on training failures (cv), or evaluate "
                             "the selection once on the held-out failures (eval)")
    parser.add_argument("--scale", default="medium", help="the paper2 scale of DATA")
    parser.add_argument("--data-dir", type=Path, required=True,
                        help="a f2f bench paper2 data directory (read only)")
    parser.add_argument("--work-dir", type=Path, required=True,
                        help="where the net, the feature cache and the results go")


def main(args: argparse.Namespace) -> int:
    from bench.paper2.noflip import run

    print(json.dumps(run(args.step, args.scale, args.data_dir, args.work_dir), indent=1,
                     default=float))
    return 0
