"""Generate a FAULT-to-FAILURE dataset to HDF5 (layout: docs/dataset.md).

Examples::

    f2f generate --scene panda --preset blur --n 2000 --seed 0 --out data/blur.h5
    f2f generate --preset noise --n 2000 --seed 1 --workers 2 --out noise.h5
    f2f generate --preset combination --n 4000 --backend ray --out combination.h5
    f2f generate --preset clean --n 100 --out clean.h5 --set camera.look_height=0.55
    f2f generate --profile naive_rgb --preset blur --n 2000 --out data/blur_rgb.h5

Sample i uses seed SeedSequence([S, i]).generate_state(1)[0], so the same
(preset, --seed, --n, --set ...) gives the same sample bytes on any worker count or backend.
Killed? Rerun the same command: finished samples are kept (OUT.shards/), the rest produced,
and OUT is written atomically at the end. A different job into the same OUT is refused:
pass --overwrite or choose another --out. Presets: blur, noise, combination, clean, and one
per further fault of faults/ (`f2f generate --list-presets`).
"""

from __future__ import annotations

import argparse
import logging
import os

from datagen.jobs import DEFAULT_SHARD_SIZE, run_job
from datagen.presets import presets
from datagen.sample import make_spec
from datagen.writer import COMPRESSIONS
from sim.panda.config import PROFILES
from sim.scenes import SCENES

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="panda", help=f"simulator scene, one of {list(SCENES)}")
    parser.add_argument("--preset", default="combination", help="fault preset (see --list-presets)")
    parser.add_argument("--n", type=int, default=100, help="number of samples")
    parser.add_argument("--seed", type=int, default=0, help="job seed (non-negative)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="worker processes (local) / ignored by ray (default: all cores)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (ray backend)")
    parser.add_argument("--out", help="output HDF5 file")
    parser.add_argument("--profile", default="calibrated", choices=sorted(PROFILES),
                        help="scene profile (sim/panda/config.py PROFILES): calibrated = the "
                             "paper's Table I; naive_rgb = blob-centroid detection, faults "
                             "move the grasp (the predictor benchmark's datasets)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="PandaConfig override, e.g. camera.look_height=0.6 (repeatable)")
    parser.add_argument("--overwrite", action="store_true",
                        help="discard an existing OUT and its shards instead of resuming")
    parser.add_argument("--wmax", type=int, default=256, help="waypoint rows stored per sample")
    parser.add_argument("--compression", default="lzf", choices=COMPRESSIONS,
                        help="HDF5 filter for images and arrays (docs/dataset.md: why lzf)")
    parser.add_argument("--counterfactual", default="auto", choices=("auto", "always"),
                        help="auto: rerun the clean image only when its detections differ")
    parser.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE,
                        help="samples per shard file at most")
    parser.add_argument("--keep-shards", action="store_true", help="keep OUT.shards/ after merge")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list-presets", action="store_true", help="list presets and exit")


def main(args: argparse.Namespace) -> int:
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's import-time INFO line
    if args.list_presets:
        for name, p in presets().items():
            print(f"{name:<24} {p.description}")
        return 0
    if args.out is None:
        from f2f.errors import InvalidParameterError

        raise InvalidParameterError("--out FILE.h5 is required")
    spec = make_spec(
        scene=args.scene, preset=args.preset, n=args.n, seed=args.seed,
        overrides=tuple(args.overrides), wmax=args.wmax, compression=args.compression,
        counterfactual=args.counterfactual, profile=args.profile,
    )
    res = run_job(
        spec, args.out, workers=args.workers, backend=args.backend, overwrite=args.overwrite,
        progress=not args.no_progress, keep_shards=args.keep_shards,
        shard_size=args.shard_size, ray_address=args.ray_address,
    )
    if res.produced == 0 and res.merge_s == 0.0:
        print(f"{res.out}: already complete ({res.n} samples); nothing to do")
        return 0
    print(f"{res.out}: {res.n} samples ({res.produced} produced now), "
          f"{res.samples_per_s:.2f} samples/s, {res.bytes_per_sample / 1e3:.0f} kB/sample, "
          f"{100 * res.write_share:.1f}% of the time writing")
    return 0
