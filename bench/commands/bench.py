"""Benchmarks and paper tables.

Examples::

    f2f bench table1 blur.h5 noise.h5 --plot table1.png
    f2f bench episode --n 20
    f2f bench faults
    f2f bench --list

Each benchmark is a module ``bench/bench_<name>.py`` (or ``bench/<name>.py`` for tables)
exposing ``add_arguments(parser)`` and ``main(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil

import bench


def _available() -> list[str]:
    names = []
    for m in pkgutil.iter_modules(bench.__path__):
        if m.name.startswith("bench_"):
            names.append(m.name.removeprefix("bench_"))
        elif m.name.startswith("table"):
            names.append(m.name)
    return sorted(names)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", help=f"one of: {', '.join(_available())}")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="the benchmark's own options")
    parser.add_argument("--list", action="store_true", help="list the benchmarks")


def main(args: argparse.Namespace) -> int:
    from bench.cli import OneLineParser
    from f2f.errors import InvalidNameError

    names = _available()
    if args.list or not args.name:
        print("\n".join(names))
        return 0
    if args.name not in names:
        raise InvalidNameError(f"unknown benchmark {args.name!r}; available: {names}")
    mod_name = args.name if args.name.startswith("table") else f"bench_{args.name}"
    module = importlib.import_module(f"bench.{mod_name}")
    sub = OneLineParser(prog=f"f2f bench {args.name}", description=module.__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    module.add_arguments(sub)
    bench_args = sub.parse_args(args.rest)
    check_outputs(bench_args, dirs=getattr(module, "OUTPUT_DIRS", ()))
    return int(module.main(bench_args) or 0)


# A benchmark's output options, checked before it runs: (option, suffixes, its folder must
# exist). --out of bench generate is a dataset, whose folder a job creates.
OUTPUTS = {"plot": ((".png",), True), "json": ((".json",), True), "out": ((), False)}


def check_outputs(args: argparse.Namespace, dirs: tuple[str, ...] = ()) -> None:
    """Check every output file option a benchmark was given (see :data:`OUTPUTS`); the
    options a benchmark names in its ``OUTPUT_DIRS`` are run directories (an existing one
    is written into: a rerun resumes)."""
    from f2f.paths import output_dir, output_file

    for name, (suffixes, must_exist) in OUTPUTS.items():
        value = getattr(args, name, None)
        if value and name in dirs:
            output_dir(value, f"--{name}")
        elif value:
            output_file(value, f"--{name}", suffixes=suffixes, parent_must_exist=must_exist)
