"""Inference time of MFP and each baseline, in one run: ms per batch of 64 at 240x320.

Examples::

    f2f bench models                         # CPU (+ CUDA when present), default protocol
    f2f bench models --batches 100 --baseline-batches 100     # the paper's protocol for all
    f2f bench models --compile --json bench_models.json

Protocol (paper Sec. IV-B): the mean time of one batch of 64 over 100 batches, after
warm-up, in ``torch.inference_mode``; random inputs of the real shapes (dense convolutions
cost the same on any content). MFP is measured in several forms that compute the same
function (eager NCHW, eager channels_last, TorchScript freeze + optimize_for_inference,
``learn.models.mfp_fast.FastMFP`` with torch's intra-op threads and with its batch-parallel
workers (kept), and torch.compile with ``--compile``); the baselines in channels_last with
the same batch-parallel executor (``learn.parallel``) on CPU, so both sides get the same
scheduling. On a 2-core CPU a baseline batch
takes seconds, so baselines are timed over ``--baseline-batches`` (default 5) there; the
report states the number timed for every row. Speed-ups are baseline / MFP (FastMFP) of the
same run and device.
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import logging
import os
import time
from collections.abc import Callable
from typing import Any

import torch

from learn.models import BASELINE_NAMES, build_model, example_inputs
from learn.models.mfp import MFP
from learn.models.mfp_fast import FastMFP, channels_last
from learn.parallel import batch_parallel
from learn.timing import time_batches

log = logging.getLogger(__name__)


def _bn_stats(model: torch.nn.Module, seed: int = 0) -> None:
    """Non-trivial BatchNorm statistics, as a trained model has (no effect on speed)."""
    g = torch.Generator().manual_seed(seed)
    for m in model.modules():
        if (isinstance(m, torch.nn.BatchNorm2d) and m.running_mean is not None
                and m.running_var is not None):
            m.running_mean.copy_(torch.rand(m.running_mean.shape, generator=g) - 0.5)
            m.running_var.copy_(torch.rand(m.running_var.shape, generator=g) + 0.5)


def mfp_variants(model: MFP, x: tuple[torch.Tensor, ...], compile_: bool
                 ) -> dict[str, Callable[[], Any]]:
    """Callables for each MFP form (same function, different scheduling)."""
    xc = tuple(channels_last(t) for t in x)
    out: dict[str, Callable[[], Any]] = {"eager_nchw": lambda: model(*x)}
    m_cl = copy.deepcopy(model).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    out["eager_channels_last"] = lambda: m_cl(*xc)
    with torch.inference_mode():
        traced = torch.jit.trace(copy.deepcopy(model), x, check_trace=False)
    jit = torch.jit.optimize_for_inference(torch.jit.freeze(traced))
    out["jit_freeze_optimize"] = lambda: jit(*x)
    fast_intra = FastMFP(model, parallel="intra")
    out["fast_intra_op"] = lambda: fast_intra(*xc)
    fast = FastMFP(model)
    out["fast (kept)"] = lambda: fast(*xc)
    if compile_:
        comp = torch.compile(copy.deepcopy(model), dynamic=False)
        out["torch_compile"] = lambda: comp(*xc)
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    torch.set_num_threads(args.threads if args.threads > 0 else (os.cpu_count() or 1))
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() and not args.cpu_only else [])
    fields = {"height": args.height, "width": args.width}
    rows: list[dict[str, Any]] = []
    for dev in devices:
        x = tuple(t.to(dev) for t in example_inputs(args.batch_size, args.height, args.width,
                                                       32, seed=0))
        mfp = build_model("mfp", fields).eval()
        _bn_stats(mfp)
        mfp = mfp.to(dev)
        assert isinstance(mfp, MFP)
        if dev == "cpu":
            variants = mfp_variants(mfp, x, args.compile)
        else:
            xc = tuple(channels_last(t) for t in x)
            m_cl = copy.deepcopy(mfp).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
            variants = {"eager_nchw": functools.partial(mfp, *x),
                        "eager_channels_last": functools.partial(m_cl, *xc)}
        for name, fn in variants.items():
            t0 = time.perf_counter()
            r = time_batches(fn, args.batches, warmup=3, budget_s=args.budget_s, device=dev)
            r.update(model="mfp", variant=name, wall_s=time.perf_counter() - t0,
                     load_average_1min=os.getloadavg()[0])
            rows.append(r)
            log.info("mfp %s %s: %.2f ms", name, dev, r["mean_ms"])
        n_base = args.baseline_batches if dev == "cpu" else args.batches
        for base in BASELINE_NAMES:
            m = build_model(base, fields).eval()
            _bn_stats(m)
            m = m.to(dev).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
            xc = tuple(channels_last(t) for t in x)
            if dev == "cpu":  # the same batch-parallel executor as the kept MFP form
                fn = functools.partial(batch_parallel, m, xc)
                variant = "channels_last batch-parallel"
            else:
                fn, variant = functools.partial(m, *xc), "eager_channels_last"
            r = time_batches(fn, n_base, warmup=1, budget_s=args.budget_s, device=dev)
            r.update(model=base, variant=variant,
                     load_average_1min=os.getloadavg()[0])
            rows.append(r)
            log.info("%s %s: %.2f ms", base, dev, r["mean_ms"])
    summary: dict[str, Any] = {"rows": rows, "batch_size": args.batch_size,
                               "load_average_1_5_15": list(os.getloadavg()),
                               "input": [args.height, args.width], "threads":
                               torch.get_num_threads(), "torch": torch.__version__}
    for dev in devices:
        ref = next(r for r in rows if r["device"] == dev and r["model"] == "mfp" and
                   r["variant"] == ("fast (kept)" if dev == "cpu" else "eager_nchw"))
        summary[f"speedup_{dev}"] = {r["model"]: r["mean_ms"] / ref["mean_ms"] for r in rows
                                     if r["device"] == dev and r["model"] != "mfp"}
    return summary


def format_rows(summary: dict[str, Any]) -> str:
    lines = [f"{'model':<6} {'variant':<22} {'device':<6} {'mean ms':>10} {'median':>9} "
             f"{'min':>9} {'batches':>8} {'load1':>6}"]
    for r in summary["rows"]:
        lines.append(f"{r['model']:<6} {r['variant']:<22} {r['device']:<6} {r['mean_ms']:>10.2f}"
                     f" {r['median_ms']:>9.2f} {r['min_ms']:>9.2f} {r['n_batches']:>8}"
                     f" {r.get('load_average_1min', float('nan')):>6.2f}")
    lines.append(f"load average (1, 5, 15 min) at the end: {summary['load_average_1_5_15']}")
    for k, v in summary.items():
        if k.startswith("speedup_"):
            lines.append(f"{k} (baseline / MFP): " +
                         ", ".join(f"{m} {s:.1f}x" for m, s in v.items()))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--batches", type=int, default=100, help="MFP batches (paper: 100)")
    parser.add_argument("--baseline-batches", type=int, default=5,
                        help="baseline batches on CPU (paper: 100; seconds each here)")
    parser.add_argument("--budget-s", type=float, default=300.0,
                        help="stop timing one row after this many seconds")
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--threads", type=int, default=0, help="0: all cores")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile")
    parser.add_argument("--cpu-only", action="store_true")
    parser.add_argument("--json", help="write the summary here")


def main(args: argparse.Namespace) -> int:
    summary = run(args)
    print(format_rows(summary))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0
