"""Forest quadrotor throughput: simulated km per wall hour with the camera at 16 fps.

Examples::

    f2f bench forest                    # 30 s of flight, good light, no shadows
    f2f bench forest --seconds 60 --condition dark_shadows
    f2f bench forest --failure-table --seconds 8 --seeds 0 1   # failure rate per condition

Flies the planner (default depth: semidense; ``--set planner.depth_source=true``) with no
recovery maneuvers (policy none) and reports: simulated distance per wall-clock hour and
per CPU hour for one process, the per-stage split (every frame rendered in RGB
and true depth, post-processed, depth from motion, failure label, 78-primitive planning,
physics at 400 Hz), render ms per frame (RGB + depth), perception ms per frame (depth from
motion), and the rest. ``--failure-table`` instead measures the per-frame failure rate of
every condition (planner on true depth, so the route is the same whatever perception does)
and prints the Markdown table of docs/forest.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--condition", default="good")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--failure-table", action="store_true")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument(
        "--conditions",
        nargs="+",
        default=None,
        help="conditions for --failure-table (default: all, and every fault family)",
    )
    parser.add_argument("--skip", type=int, default=16, help="frames skipped at the start")
    parser.add_argument("--json", default="", help="also write the figures to this JSON file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override, e.g. planner.depth_source=true (repeatable)")


def throughput(condition_name: str, seed: int, seconds: float,
               sets: list[str] | None = None) -> dict[str, float]:
    """One process flying ``seconds`` of forest: km per wall hour and per CPU hour (the
    process's own CPU time: on a shared machine the wall clock measures the neighbours
    too) and the per-stage split [ms per frame]."""
    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    cfg = apply_overrides(condition(condition_name, SimConfig()), sets or [])
    fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
    n = int(seconds * cfg.camera.fps)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        fl.step(None, record=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = fl.stats
    fl.close()
    f = st.flight_frames or 1
    render, perc, obs = st.render_ms / f, st.perception_ms / f, st.observe_ms / f
    return dict(
        condition=condition_name,  # type: ignore[dict-item]
        depth_source=cfg.planner.depth_source,  # type: ignore[dict-item]
        frames=n,
        sim_s=n * fl.frame_dt,
        wall_s=wall,
        cpu_s=cpu,
        km_per_wall_hour=st.distance / 1000.0 / (wall / 3600.0),
        km_per_cpu_hour=st.distance / 1000.0 / (cpu / 3600.0),
        realtime_factor=n * fl.frame_dt / wall,
        frame_ms=wall / n * 1e3,
        render_ms=render,
        perception_ms=perc,
        map_and_labels_ms=obs - render - perc,  # illumination, map fusion, both labels
        plan_ms=st.plan_ms / f,
        physics_ms=st.physics_ms / f,
        interventions=st.interventions,
    )


def failure_rates(
    conditions: list[str], seeds: list[int], seconds: float, skip: int
) -> dict[str, dict[str, float]]:
    """Per-frame failure rate of each condition (planner on true depth)."""
    from tqdm import tqdm

    from datagen.forest import make_flight
    from sim.forest.config import SimConfig, condition

    out: dict[str, dict[str, float]] = {}
    for name in tqdm(conditions, desc="conditions", leave=False):
        flags, errs, covs = [], [], []
        for seed in seeds:
            cfg = condition(name, SimConfig())
            cfg = dataclasses.replace(
                cfg, planner=dataclasses.replace(cfg.planner, depth_source="true")
            )
            fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
            for k in range(skip + int(seconds * cfg.camera.fps)):
                obs = fl.step(None, record=False)
                if k >= skip:
                    flags.append(fl.monitor.since_fail <= cfg.failure.hold_frames)
                    errs.append(obs.label.rel_error)
                    covs.append(obs.label.coverage)
            fl.close()
        out[name] = dict(
            failure_rate=float(np.mean(flags)),
            median_rel_error=float(np.nanmedian(errs)) if np.isfinite(errs).any() else float("nan"),
            mean_coverage=float(np.mean(covs)),
            frames=len(flags),
        )
    return out


def main(args: argparse.Namespace) -> int:
    import faults
    from sim.forest.constants import CONDITIONS

    if args.failure_table:
        conds = args.conditions or [*CONDITIONS, *(f"fault:{n}" for n in faults.names())]
        res = failure_rates(conds, args.seeds, args.seconds, args.skip)
        print("| condition | failure rate | median rel. error | mean coverage | frames |")
        print("|---|---|---|---|---|")
        for name, r in res.items():
            print(
                f"| {name} | {r['failure_rate']:.2f} | {r['median_rel_error']:.3f} | "
                f"{r['mean_coverage']:.2f} | {r['frames']} |"
            )
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(res, fh, indent=1)
        return 0
    r = throughput(args.condition, args.seed, args.seconds, args.set)
    for k, v in r.items():
        print(f"{k:>18}: {v:.2f}" if isinstance(v, float) else f"{k:>18}: {v}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(r, fh, indent=1)
    return 0
