"""The ``f2f`` command line: one console script, one subcommand per job.

Examples::

    f2f --help
    f2f view --scene panda --seed 0 --out panda.png
    f2f generate --scene panda --preset blur --n 200 --out blur.h5
    f2f validate blur.h5
    f2f replay blur.h5 --index 17
    f2f bench table1 blur.h5 noise.h5
    f2f train --model mfp --data combination.h5 --out runs/mfp
    f2f fly --seed 0 --distance 200 --out runs/fly
    f2f regress run --baseline baseline.json --junit report.xml

Each subcommand ``NAME`` lives in its own module ``bench/commands/NAME.py``, which exposes
``add_arguments(parser)`` and ``main(args) -> int`` and holds all of that command's argument
parsing (library modules parse no arguments); only the module of the command being run is
imported, so ``f2f --help`` is fast and one broken subsystem cannot break the others.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence
from typing import NoReturn

# name -> one-line help; the command's module is bench/commands/<name>.py
COMMANDS: dict[str, str] = {
    "view": "render a scene and its episode to PNG or MP4",
    "generate": "generate a FAULT-to-FAILURE dataset to HDF5",
    "validate": "check a dataset file's schema, counts and readability",
    "replay": "re-simulate dataset rows from their seed and config; do the bytes match?",
    "export": "export a dataset to Hugging Face datasets parquet or LeRobot v3",
    "train": "train a failure predictor or anomaly detector",
    "evaluate": "evaluate a checkpoint on a dataset",
    "predict": "run AEAD then MFP on one sample: proceed or terminate",
    "protocol": "train several models and seeds under one protocol; F1 summary and plot",
    "fly": "fly the forest quadrotor and log failures and recoveries",
    "response": "learn the forest's failure response from counterfactual maneuvers",
    "bench": "benchmarks and the paper's tables from generated data",
    "regress": "CI regression suite: run, compare with a baseline, bless one",
}


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage is one ``--help`` away)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def one_line(text: object) -> str:
    """``text`` with its whitespace runs (HDF5 messages hold newlines) collapsed to spaces."""
    return " ".join(str(text).split())


def _top_parser() -> argparse.ArgumentParser:
    lines = "\n".join(f"  {name:<10} {text}" for name, text in COMMANDS.items())
    return OneLineParser(
        prog="f2f",
        description="f2f: a MuJoCo suite for fault-to-failure prediction.",
        epilog=f"commands:\n{lines}\n\nRun `f2f <command> --help` for a command's options.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="f2f [-h] [-v] <command> [options]",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``f2f`` console script."""
    from f2f.errors import F2FError

    argv = list(sys.argv[1:] if argv is None else argv)
    top = _top_parser()
    top.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    top.add_argument("command", nargs="?", choices=sorted(COMMANDS), metavar="<command>")
    # Split at the command name so the subcommand parses its own options.
    idx = next((i for i, a in enumerate(argv) if a in COMMANDS), None)
    head, tail = (argv, []) if idx is None else (argv[: idx + 1], argv[idx + 1 :])
    ns = top.parse_args(head)
    if ns.command is None:
        top.print_help()
        return 0
    logging.basicConfig(
        level=logging.DEBUG if ns.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # "no OpenGL_accelerate" chatter
    text = COMMANDS[ns.command]
    module = importlib.import_module(f"bench.commands.{ns.command}")
    parser = OneLineParser(
        prog=f"f2f {ns.command}",
        description=(module.__doc__ or text),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    module.add_arguments(parser)
    args = parser.parse_args(tail)
    try:
        return int(module.main(args) or 0)
    except F2FError as e:
        print(f"f2f {ns.command}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # the environment refused (a disk, a permission): not a bug to trace
        print(f"f2f {ns.command}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"f2f {ns.command}: error: out of memory; use smaller inputs or a machine with "
              "more memory", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"f2f {ns.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
