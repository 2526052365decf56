"""OMPL solve bounds: validity checks per second, a solve that spends its whole check budget,
and which bound ends the solves of real samples (issue 12: the same seed, the same bytes).

Examples::

    f2f bench planner                                      # checks/s, a budget-exhausting solve
    f2f bench planner --preset blur --n 300 --json blur.json            # + 300 samples' solves
    f2f bench planner --preset blur --n 300 --set planner.solve_time=1 --json blur_old.json
    f2f bench planner --compare blur_old.json blur.json    # rows that differ between two runs

``checks``: ``MotionPlanner._valid_state`` (``mj_kinematics`` + ``mj_collision`` on the
planning model) on uniform random joint states, the proxies placed at a real episode's
detections. ``exhaust``: an RRTConnect solve from the look pose to a goal that a slab in
joint 1's angle (declared invalid on top of the real check) cuts off, so no path exists and
only a bound ends it; its wall time and the checks it made. ``samples`` (``--n``): the rows of
``f2f generate``'s samples 0..n-1 (``--seed``, ``--preset``, ``--set`` as there), made in this
process by the job's own ``SampleMaker``, with every OMPL solve recorded: checks used, wall
time, whether a path was found and which bound ended it (``path``, ``budget``: more than
``max_validity_checks``, ``wall_clock``: ``solve_time`` elapsed first, ``other``: neither, e.g.
an invalid start). Each row is hashed without its ``time_sample`` column; ``--compare`` lists
the rows whose hashes or outcomes differ. The machine's load average is printed: wall times
on a shared machine are only comparable at similar load.

Measured on the project's 2-core machine (Mesa llvmpipe, no GPU), 2026-12-25, at load 1.5-10
(other sessions' jobs), with the code before issue 12's planner fix (1 s wall-clock bound)
and after it: docs/panda.md, "Solve bounds (issue 12): measured", holds the figures.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from f2f import jsonio

SLAB = 0.05  # [rad] half-width of the invalid slab in joint 1 (exhaust)
GOAL_SHIFT = 1.2  # [rad] the goal is the look pose with joint 1 turned by this


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checks", type=int, default=20_000, help="validity checks to time")
    parser.add_argument("--exhaust", type=int, default=3, help="budget-exhausting solves")
    parser.add_argument("--preset", default="blur")
    parser.add_argument("--n", type=int, default=0, help="samples whose solves to record")
    parser.add_argument("--seed", type=int, default=0, help="the job seed (f2f generate --seed)")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    parser.add_argument("--compare", type=Path, nargs=2, default=None, metavar="RUN.json",
                        help="list the rows that differ between two --json runs")


def _sim(overrides: tuple[str, ...]) -> Any:
    from datagen.sample import SampleMaker, make_spec

    spec = make_spec(scene="panda", preset="clean", n=1, seed=0, overrides=overrides)
    return SampleMaker(spec).sim


def checks_per_s(sim: Any, n: int, seed: int = 0) -> dict[str, float]:
    """``_valid_state`` calls per second on ``n`` uniform random states (world of ``seed``)."""
    from ompl import base as ob

    pl = sim.planner
    res = sim.run(seed)
    pl.set_world(res.detections)
    space = ob.RealVectorStateSpace(7)
    rng = np.random.default_rng(0)
    qs = rng.uniform(pl.lo, pl.hi, size=(n, 7))
    states = []
    for q in qs:
        s = space.allocState()
        for i in range(7):
            s[i] = float(q[i])
        states.append(s)
    t0 = time.perf_counter()
    valid = sum(pl._valid_state(s) for s in states)
    dt = time.perf_counter() - t0
    return {"checks": n, "wall_s": dt, "checks_per_s": n / dt, "us_per_check": 1e6 * dt / n,
            "valid_share": valid / n}


def exhaust(sim: Any, seed: int) -> dict[str, float | bool]:
    """One solve with no path (a slab in joint 1 cuts the goal off): what ends it, when."""
    pl = sim.planner
    pl.set_world({})
    goal = pl.look_q.copy()
    goal[0] += GOAL_SHIFT
    mid = pl.look_q[0] + GOAL_SHIFT / 2
    real = pl._valid_state

    def slab(s: Any) -> bool:
        ok = bool(real(s))
        return ok and bool(abs(s[0] - mid) > SLAB)

    assert pl.valid(goal), "goal in collision: change GOAL_SHIFT"
    pl._valid_state = slab
    try:
        c0, t0 = pl.n_checks, time.perf_counter()
        path = pl._solve(pl.look_q, goal, seed)
        dt, used = time.perf_counter() - t0, pl.n_checks - c0
    finally:
        del pl._valid_state
    return {"seed": seed, "solved": path is not None, "checks": used, "wall_s": dt,
            "checks_per_s": used / dt, "ended": _ended(pl, path is not None, used, dt)}


def _ended(pl: Any, solved: bool, used: int, wall: float) -> str:
    if solved:
        return "path"
    if used > pl.pcfg.max_validity_checks:
        return "budget"
    if wall >= pl.pcfg.solve_time:
        return "wall_clock"
    return "other"


def row_hash(row: dict[str, Any]) -> str:
    """sha256 of a dataset row's deterministic values (the wall-clock columns left out)."""
    from datagen import layout

    h = hashlib.sha256()
    for k in sorted(row):
        if k in (layout.TIMINGS, layout.TIME_SAMPLE):
            continue
        v = row[k]
        h.update(k.encode())
        if isinstance(v, np.ndarray | np.generic):
            a = np.ascontiguousarray(v)
            h.update(f"{a.dtype}{a.shape}".encode())
            h.update(a.tobytes())
        else:
            h.update(repr(v).encode())
    return h.hexdigest()


def samples(preset: str, n: int, seed: int, overrides: tuple[str, ...]) -> list[dict[str, Any]]:
    """The rows of samples 0..n-1 of the job, each with its solves and its row hash."""
    from datagen.sample import SampleMaker, make_spec

    spec = make_spec(scene="panda", preset=preset, n=n, seed=seed, overrides=overrides)
    maker = SampleMaker(spec)
    pl = maker.sim.planner
    solve = pl._solve
    log: list[dict[str, Any]] = []

    def recorded(q_start: np.ndarray, q_goal: np.ndarray, s: int) -> np.ndarray | None:
        c0, t0 = pl.n_checks, time.perf_counter()
        try:
            path = solve(q_start, q_goal, s)
        except Exception as e:
            log.append({"checks": pl.n_checks - c0, "wall_s": time.perf_counter() - t0,
                        "ended": f"raised:{type(e).__name__}"})
            raise
        dt, used = time.perf_counter() - t0, pl.n_checks - c0
        log.append({"checks": used, "wall_s": dt, "ended": _ended(pl, path is not None, used, dt)})
        return path

    pl._solve = recorded  # type: ignore[method-assign,assignment]
    run = maker.sim.run
    runs: list[dict[str, Any]] = []

    def recorded_run(*a: Any, **k: Any) -> Any:
        del log[:]
        r = run(*a, **k)
        runs.append({"outcome": r.outcome.value, "reason": str(r.info.get("reason", "")),
                     "solves": list(log)})
        return r

    maker.sim.run = recorded_run  # type: ignore[method-assign]
    rows = []
    for i in tqdm(range(n), desc="samples", unit="sample"):
        del runs[:]
        row = maker.make(i)
        rows.append({"i": i, "fault": str(row["fault_type"]), "outcome": runs[0]["outcome"],
                     "clean_rerun": bool(row["clean_rerun"]), "runs": list(runs),
                     "time_sample": float(row["time_sample"]), "hash": row_hash(row)})
    return rows


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    solves = [s for r in rows for run in r["runs"] for s in run["solves"]]
    ended: dict[str, int] = {}
    for s in solves:
        ended[s["ended"]] = ended.get(s["ended"], 0) + 1
    failing = [s for s in solves if s["ended"] != "path"]
    outcomes: dict[str, int] = {}
    for r in rows:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    return {
        "samples": len(rows), "episodes": sum(len(r["runs"]) for r in rows),
        "solves": len(solves), "ended": ended, "outcomes": outcomes,
        "solve_wall_s_median": float(np.median([s["wall_s"] for s in solves])) if solves else 0,
        "solve_wall_s_max": max((s["wall_s"] for s in solves), default=0.0),
        "solve_checks_max_with_path": max(
            (s["checks"] for s in solves if s["ended"] == "path"), default=0),
        "failing_solves": [{"i": r["i"], "run": k, "ended": s["ended"], "checks": s["checks"],
                            "wall_s": round(s["wall_s"], 3)}
                           for r in rows for k, run in enumerate(r["runs"])
                           for s in run["solves"] if s["ended"] != "path"],
        "failing_count": len(failing),
        "time_sample_mean_s": float(np.mean([r["time_sample"] for r in rows])) if rows else 0,
    }


def compare(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows whose hash differs between runs ``a`` and ``b`` (same job, same indices)."""
    out = []
    for ra, rb in zip(a, b):
        if ra["hash"] != rb["hash"]:
            out.append({"i": ra["i"], "fault": ra["fault"],
                        "a": [(x["outcome"], x["reason"], [s["ended"] for s in x["solves"]])
                              for x in ra["runs"]],
                        "b": [(x["outcome"], x["reason"], [s["ended"] for s in x["solves"]])
                              for x in rb["runs"]]})
    return out


def main(args: argparse.Namespace) -> int:
    if args.compare is not None:
        a, b = (json.loads(p.read_text()) for p in args.compare)
        diff = compare(a["rows"], b["rows"])
        print(f"{len(diff)} of {len(a['rows'])} rows differ ({args.compare[0].name} vs "
              f"{args.compare[1].name})")
        for d in diff:
            print(f"  row {d['i']} ({d['fault']}): {d['a']} -> {d['b']}")
        return 0
    overrides = tuple(args.overrides)
    figures: dict[str, Any] = {"load_avg": os.getloadavg(), "overrides": list(overrides)}
    sim = _sim(overrides)
    figures["solve_time"] = sim.planner.pcfg.solve_time
    figures["max_validity_checks"] = sim.planner.pcfg.max_validity_checks
    if args.checks:
        figures["checks"] = checks_per_s(sim, args.checks)
        print("validity checks:", figures["checks"])
    if args.exhaust:
        figures["exhaust"] = [exhaust(sim, s) for s in range(1, args.exhaust + 1)]
        for e in figures["exhaust"]:
            print("exhausting solve:", e)
    if args.n:
        c0, t0 = time.process_time(), time.perf_counter()
        rows = samples(args.preset, args.n, args.seed, overrides)
        figures["samples_cpu_s"] = time.process_time() - c0  # this process (one core)
        figures["samples_wall_s"] = time.perf_counter() - t0
        figures["preset"], figures["n"], figures["seed"] = args.preset, args.n, args.seed
        figures["summary"] = summary(rows)
        figures["rows"] = rows
        s = figures["summary"]
        print(f"{args.preset}: {s['samples']} samples, {s['episodes']} episodes, {s['solves']} "
              f"solves ended by {s['ended']}; outcomes {s['outcomes']}")
        print(f"  solve wall median {s['solve_wall_s_median']:.4f} s, max "
              f"{s['solve_wall_s_max']:.3f} s; most checks of a solve with a path "
              f"{s['solve_checks_max_with_path']}")
        for f in s["failing_solves"]:
            print("  failing solve:", f)
        print(f"  {figures['samples_cpu_s']:.1f} CPU-s, {figures['samples_wall_s']:.1f} s wall "
              f"({args.n / figures['samples_cpu_s']:.2f} samples per CPU-s)")
    figures["load_avg_end"] = os.getloadavg()
    print("load average", figures["load_avg"], "->", figures["load_avg_end"])
    if args.json:
        args.json.write_text(jsonio.dumps(figures, indent=1))
    return 0
