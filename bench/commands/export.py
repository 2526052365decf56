"""Export a Panda dataset to Hugging Face datasets parquet or the LeRobot v3 layout.

Examples::

    f2f export hf data/blur.h5 --out out/blur_hf
    f2f export lerobot data/blur.h5 --out out/blur_lerobot --fps 10
    f2f export lerobot data/blur.h5 --out out/blur_lerobot_3 --limit 3   # first 3 episodes

``hf`` (pip install 'f2f[hf]'): every column as a ``datasets`` feature (images as lossless
PNG ``Image``, outcomes as ``ClassLabel``), one parquet file per split of the file's /mask,
a dataset card README.md built from the file's config and versions; read it with
``datasets.load_dataset(DIR)``. ``lerobot`` (pip install 'f2f[lerobot]'): one episode per
sample, re-simulated from its seed at ``--fps`` (it must divide the 100 Hz control rate):
joint state, commanded targets, wrist and overview images (PNG, lossless), per-frame fault
and label fields, a task string; episodes ordered train, validation, test. ``--out`` must be
a new (or empty) directory; it appears only when the export is complete. docs/export.md.
"""

from __future__ import annotations

import argparse

from f2f.errors import InvalidParameterError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("format", choices=("hf", "lerobot"), help="what to write")
    parser.add_argument("file", help="f2f HDF5 dataset (Panda)")
    parser.add_argument("--out", required=True, help="new output directory")
    parser.add_argument("--fps", type=int, default=10,
                        help="lerobot: frames per second of the re-simulated episodes")
    parser.add_argument("--limit", type=int, default=0,
                        help="lerobot: export only the first N episodes (0: all)")


def main(args: argparse.Namespace) -> int:
    if args.format == "hf":
        if args.fps != 10 or args.limit:
            raise InvalidParameterError("--fps and --limit apply to f2f export lerobot only")
        from datagen.export.hf import export_hf

        out = export_hf(args.file, args.out)
    else:
        from datagen.export.lerobot import export_lerobot

        out = export_lerobot(args.file, args.out, fps=args.fps, limit=args.limit)
    print(f"{out}: {args.format} export of {args.file}")
    return 0
