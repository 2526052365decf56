"""The second paper's Figs. 7-8 from one command: introspection, learned failure response,
distance between interventions (issue 16).

Examples::

    f2f bench paper2 --scale small --out runs/paper2_small          # <= 15 min, 2 cores
    nice -n 10 f2f bench paper2 --scale medium --workers 3 --data-dir data/paper2 --out runs/m
    nice -n 10 f2f bench paper2 --scale full --workers 2 --data-dir data/paper2 \\
        --out runs/paper2_full                                       # hours; resumable
    f2f bench paper2 --scale full --backend ray --ray-address HEAD:6379 --data-dir data/p2 \\
        --out runs/paper2_full                                       # on a Ray cluster
    f2f bench paper2 --scale full --no-generate --data-dir data/paper2 --out runs/partial

Records flights on training and held-out forests and trains the introspection network on
the first; collects failures it triggers, each replayed with all four maneuvers, on
training and held-out forests; fits the response policies (the paper's SVM pair with the
Platt ratio, per-maneuver classifiers, contextual bandits; random, best constant and
oracle baselines) on the training failures and evaluates them on the held-out ones
(Fig. 7a); learns the reactive controller by DAgger; flies the reactive, deliberative,
deliberative + introspection (hover and wait) and deliberative + learned response systems
through the same held-out forests (Fig. 8, Fig. 7b). Writes ``OUT/report.md`` (the
paper's numbers beside ours, 95 % CIs, paired differences, the issue's checks),
``OUT/results.json``, ``fig7.png``, ``fig8.png``, ``regret.png``. Datasets and models go to
``--data-dir`` (default OUT/data) and are reused by their job keys; a killed run resumes.
``--no-generate`` uses only the failure files already complete there (a partial
collection: the report gives the counts). Every cache records the fingerprint of the source
that made it; one made by other source is reused with a warning and counted in the report
(``--refuse-stale``: refused; ``--refly-stale``: flights and the reactive controller made
again, the old files kept under ``stale/``).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import shlex
import sys
from pathlib import Path

from f2f.paths import output_dir

log = logging.getLogger(__name__)

OUTPUT_DIRS = ("out",)  # a run directory: a rerun into it resumes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scale", default="small", choices=("small", "medium", "full"))
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where datasets and models are made and reused (default OUT/data)")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes for data generation and flights (--backend local)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"),
                        help="where the datasets and flights are made: this machine's "
                        "processes, or a Ray cluster (bench/paper2/compute.py; nodes need f2f "
                        "installed and MUJOCO_GL set, no shared file system)")
    parser.add_argument("--ray-address", default=None,
                        help="the Ray cluster (--backend ray; default RAY_ADDRESS, else a "
                        "local Ray instance)")
    parser.add_argument("--no-generate", action="store_true",
                        help="generate no datasets (recorded flights, failures): use the "
                        "complete files in --data-dir (models and flights are still made)")
    parser.add_argument("--refly-stale", action="store_true",
                        help="fly again the cached Fig. 8 flights and train again the reactive "
                        "controller made by other (or unrecorded) source than this checkout's, "
                        "instead of reusing them; the old files are moved into a stale/ "
                        "folder beside them (the report counts stale caches either way)")
    parser.add_argument("--refuse-stale", action="store_true",
                        help="stop with an error naming them when a cache (dataset, trajectory "
                        "label file, reactive controller, flight) was made by other source than "
                        "this checkout's, "
                        "instead of reusing it with a warning (--refly-stale still makes "
                        "flights and the reactive controller again)")
    parser.add_argument("--situations", default="flight", choices=("flight", "stands"),
                        help="where low light and low texture hold: the whole flight, or "
                        "stands (discs of the forest, docs/forest.md \"Stands\"); another "
                        "set of datasets, models and flights")
    parser.add_argument("--no-progress", action="store_true")


def main(args: argparse.Namespace) -> int:
    from bench.paper2.compute import Compute
    from bench.paper2.pipeline import run
    from bench.paper2.scales import get_scale

    scale = dataclasses.replace(get_scale(args.scale), situations=args.situations)
    compute = Compute(args.workers, args.backend, args.ray_address)  # checked, one line
    if args.data_dir is not None:  # written into (datasets, models) as --out is
        output_dir(args.data_dir, "--data-dir")
    command = ("f2f bench paper2 " + " ".join(shlex.quote(a) for a in sys.argv[3:])
               if len(sys.argv) > 2 and sys.argv[1:3] == ["bench", "paper2"] else
               f"f2f bench paper2 --scale {args.scale} --out {args.out}")
    doc = run(scale, args.out, data_dir=args.data_dir, compute=compute,
              progress=not args.no_progress, command=command, generate=not args.no_generate,
              refly_stale=args.refly_stale, refuse_stale=args.refuse_stale)
    h = doc["header"]
    print(f"report: {args.out / 'report.md'} ({h['wall_s'] / 60:.1f} min wall, "
          f"{h['cpu_s'] / 60:.1f} min CPU{' of this process' if h['backend'] == 'ray' else ''})")
    return 0
