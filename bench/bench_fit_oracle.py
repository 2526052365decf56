"""Fit the geometric oracle of ``f2f bench rules`` on calibration rows (:mod:`bench.fitted_oracle`).

Examples::

    f2f bench fit_oracle cal_motion_*.h5 --param-range length 8 40
    f2f bench fit_oracle cal_noise.h5 --name paper

The files must hold one fault family, generated under one simulator config, with sample
seeds in the calibration range 0-99,999 (refused otherwise); the model is stored under
``--name`` in ``--out`` beside the models already there.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from bench.fitted_oracle import DEFAULT_MODEL, DEFAULT_NAME

    parser.add_argument("files", nargs="+", type=Path, help="calibration Panda dataset files")
    parser.add_argument("--name", default=DEFAULT_NAME,
                        help="model name, e.g. the profile the files were generated under "
                             f"(default: {DEFAULT_NAME})")
    parser.add_argument("--C", type=float, default=1.0, dest="c_reg",
                        help="inverse L2 strength of the logistic regression")
    parser.add_argument("--param-range", nargs=3, metavar=("PARAM", "LO", "HI"), default=None,
                        help="drop rows whose fault parameter PARAM lies outside [LO, HI] (a "
                             "sweep file drew wider than the preset); rows of faults without "
                             "PARAM are kept")
    parser.add_argument("--out", type=Path, default=DEFAULT_MODEL,
                        help=f"models file (default: {DEFAULT_MODEL})")


def main(args: argparse.Namespace) -> int:
    from bench.fitted_oracle import fit_files

    print(fit_files(args.files, args.name, args.c_reg, args.param_range, args.out))
    return 0
