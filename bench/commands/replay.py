"""Re-simulate rows of a Panda dataset from its stored seed and config; report whether the
bytes match.

Examples::

    f2f replay data/blur.h5 --index 17
    f2f replay data/blur.h5 --index 0 1 2 3 --json

The job is rebuilt from the file's ``config`` attribute alone (datagen/replay.py), each row
made again exactly as ``f2f generate`` made it, and every deterministic column (all but the
wall-clock timings) compared byte for byte. Exits 0 when every row matches, 1 when one
differs (the differing columns are named), 2 on bad input. Rows reproduce on the renderer
that wrote them: the ``versions`` attribute names it, and a different one is reported.
"""

from __future__ import annotations

import argparse
import json

from datagen.replay import replay_rows
from f2f.errors import InvalidParameterError
from f2f.paths import input_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="f2f HDF5 dataset (Panda)")
    parser.add_argument("--index", type=int, nargs="+", required=True, metavar="I",
                        help="row(s) to re-simulate")
    parser.add_argument("--json", action="store_true", help="print one JSON object per row")


def main(args: argparse.Namespace) -> int:
    path = input_file(args.file, "FILE")
    if len(set(args.index)) != len(args.index):
        raise InvalidParameterError(f"--index lists a row twice ({args.index}); name each once")
    rows, note = replay_rows(path, args.index)
    for r in rows:
        if args.json:
            print(json.dumps({"file": str(path), "index": r.index, "seed": r.seed,
                              "match": r.match, "compared": list(r.compared),
                              "differing": {d.name: [d.differing, d.size] for d in r.diffs},
                              "note": note}))
        elif r.match:
            print(f"MATCH  {path} row {r.index} (seed {r.seed}): all {len(r.compared)} "
                  "deterministic columns byte-identical")
        else:
            what = ", ".join(f"{d.name} ({d.differing} of {d.size} bytes)" for d in r.diffs)
            print(f"DIFFER {path} row {r.index} (seed {r.seed}): {len(r.diffs)} of "
                  f"{len(r.compared)} columns differ: {what}")
    if note and not args.json:
        print(f"note: {note}")
    return 0 if all(r.match for r in rows) else 1
