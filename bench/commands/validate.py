"""Check a dataset file: schema, shapes, dtypes, counts, label consistency, readability.

Examples::

    f2f validate data/blur.h5
    f2f validate blur.h5 noise.h5 --quick      # skip reading every image chunk

Prints each problem found and exits 1 when there are any (0 when the file is sound). A file
that is not HDF5, is truncated or cannot be opened is reported as one clear error (exit 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datagen.errors import DatasetError
from datagen.validate import check_file
from f2f.errors import InvalidParameterError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", type=Path, help="dataset files to check")
    parser.add_argument("--quick", action="store_true",
                        help="do not read every image chunk (schema and labels only)")


def main(args: argparse.Namespace) -> int:
    for path in args.files:
        if path.is_dir():
            raise InvalidParameterError(f"{path} is a directory; name dataset files")
    status = 0
    for path in args.files:
        try:
            n, problems = check_file(path, quick=args.quick)
        except DatasetError as e:  # not checkable at all: an error line, like every command's
            print(f"f2f validate: error: {' '.join(str(e).split())}", file=sys.stderr)
            status = max(status, 2)
            continue
        if problems:
            print(f"FAIL {path}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
            status = max(status, 1)
        else:
            print(f"OK   {path}: {n} samples")
    return status
