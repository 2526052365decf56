"""Batch parallelism for CPU inference: one contiguous slice of the batch per worker thread,
each worker single-threaded (torch ops release the GIL). Rows are independent in inference,
so the result is the same as one call on the whole batch.

On a small shared CPU this beats torch's intra-op threads, which pay a fork/join per op:
measured at load 8 on 2 cores, 186 ms vs 2570 ms per MFP batch (docs/models.md).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import torch


@functools.lru_cache(maxsize=4)
def worker_pool(n: int) -> ThreadPoolExecutor:
    """``n`` worker threads, each with a single torch intra-op thread."""
    return ThreadPoolExecutor(n, thread_name_prefix="f2f-batch",
                              initializer=lambda: torch.set_num_threads(1))


def batch_parallel(fn: Callable[..., torch.Tensor], inputs: tuple[torch.Tensor, ...],
                   threads: int = 0) -> torch.Tensor:
    """``fn(*inputs)`` computed as ``cat([fn(*slice_i) ...])`` over ``threads`` workers
    (0: ``torch.get_num_threads()``), preserving grad / inference mode."""
    n = threads or torch.get_num_threads()
    b = inputs[0].shape[0]
    if n <= 1 or b < 2 or inputs[0].device.type != "cpu":
        return fn(*inputs)
    n = min(n, b)
    bounds = [round(i * b / n) for i in range(n + 1)]
    parts = [tuple(x[bounds[i]:bounds[i + 1]] for x in inputs) for i in range(n)]
    grad, inference = torch.is_grad_enabled(), torch.is_inference_mode_enabled()

    def run(p: tuple[torch.Tensor, ...]) -> torch.Tensor:
        with torch.inference_mode(inference), torch.set_grad_enabled(grad):
            return fn(*p)

    return torch.cat(list(worker_pool(n).map(run, parts)))
