"""The paper's predictor benchmark with statistics that hold up (Tables I-III, Fig. 6).

Examples::

    f2f bench paper1 --scale small --out runs/paper1_small          # <= 10 min, 2 cores
    nice -n 10 f2f bench paper1 --scale medium --out runs/paper1_medium --workers 2
    f2f bench paper1 --scale full --device cuda --out runs/paper1_full   # a GPU machine

Generates (or reuses by config hash, ``--data-dir``) the Blur and Noise datasets of the
default Panda pipeline, trains MFP, FINO-Net, PAAD (from scratch and with its frozen
backbone), Cui et al. and the four ablations and the AEAD under one protocol per scale
(``bench.paper1.scales``: input size, epochs, optimiser, split, selection rule, the same for
every model) over several folds of a stratified k-fold split and init seeds, and writes
``OUT/report.md`` (Tables I-III with the paper's numbers beside, 95 % CIs, paired bootstrap
and McNemar tests, the significance-aware ranking, calibration, reference rows, per-outcome
recall, the AEAD's ROC, like-for-like inference), its figures and ``OUT/results.json``.
A killed run resumes: finished datasets and training runs are reused.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
from pathlib import Path

from bench.paper1.scales import BLUR_PRESETS
from f2f.errors import InvalidParameterError

log = logging.getLogger(__name__)
OUTPUT_DIRS = ("out",)  # a run directory: a rerun into it resumes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scale", default="small", choices=("small", "medium", "full"))
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 ... (training)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where datasets are generated and reused (default OUT/data)")
    parser.add_argument("--workers", type=int, default=1,
                        help="training processes (CPU: 2 on 2 cores, each --threads 1)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per process")
    parser.add_argument("--profile", default=None,
                        help="Panda scene profile (default: the scale's, i.e. the default "
                             "pipeline)")
    parser.add_argument("--blur-preset", default=None, choices=BLUR_PRESETS,
                        help="the Blur dataset's preset: blur (the paper's box blur, the "
                             "default) or motion (a streak whose failures keep their plan "
                             "under the default pipeline, docs/dataset.md)")
    parser.add_argument("--datasets", nargs="+", default=(),
                        choices=("blur", "noise", "combination"),
                        help="run only these datasets (a partial run, e.g. to time a scale; "
                             "the report says so)")
    parser.add_argument("--folds", nargs="+", type=int, default=(),
                        help="run only these folds of the scale's split (a partial run)")
    parser.add_argument("--no-inference", action="store_true",
                        help="skip the inference-time table")
    parser.add_argument("--no-progress", action="store_true")


def main(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from bench.paper1.pipeline import run
    from bench.paper1.scales import get_scale, restrict

    scale = restrict(get_scale(args.scale), tuple(args.datasets), tuple(args.folds),
                     args.blur_preset)
    if args.profile is not None:
        scale = dataclasses.replace(scale, profile=args.profile)
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise InvalidParameterError(f"--device {args.device}: CUDA is not available here; "
                                    "use --device cpu")
    if args.workers < 1 or args.threads < 1:
        raise InvalidParameterError("--workers and --threads must be >= 1")
    command = "f2f bench paper1 " + " ".join(shlex.quote(a) for a in sys.argv[3:]) \
        if len(sys.argv) > 2 and sys.argv[1:3] == ["bench", "paper1"] else \
        f"f2f bench paper1 --scale {args.scale} --device {args.device} --out {args.out}"
    doc = run(scale, args.out, device=args.device, data_dir=args.data_dir,
              workers=args.workers, threads=args.threads, inference=not args.no_inference,
              progress=not args.no_progress, command=command)
    h = doc["header"]
    print(f"report: {args.out / 'report.md'} ({h['wall_s'] / 60:.1f} min wall, "
          f"{h['cpu_s'] / 60:.1f} min CPU)")
    return 0
