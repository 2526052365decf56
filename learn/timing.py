"""Inference timing with the paper's protocol: the mean time of one batch of 64 over 100
batches (Sec. IV-B), after warm-up, with CUDA synchronized around each batch."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import torch


def time_batches(
    fn: Callable[[], Any],
    n_batches: int = 100,
    warmup: int = 3,
    budget_s: float | None = None,
    device: torch.device | str = "cpu",
) -> dict[str, Any]:
    """Run ``fn`` ``warmup`` times, then time up to ``n_batches`` calls.

    ``budget_s`` stops early once that much time is spent timing (at least 1 batch
    is timed); the result says how many batches were timed.
    """
    cuda = torch.device(device).type == "cuda"
    with torch.inference_mode():
        for _ in range(warmup):
            fn()
        if cuda:
            torch.cuda.synchronize()
        times: list[float] = []
        t_start = time.perf_counter()
        for _ in range(n_batches):
            t0 = time.perf_counter()
            fn()
            if cuda:
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t0)
            if budget_s is not None and time.perf_counter() - t_start > budget_s:
                break
    ms = [t * 1e3 for t in times]
    return {
        "mean_ms": statistics.fmean(ms),
        "median_ms": statistics.median(ms),
        "min_ms": min(ms),
        "std_ms": statistics.pstdev(ms) if len(ms) > 1 else 0.0,
        "n_batches": len(ms),
        "n_batches_requested": n_batches,
        "device": str(device),
    }
