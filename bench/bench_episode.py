"""Panda episode benchmark: whole-episode wall time, wrist render time, physics steps/s.

Examples::

    f2f bench episode                 # 20 episodes, 50 renders, 5000 physics steps
    f2f bench episode --n 50 --renders 100

Pin to one core for the "one core" figure: ``taskset -c 0 f2f bench episode``. Numbers are
medians (and p90) over the given counts, after one warm-up episode (renderer creation and
first-use costs are reported separately as ``setup``). The machine's load average is printed
too: wall times on a shared machine are only comparable at similar load.
"""

from __future__ import annotations

import argparse
import logging
import os
import time

import numpy as np
from tqdm import tqdm

from f2f import jsonio

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=20, help="episodes to time")
    parser.add_argument("--renders", type=int, default=50, help="wrist RGB renders to time")
    parser.add_argument("--steps", type=int, default=5000, help="physics steps to time")
    parser.add_argument("--json", default="", help="also write the figures to this JSON file")


def run(n: int = 20, renders: int = 50, steps: int = 5000) -> dict[str, float]:
    import mujoco

    from sim.panda.episode import PandaSim

    t0 = time.perf_counter()
    sim = PandaSim()
    setup = time.perf_counter() - t0
    sim.run(10_000)  # warm-up
    totals: list[float] = []
    cpu: list[float] = []
    phases: dict[str, list[float]] = {}
    outcomes: dict[str, int] = {}
    for seed in tqdm(range(n), desc="episodes", unit="ep"):
        c0 = time.process_time()
        r = sim.run(seed)
        cpu.append(time.process_time() - c0)
        totals.append(r.timings["total"])
        outcomes[r.outcome.value] = outcomes.get(r.outcome.value, 0) + 1
        for k, v in r.timings.items():
            phases.setdefault(k, []).append(v)
    sim.reset(0)
    rt, rcpu = [], []
    for _ in range(renders):
        t, c0 = time.perf_counter(), time.process_time()
        sim.cameras.wrist_rgb(sim.data)
        rt.append(time.perf_counter() - t)
        rcpu.append(time.process_time() - c0)
    dt = []
    for _ in range(max(1, renders // 5)):
        t = time.perf_counter()
        sim.cameras.wrist_depth(sim.data)
        dt.append(time.perf_counter() - t)
    sim.reset(0)
    t, c0 = time.perf_counter(), time.process_time()
    mujoco.mj_step(sim.model, sim.data, nstep=steps)
    sps = steps / (time.perf_counter() - t)
    sps_cpu = steps / (time.process_time() - c0)
    out = {
        "setup_s": setup,
        "episode_median_s": float(np.median(totals)),
        "episode_p90_s": float(np.percentile(totals, 90)),
        "episode_cpu_median_s": float(np.median(cpu)),  # process CPU time, all threads
        "wrist_rgb_median_ms": 1e3 * float(np.median(rt)),
        "wrist_rgb_cpu_median_ms": 1e3 * float(np.median(rcpu)),
        "wrist_depth_median_ms": 1e3 * float(np.median(dt)),
        "physics_steps_per_s": sps,
        "physics_steps_per_cpu_s": sps_cpu,
        "successes": float(outcomes.get("success", 0)),
        "episodes": float(n),
        "cpus_allowed": float(len(os.sched_getaffinity(0))),
        "load_average_1min": os.getloadavg()[0],  # other jobs on the machine inflate wall times
    }
    for k, vals in phases.items():
        out[f"phase_{k}_median_ms"] = 1e3 * float(np.median(vals))
    return out


def main(args: argparse.Namespace) -> int:
    res = run(args.n, args.renders, args.steps)
    width = max(len(k) for k in res)
    for k, v in res.items():
        print(f"{k:<{width}}  {v:10.3f}")
    if args.json:
        with open(args.json, "w") as f:
            jsonio.dump(res, f, indent=2)
    return 0
