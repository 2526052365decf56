"""Milliseconds per 480x640 RGB frame for every camera fault, on one CPU core.

Examples::

    f2f bench faults                       # every fault at severity 3, 30 repeats
    f2f bench faults --severity 5 --repeat 50
    f2f bench faults --all-severities --json faults_bench.json
    f2f bench faults --image frame.png     # time on a real rendered frame

OpenCV, BLAS/OpenMP and torch (if loaded) are limited to one thread. Each fault is called
through ``faults.apply`` (validation included) on the same frame with a fresh seeded
generator per call. "cold" is the first call, which also builds the fault's cached lookup
tables; "min" and "median" are over the warm repeats, as wall time and as CPU time of the
thread (on a shared machine the CPU time is the fair figure). The target is 5 ms per frame;
faults over it (CPU median) print the reason recorded in their spec (``FaultSpec.cost_note``).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

log = logging.getLogger(__name__)

TARGET_MS = 5.0


def _single_thread() -> None:
    cv2.setNumThreads(1)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover - optional
        pass
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def synthetic_frame(h: int = 480, w: int = 640, seed: int = 0) -> np.ndarray:
    """A rendered-looking RGB frame: shaded table, colored cubes and cylinders, mild noise."""
    rng = np.random.default_rng(seed)
    x = np.arange(w, dtype=np.float32)[None, :]
    img = np.empty((h, w, 3), np.float32)
    img[...] = (170, 150, 120)
    img *= (0.75 + 0.25 * x / w)[..., None]
    colors = [(220, 40, 40), (40, 200, 60), (40, 60, 220), (230, 220, 40)]
    for i, color in enumerate(colors):
        cx, cy = int(w * (0.2 + 0.2 * i)), int(h * (0.3 + 0.15 * (i % 2)))
        s = w // 16
        cv2.rectangle(img, (cx - s, cy - s), (cx + s, cy + s), color, -1)
        cv2.circle(img, (cx + s, cy + 2 * s), int(0.7 * s), [0.6 * c for c in color], -1)
    img += rng.normal(0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def time_fault(frame: np.ndarray, name: str, params: dict, repeat: int) -> dict[str, float]:
    """Wall and CPU milliseconds of ``faults.apply`` on ``frame``: cold, min and median.

    CPU time (``time.thread_time``) is what one core spends; on a shared machine wall time
    also counts waiting for the core, CPU time does not (cache contention still shows).
    """
    import faults

    def once(i: int) -> tuple[float, float]:
        rng = np.random.default_rng(i)
        w0, c0 = time.perf_counter(), time.thread_time()
        faults.apply(frame, name, rng=rng, **params)
        return (time.perf_counter() - w0) * 1e3, (time.thread_time() - c0) * 1e3

    cold = once(0)
    warm = np.array([once(i + 1) for i in range(repeat)])
    return {"cold_ms": cold[0], "min_ms": float(warm[:, 0].min()),
            "median_ms": float(np.median(warm[:, 0])), "cpu_min_ms": float(warm[:, 1].min()),
            "cpu_median_ms": float(np.median(warm[:, 1]))}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--severity", type=int, default=3, choices=range(1, 6),
                        help="severity whose parameters are timed (default 3)")
    parser.add_argument("--all-severities", action="store_true", help="time severities 1-5")
    parser.add_argument("--repeat", type=int, default=30, help="warm repeats per fault")
    parser.add_argument("--image", help="PNG/JPEG frame to time on (default: synthetic 480x640)")
    parser.add_argument("--only", nargs="*", help="fault names to time (default: all)")
    parser.add_argument("--json", help="write the results to this JSON file")


def main(args: argparse.Namespace) -> int:
    _single_thread()
    import faults

    if args.image:
        bgr = cv2.imread(args.image, cv2.IMREAD_COLOR)
        if bgr is None:
            from f2f.errors import InvalidParameterError

            raise InvalidParameterError(f"cannot read image {args.image!r}: give a PNG or JPEG")
        frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    else:
        frame = synthetic_frame()
    names = args.only or faults.names()
    severities = list(faults.SEVERITIES) if args.all_severities else [args.severity]
    rows: list[dict[str, Any]] = []
    print(f"frame {frame.shape[1]}x{frame.shape[0]} RGB, one thread, {args.repeat} repeats; "
          f"target {TARGET_MS:g} ms")
    print(f"{'':<22} {'wall ms':^26} {'cpu ms':^17}")
    print(f"{'fault':<18} {'sev':>3} {'cold':>8} {'min':>8} {'median':>8} {'min':>8} "
          f"{'median':>8}  params")
    for name in names:
        spec = faults.spec(name)
        for sev in severities:
            p = faults.params_for(name, sev)
            t = time_fault(frame, name, p, args.repeat)
            flag = "  *" if t["cpu_median_ms"] > TARGET_MS else ""
            print(f"{name:<18} {sev:>3} {t['cold_ms']:8.2f} {t['min_ms']:8.2f} "
                  f"{t['median_ms']:8.2f} {t['cpu_min_ms']:8.2f} {t['cpu_median_ms']:8.2f}  "
                  f"{json.dumps(p)}{flag}")
            rows.append({"fault": name, "severity": sev, "params": p, **t,
                         "cost_note": spec.cost_note})
    slow = sorted({str(r["fault"]) for r in rows if r["cpu_median_ms"] > TARGET_MS})
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"\nload average (1 min) {load:.2f} on {os.cpu_count()} cores: wall times include "
          "waiting for a core when it exceeds 1")
    if slow:
        print(f"* over {TARGET_MS:g} ms (CPU median):")
        for name in slow:
            note = faults.spec(name).cost_note or "no structural reason recorded (machine load?)"
            print(f"  {name}: {note}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"frame_shape": list(frame.shape), "repeat": args.repeat, "load": load,
                       "target_ms": TARGET_MS, "rows": rows}, f, indent=1)
        log.info("wrote %s", args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    sys.exit(main(p.parse_args()))
