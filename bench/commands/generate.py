"""Generate a FAULT-to-FAILURE dataset to HDF5 (layout: docs/dataset.md).

Examples::

    f2f generate --scene panda --preset blur --n 2000 --seed 0 --out data/blur.h5
    f2f generate --preset noise --n 2000 --seed 1 --workers 2 --out noise.h5
    f2f generate --preset combination --n 4000 --backend ray --out combination.h5
    f2f generate --preset clean --n 100 --out clean.h5 --set camera.look_height=0.55
    f2f generate --profile naive_rgb --preset blur --n 2000 --out data/blur_rgb.h5
    f2f generate --profile naive_rgb --preset noise --print-config > noise.json
    f2f generate --config noise.json --n 4000 --seed 7 --out noise_big.h5
    f2f generate --config data/blur.h5 --seed 1 --out blur_seed1.h5   # another file's config
    f2f generate --scene forest --preset introspection --n 48 --seed 1601 --out frames.h5
    f2f generate --scene forest --preset failures --introspection intro.pt --n 1000 \
        --seed 1603 --set sim.maneuver.probe_every=4 --out failures.h5

Sample i uses seed SeedSequence([S, i]).generate_state(1)[0], so the same
(preset, --seed, --n, --set ...) gives the same sample bytes on any worker count or backend.
Killed? Rerun the same command: finished samples are kept (OUT.shards/), the rest produced,
and OUT is written atomically at the end, with the train/val/test index sets of
`f2f train`'s default split under /mask (datagen/splits.py). A different job into the
same OUT is refused: pass --overwrite or choose another --out. Presets: blur, noise,
combination, clean, motion (a wrist motion blur, not the paper's), and one per further
fault of faults/ (`f2f generate --list-presets`).
The forest's presets (`--scene forest --list-presets`): recorded flights for the
introspection network, and failures replayed with every maneuver (datagen/forest_jobs.py);
its --set applies to ForestDataConfig (sim.*, frames.*, failures.*).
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
from sim.panda.config import DEFAULT_PROFILE, PROFILES
from sim.scenes import SCENES, check_scene

log = logging.getLogger(__name__)


# Defaults of the job options that --config may set instead (an explicit flag wins over the
# file, the file over these).
DEFAULTS: dict[str, Any] = {"scene": "panda", "preset": "combination", "n": 100, "seed": 0,
                            "wmax": 256, "compression": "lzf", "counterfactual": "auto"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default=None,
                        help=f"simulator scene, one of {list(SCENES)} (default: panda)")
    parser.add_argument("--preset", default=None,
                        help="fault preset (see --list-presets; default: combination)")
    parser.add_argument("--n", type=int, default=None, help="number of samples (default: 100)")
    parser.add_argument("--seed", type=int, default=None, help="job seed (non-negative; 0)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="worker processes (local) / ignored by ray (default: all cores)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (ray backend)")
    parser.add_argument("--out", help="output HDF5 file")
    parser.add_argument("--config", default=None, metavar="FILE",
                        help="start from this configuration: a TOML/JSON file as --print-config "
                             "prints it, or an existing dataset (its stored config); flags "
                             "given beside it win, then --profile, then --set")
    parser.add_argument("--print-config", action="store_true",
                        help="print the job's whole configuration as JSON and exit (what the "
                             "dataset would store; feed it back with --config)")
    parser.add_argument("--profile", default=None, choices=sorted(PROFILES),
                        help="scene profile (sim/panda/config.py PROFILES): paper (the default) = "
                             "the paper's pipeline end to end with a real camera's image "
                             "(docs/dataset.md); calibrated = the earlier default, Table I "
                             "through lost detections; naive_rgb = blob-centroid detection; "
                             "paper_retry = paper with a low-confidence retry; "
                             "paper_unclipped = paper lit below the render's clip; none on "
                             "top of --config")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="PandaConfig override, e.g. camera.look_height=0.6 (repeatable)")
    parser.add_argument("--overwrite", action="store_true",
                        help="discard an existing OUT and its shards instead of resuming")
    parser.add_argument("--wmax", type=int, default=None,
                        help="waypoint rows stored per sample (default: 256)")
    parser.add_argument("--compression", default=None, choices=COMPRESSIONS,
                        help="HDF5 filter for images and arrays (docs/dataset.md: why lzf)")
    parser.add_argument("--counterfactual", default=None, choices=("auto", "always"),
                        help="auto (default): rerun the clean image only when its detections "
                             "differ")
    parser.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE,
                        help="samples per shard file at most")
    parser.add_argument("--keep-shards", action="store_true", help="keep OUT.shards/ after merge")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list-presets", action="store_true", help="list presets and exit")
    parser.add_argument("--introspection", default="",
                        help="forest preset failures: the introspection model that triggers")


def _resolve(args: argparse.Namespace) -> dict[str, Any] | None:
    """Fill the job options left unset from ``--config`` (returned), then :data:`DEFAULTS`."""
    doc = None
    if args.config is not None:
        from datagen.job_config import load_config
        from f2f.paths import input_file

        doc = load_config(input_file(args.config, "--config"))
        scene = doc["job"]["scene"]
        if args.scene is not None and args.scene != scene:
            from f2f.errors import InvalidParameterError

            raise InvalidParameterError(f"--scene {args.scene} but --config {args.config} is a "
                                        f"{scene} configuration; drop one of them")
        args.scene = scene
    job = doc["job"] if doc is not None else {}
    for key, default in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, job.get(key, default))
    if args.profile is None and doc is None:
        args.profile = DEFAULT_PROFILE
    return doc


def main(args: argparse.Namespace) -> int:
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's import-time INFO line
    if args.scene is not None:
        check_scene(args.scene)
    if args.list_presets:
        scene = args.scene or DEFAULTS["scene"]
        listed = presets().items() if scene == "panda" else _forest_presets().items()
        for name, p in listed:
            print(f"{name:<24} {getattr(p, 'description', p)}")
        return 0
    if args.out is None and not args.print_config:
        from f2f.errors import InvalidParameterError

        raise InvalidParameterError("--out FILE.h5 is required (or --print-config)")
    doc = _resolve(args)
    check_scene(args.scene)
    if args.scene == "forest":
        spec: Any = _forest_spec(args, doc)
    else:
        base = None
        if doc is not None:
            from datagen.job_config import scene_config
            from sim.panda.config import PandaConfig

            base = scene_config(doc, PandaConfig, args.config)
        spec = make_spec(
            scene=args.scene, preset=args.preset, n=args.n, seed=args.seed,
            overrides=tuple(args.overrides), wmax=args.wmax, compression=args.compression,
            counterfactual=args.counterfactual, profile=args.profile, base=base,
        )
    if args.print_config:
        import json

        from datagen.job_config import config_document

        print(json.dumps(config_document(spec), indent=2, sort_keys=True))
        return 0
    res = run_job(
        spec, args.out, workers=args.workers, backend=args.backend, overwrite=args.overwrite,
        progress=not args.no_progress, keep_shards=args.keep_shards,
        shard_size=args.shard_size, ray_address=args.ray_address,
    )
    return _report(res)


def _forest_presets() -> dict[str, str]:
    from datagen.forest_jobs import PRESETS

    return dict(PRESETS)


def _forest_spec(args: argparse.Namespace, doc: dict[str, Any] | None) -> Any:
    """The forest job; the introspection model's detector is built here (``datagen`` does
    not import ``learn``) as a picklable factory every worker calls once."""
    import functools

    from datagen.forest_jobs import ForestDataConfig, make_forest_spec

    det = None
    if args.preset == "failures" and args.introspection:
        from f2f.shipped import ShippedFile
        from learn.forest.introspection import load_shipped_detector

        # the model travels with the job: Ray nodes need no shared file system
        det = functools.partial(load_shipped_detector, ShippedFile.of(args.introspection))
    base = None
    if doc is not None:
        from datagen.job_config import scene_config

        base = scene_config(doc, ForestDataConfig, args.config)
    spec = make_forest_spec(preset=args.preset, n=args.n, seed=args.seed,
                            overrides=tuple(args.overrides), compression=args.compression,
                            introspection=str(args.introspection), detector=det, base=base)
    want = str((doc or {}).get("job", {}).get("introspection_sha256", "") or "")
    if want and spec.introspection_sha256 and want != spec.introspection_sha256:
        from f2f.errors import InvalidParameterError

        raise InvalidParameterError(
            f"--config {args.config} was generated with the introspection model of sha256 "
            f"{want[:12]}..., --introspection {args.introspection} is another model; pass "
            "the same model")
    return spec


def _report(res: Any) -> int:
    if res.produced == 0 and res.merge_s == 0.0:
        print(f"{res.out}: already complete ({res.n} samples); nothing to do")
        return 0
    print(f"{res.out}: {res.n} samples ({res.produced} produced now), "
          f"{res.samples_per_s:.2f} samples/s, {res.bytes_per_sample / 1e3:.0f} kB/sample, "
          f"{100 * res.write_share:.1f}% of the time writing")
    return 0
