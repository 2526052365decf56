"""Inference time of MFP and each baseline, like for like: ms per batch of 64 at 240x320.

Examples::

    f2f bench models                           # CPU (+ CUDA when present)
    f2f bench models --batches 100 --budget-s 600        # the paper's 100 batches everywhere
    f2f bench models --compile --json bench_models.json  # also torch.compile every model
    f2f bench models --models mfp fino --forms eager optimised

Protocol (paper Sec. IV-B): the mean time of one batch of 64 after warm-up, in
``torch.inference_mode``, on random inputs of the real shapes (dense convolutions cost the
same on any content) and non-trivial BatchNorm statistics. Every model runs in the same
forms (``learn.inference``): ``eager`` (as built), ``eager_channels_last``, ``optimised``
(BatchNorm folded, channels_last, batch-parallel workers on CPU) and with ``--compile``
``compiled`` (torch.compile); ratios are taken only within one form and device, so eager is
compared with eager and optimised with optimised. MFP's own schedule ``FastMFP`` is timed
as an extra, MFP-only row and is never the denominator of a ratio. Every row times up to
``--batches`` batches and stops after ``--budget-s`` seconds (at least one), the same rule
for every model; the table says how many were timed. Each form's output is checked against
the eager output of the same weights (max abs difference in the table).
"""

from __future__ import annotations

import argparse
import functools
import logging
import os
import time
from collections.abc import Callable
from typing import Any

import torch

from f2f import jsonio
from f2f.errors import InvalidParameterError
from learn.inference import APPLIED, FORMS, inference_form
from learn.models import build_model, example_inputs
from learn.models.mfp import MFP
from learn.models.mfp_fast import FastMFP, channels_last
from learn.timing import time_batches

log = logging.getLogger(__name__)

DEFAULT_MODELS = ("mfp", "fino", "paad", "cui")
FAST_MFP = "fast_mfp (MFP-only)"


def _bn_stats(model: torch.nn.Module, seed: int = 0) -> None:
    """Non-trivial BatchNorm statistics, as a trained model has (no effect on speed)."""
    g = torch.Generator().manual_seed(seed)
    for m in model.modules():
        if (isinstance(m, torch.nn.BatchNorm2d) and m.running_mean is not None
                and m.running_var is not None):
            m.running_mean.copy_(torch.rand(m.running_mean.shape, generator=g) - 0.5)
            m.running_var.copy_(torch.rand(m.running_var.shape, generator=g) + 0.5)


def run(args: argparse.Namespace) -> dict[str, Any]:
    return time_forms(args.models, args.forms, batch_size=args.batch_size,
                      batches=args.batches, warmup=args.warmup, budget_s=args.budget_s,
                      height=args.height, width=args.width, threads=args.threads,
                      compile_=args.compile, fast_mfp=args.fast_mfp, cpu_only=args.cpu_only)


def time_forms(  # noqa: PLR0913
    models: list[str], forms: list[str], *, batch_size: int = 64, batches: int = 100,
    warmup: int = 1, budget_s: float = 60.0, height: int = 240, width: int = 320,
    threads: int = 0, compile_: bool = False, fast_mfp: bool = True, cpu_only: bool = False,
) -> dict[str, Any]:
    """Time every model in every form on CPU (and CUDA when present); the summary."""
    torch.set_num_threads(threads if threads > 0 else (os.cpu_count() or 1))
    cuda = torch.cuda.is_available() and not cpu_only
    devices = ["cpu"] + (["cuda"] if cuda else [])
    forms = [f for f in forms if f != "compiled"] + (["compiled"] if compile_ else [])
    bad = [f for f in forms if f not in FORMS]
    if bad:
        raise InvalidParameterError(f"unknown form(s) {bad}; choose from {list(FORMS)}")
    fields = {"height": height, "width": width}
    rows: list[dict[str, Any]] = []
    for dev in devices:
        x = tuple(t.to(dev) for t in example_inputs(batch_size, height, width, 32, seed=0))
        for name in models:
            torch.manual_seed(0)
            model = build_model(name, fields).eval()
            _bn_stats(model)
            model = model.to(dev)
            with torch.inference_mode():
                ref = model(*x)
            variants = [(f, f) for f in forms]
            if isinstance(model, MFP) and dev == "cpu" and fast_mfp:
                variants.append((FAST_MFP, "fast"))
            for label, form in variants:
                fn: Callable[[], Any]
                if form == "fast":
                    fast = FastMFP(model)  # type: ignore[arg-type]
                    fn = functools.partial(fast, *(channels_last(t) for t in x))
                else:
                    fn = inference_form(model, form, x)
                t0 = time.perf_counter()
                with torch.inference_mode():
                    diff = float((fn() - ref).abs().max())  # also the first warm-up
                r = time_batches(fn, batches, warmup=warmup, budget_s=budget_s, device=dev)
                r.update(model=name, form=label, applied=APPLIED.get(form, "MFP-only schedule"),
                         max_abs_diff=diff, wall_s=time.perf_counter() - t0,
                         load_average_1min=os.getloadavg()[0])
                rows.append(r)
                log.info("%s %s %s: %.2f ms (%d batches)", name, label, dev, r["mean_ms"],
                         r["n_batches"])
    return {
        "rows": rows, "batch_size": batch_size, "input": [height, width],
        "threads": torch.get_num_threads(), "torch": torch.__version__,
        "load_average_1_5_15": list(os.getloadavg()), "forms": forms,
        "cuda_device": torch.cuda.get_device_name() if cuda else None,
        "ratios": ratios(rows)}


def ratios(rows: list[dict[str, Any]], ref: str = "mfp") -> dict[str, dict[str, float]]:
    """``"device/form" -> model -> mean ms / the reference model's mean ms`` in that same
    device and form (like for like)."""
    out: dict[str, dict[str, float]] = {}
    for r in rows:
        if r["form"] == FAST_MFP:
            continue
        base = next((b for b in rows if b["model"] == ref and b["form"] == r["form"]
                     and b["device"] == r["device"]), None)
        if base is not None and r["model"] != ref:
            out.setdefault(f"{r['device']}/{r['form']}", {})[r["model"]] = (
                r["mean_ms"] / base["mean_ms"])
    return out


def format_rows(summary: dict[str, Any]) -> str:
    lines = [f"{'model':<14} {'form':<21} {'device':<6} {'mean ms':>10} {'median':>9} "
             f"{'min':>9} {'batches':>8} {'max|diff|':>10} {'load1':>6}"]
    for r in summary["rows"]:
        lines.append(f"{r['model']:<14} {r['form']:<21} {r['device']:<6} {r['mean_ms']:>10.2f}"
                     f" {r['median_ms']:>9.2f} {r['min_ms']:>9.2f} {r['n_batches']:>8}"
                     f" {r['max_abs_diff']:>10.1e} {r['load_average_1min']:>6.2f}")
    lines.append(f"load average (1, 5, 15 min) at the end: {summary['load_average_1_5_15']}")
    for key, v in summary["ratios"].items():
        lines.append(f"{key} (model / MFP, same form): " +
                     ", ".join(f"{m} {s:.1f}x" for m, s in v.items()))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS))
    parser.add_argument("--forms", nargs="+", default=[f for f in FORMS if f != "compiled"],
                        help=f"of {list(FORMS)}")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--batches", type=int, default=100, help="batches per row (paper: 100)")
    parser.add_argument("--warmup", type=int, default=1, help="untimed batches per row")
    parser.add_argument("--budget-s", type=float, default=60.0,
                        help="stop timing one row after this many seconds (>= 1 batch)")
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--threads", type=int, default=0, help="0: all cores")
    parser.add_argument("--compile", action="store_true", help="also torch.compile every model")
    parser.add_argument("--no-fast-mfp", dest="fast_mfp", action="store_false",
                        help="skip the MFP-only FastMFP row")
    parser.add_argument("--cpu-only", action="store_true")
    parser.add_argument("--json", help="write the summary here")


def main(args: argparse.Namespace) -> int:
    summary = run(args)
    print(format_rows(summary))
    if args.json:
        with open(args.json, "w") as f:
            jsonio.dump(summary, f, indent=2)
    return 0
