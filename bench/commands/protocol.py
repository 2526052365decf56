"""Run one training protocol for several models, datasets and seeds; summarize F1.

Examples::

    f2f protocol --data blur.h5 noise.h5 combination.h5 --out runs/cpu \\
        --models mfp fino paad cui --seeds 0 1 2 --epochs 6 --height 60 --width 80
    f2f protocol --data combination.h5 --out runs/paper --paper   # 50 epochs, 240x320
    f2f protocol --merge runs/a runs/b --out runs/all   # one table of both
    f2f protocol --merge runs/all --out runs/all --plot f1.png  # and a figure

Every model gets the same protocol (split, epochs, resolution, subset, optimizer) and the
split is the same for all (``--split-seed``); only the training seed changes across
``--seeds``. One process keeps each dataset's decoded samples in memory for all its runs.
Writes ``OUT/<dataset>/<model>_s<seed>/`` run directories, ``OUT/summary.json`` and
``OUT/summary.md`` (test precision, recall and F1, mean and std over seeds).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from f2f.errors import InvalidParameterError
from f2f.paths import input_file, output_dir, output_file
from learn.models.registry import MODEL_NAMES
from learn.protocol import PAPER, ProtocolConfig, merge, run


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", nargs="+", help="f2f HDF5 files, one dataset each")
    parser.add_argument("--out", required=True)
    parser.add_argument("--models", nargs="+", default=["mfp", "fino", "paad", "cui"],
                        choices=MODEL_NAMES)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--max-samples", type=int, default=0)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=5e-5, help="Adam lr (paper: 5e-5)")
    parser.add_argument("--split-seed", type=int, default=0)
    parser.add_argument("--point-source", choices=["fk", "xyz"], default="fk")
    parser.add_argument("--combination", action="store_true",
                        help="also run on all --data files together (the paper's Combination)")
    parser.add_argument("--only-combination", action="store_true",
                        help="run on the files together only")
    parser.add_argument("--threads", type=int, default=0,
                        help="torch CPU threads (0: all cores; 1 is faster on a busy machine)")
    parser.add_argument("--merge", nargs="+", metavar="RUN_DIR",
                        help="only merge the summary.json of these protocol outputs (e.g. one "
                             "per process) into --out; trains nothing")
    parser.add_argument("--plot", type=Path, metavar="PNG",
                        help="also draw test F1 per dataset and model (with the paper's "
                             "Table II) to this PNG")
    parser.add_argument("--paper", action="store_true",
                        help="the paper's protocol: 50 epochs at 240x320 on all samples")


def main(args: argparse.Namespace) -> int:
    output_dir(args.out, "--out")
    if args.plot is not None:
        output_file(args.plot, "--plot", suffixes=(".png",), parent_must_exist=True)
    for path in args.data or []:
        input_file(path, "--data")
    for path in args.merge or []:
        if not Path(path).is_dir():
            raise InvalidParameterError(f"--merge {path} is not a protocol output directory")
    if args.merge:
        print(merge(args.merge, Path(args.out), args.plot))
        return 0
    if not args.data:
        raise InvalidParameterError("--data FILE [FILE ...] is required (or --merge DIR ...)")
    cfg = ProtocolConfig(
        models=tuple(args.models), seeds=tuple(args.seeds), epochs=args.epochs,
        height=args.height, width=args.width, max_samples=args.max_samples,
        batch_size=args.batch_size, lr=args.lr, split_seed=args.split_seed,
        point_source=args.point_source, combination=args.combination,
        only_combination=args.only_combination, threads=args.threads,
    )
    if args.paper:
        cfg = dataclasses.replace(cfg, **PAPER)
    print(run(cfg, list(args.data), Path(args.out), args.plot))
    return 0
