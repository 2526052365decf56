"""Generate a FAULT-to-FAILURE dataset to HDF5 (layout: docs/dataset.md).

Examples::

    f2f generate --scene panda --preset blur --n 2000 --seed 0 --out data/blur.h5
    f2f generate --preset noise --n 2000 --seed 1 --workers 2 --out noise.h5
    f2f generate --preset combination --n 4000 --backend ray --out combination.h5
    f2f generate --preset clean --n 100 --out clean.h5 --set camera.look_height=0.55
    f2f generate --profile naive_rgb --preset blur --n 2000 --out data/blur_rgb.h5
    f2f generate --scene forest --preset introspection --n 48 --seed 1601 --out frames.h5
    f2f generate --scene forest --preset failures --introspection intro.pt --n 1000 \
        --seed 1603 --set sim.maneuver.probe_every=4 --out failures.h5

Sample i uses seed SeedSequence([S, i]).generate_state(1)[0], so the same
(preset, --seed, --n, --set ...) gives the same sample bytes on any worker count or backend.
Killed? Rerun the same command: finished samples are kept (OUT.shards/), the rest produced,
and OUT is written atomically at the end. A different job into the same OUT is refused:
pass --overwrite or choose another --out. Presets: blur, noise, combination, clean, and one
per further fault of faults/ (`f2f generate --list-presets`). The forest's presets
(`--scene forest --list-presets`): recorded flights for the introspection network, and
failures replayed with every maneuver (datagen/forest_jobs.py); its --set applies to
ForestDataConfig (sim.*, frames.*, failures.*).
"""

from __future__ import annotations

import argparse
import logging
import os
from typing import Any

from datagen.jobs import DEFAULT_SHARD_SIZE, run_job
from datagen.presets import presets
from datagen.sample import make_spec
from datagen.writer import COMPRESSIONS
from sim.panda.config import PROFILES
from sim.scenes import SCENES, check_scene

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
    parser.add_argument("--introspection", default="",
                        help="forest preset failures: the introspection model that triggers")


def main(args: argparse.Namespace) -> int:
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's import-time INFO line
    check_scene(args.scene)
    if args.list_presets:
        listed = presets().items() if args.scene == "panda" else _forest_presets().items()
        for name, p in listed:
            print(f"{name:<24} {getattr(p, 'description', p)}")
        return 0
    if args.out is None:
        from f2f.errors import InvalidParameterError

        raise InvalidParameterError("--out FILE.h5 is required")
    if args.scene == "forest":
        return _report(run_job(_forest_spec(args), args.out, workers=args.workers,
                               backend=args.backend, overwrite=args.overwrite,
                               progress=not args.no_progress, keep_shards=args.keep_shards,
                               shard_size=args.shard_size, ray_address=args.ray_address))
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
    return _report(res)


def _forest_presets() -> dict[str, str]:
    from datagen.forest_jobs import PRESETS

    return dict(PRESETS)


def _forest_spec(args: argparse.Namespace) -> Any:
    """The forest job; the introspection model's detector is built here (``datagen`` does
    not import ``learn``) as a picklable factory every worker calls once."""
    import functools

    from datagen.forest_jobs import make_forest_spec

    det = None
    if args.preset == "failures" and args.introspection:
        from learn.forest.introspection import load_detector

        det = functools.partial(load_detector, str(args.introspection))
    return make_forest_spec(preset=args.preset, n=args.n, seed=args.seed,
                            overrides=tuple(args.overrides), compression=args.compression,
                            introspection=str(args.introspection), detector=det)


def _report(res: Any) -> int:
    if res.produced == 0 and res.merge_s == 0.0:
        print(f"{res.out}: already complete ({res.n} samples); nothing to do")
        return 0
    print(f"{res.out}: {res.n} samples ({res.produced} produced now), "
          f"{res.samples_per_s:.2f} samples/s, {res.bytes_per_sample / 1e3:.0f} kB/sample, "
          f"{100 * res.write_share:.1f}% of the time writing")
    return 0
