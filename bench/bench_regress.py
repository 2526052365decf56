"""The regress suite's run time and each check's false-alarm rate, measured.

Examples::

    f2f bench regress                                  # default suite: 8 reruns, 10 redraws
    f2f bench regress --reruns 20 --redraws 20 --json regress_fa.json
    f2f bench regress --suite my_suite.toml --reruns 5 --redraws 0

1. **Run time**: the suite's wall and CPU seconds (``--workers``).
2. **Reruns of an unchanged tree** (``--reruns``): every rerun compared with the first run as
   baseline. Hash and rate checks cannot fire (fixed seeds, identical bytes); the timing
   check's false alarms and the largest timing-ratio change per case are what this measures.
3. **Neutral changes** (``--redraws``): every case with a random fault is rerun with the
   fault's noise drawn from other streams (the same layouts, the same noise distribution: a
   change that leaves every failure rate as it was, as a refactor that consumes random
   numbers differently would). ``--trials`` resampled comparisons (each seed's baseline and
   run outcome drawn from two different redraws) give the failure-rate check's false-alarm
   rate at the suite's sample size and level, beside the exact bound.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from typing import Any

import numpy as np

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--suite", default="default")
    parser.add_argument("--reruns", type=int, default=8)
    parser.add_argument("--redraws", type=int, default=10)
    parser.add_argument("--trials", type=int, default=20000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json", default="", help="also write the figures here")


def redraw_outcomes(case: Any, redraws: int) -> np.ndarray:
    """(redraws, n_seeds) failure flags of ``case`` with its fault's noise from other streams
    (redraw 0 is the case as the suite runs it)."""
    import faults
    from bench.regress.env import single_threaded
    from bench.regress.runners import panda_config
    from sim.panda.episode import PandaSim

    sim = PandaSim(panda_config(case))
    base = faults.make_transform(case.fault, **case.fault_params())
    out = np.zeros((redraws, len(case.seeds)), dtype=bool)
    with single_threaded():
        for j in range(redraws):
            def transform(rgb: np.ndarray, rng: np.random.Generator, j: int = j) -> np.ndarray:
                if j == 0:
                    return base(rgb, rng)
                return base(rgb, np.random.default_rng([int(rng.integers(2**32)), j]))

            for i, seed in enumerate(case.seeds):
                out[j, i] = sim.run(seed, transform).failure
    return out


def resampled_false_alarms(flags: np.ndarray, alpha: float, trials: int,
                           rng: np.random.Generator) -> dict[str, float]:
    """Share of ``trials`` paired comparisons that alarm when each seed's baseline and run
    outcomes come from two different redraws (the null: nothing but the noise changed)."""
    from bench.regress import stats as S

    r, n = flags.shape
    alarms, changed = 0, 0
    for _ in range(trials):
        a = rng.integers(r, size=n)
        b = (a + rng.integers(1, r, size=n)) % r
        fa, fb = flags[a, np.arange(n)], flags[b, np.arange(n)]
        worse, better = int(np.sum(~fa & fb)), int(np.sum(fa & ~fb))
        changed += worse + better
        alarms += S.paired_p(worse, better) <= alpha
    return {"trials": trials, "alarms": alarms, "rate": alarms / trials,
            "mean_changed_seeds": changed / trials}


def main(args: argparse.Namespace) -> int:
    from bench.regress import compare, load_suite, run_suite
    from bench.regress import stats as S

    suite = load_suite(args.suite)
    out: dict[str, Any] = {"suite": suite.name, "workers": args.workers}
    t0 = time.perf_counter()
    first = run_suite(suite, workers=args.workers, progress=False)
    out["run"] = {"wall_s": first["wall_s"], "cpu_s": first["cpu_s"],
                  "renderer": first["env"]["gl"]["renderer"]}
    print(f"suite {suite.name!r}: {first['wall_s']:.1f} s wall, {first['cpu_s']:.1f} s CPU, "
          f"{args.workers} worker(s)")
    fails: dict[str, int] = {}
    changes: dict[str, list[float]] = {n: [] for n in first["cases"]}
    walls = []
    for i in range(args.reruns):
        run = run_suite(suite, workers=args.workers, progress=False)
        walls.append(run["wall_s"])
        rep = compare(run, first)
        for f in rep.findings:
            if f.status == "fail":
                fails[f.check] = fails.get(f.check, 0) + 1
        for n, c in run["cases"].items():
            changes[n].append(c["timing"]["ratio"] / first["cases"][n]["timing"]["ratio"] - 1)
        print(f"rerun {i + 1}/{args.reruns}: {rep.count('fail')} failed checks, "
              f"{run['wall_s']:.1f} s wall")
    out["reruns"] = {"n": args.reruns, "failed_checks": fails, "wall_s": walls,
                     "timing_change": {n: {"max": max(v), "min": min(v)}
                                       for n, v in changes.items() if v}}
    if changes and args.reruns:
        worst = max(max(v) for v in changes.values())
        print(f"timing ratio change over {args.reruns} reruns: largest rise {worst:+.1%} "
              f"(tolerance +{suite.checks.timing_tol:.0%}); failed checks {fails or 'none'}")
    alpha = suite.checks.rate_alpha / len(suite.cases)
    rng = np.random.default_rng(0)
    out["neutral"] = {}
    if args.redraws >= 2:
        import faults

        for case in suite.cases:
            if case.scene != "panda" or case.fault == "none" or not faults.spec(case.fault).random:
                continue
            flags = redraw_outcomes(case, args.redraws)
            fa = resampled_false_alarms(flags, alpha, args.trials, rng)
            fa.update(exact_bound=S.paired_size(len(case.seeds), alpha),
                      failure_rate=float(flags.mean()), redraws=args.redraws)
            out["neutral"][case.name] = fa
            print(f"{case.name}: failure rate {flags.mean():.1%} over {args.redraws} redraws; "
                  f"{fa['alarms']} alarms in {args.trials} resampled neutral changes "
                  f"({fa['rate']:.2e}; exact bound {fa['exact_bound']:.2e}; "
                  f"{fa['mean_changed_seeds']:.1f} seeds change outcome per change)")
    out["wall_s"] = time.perf_counter() - t0
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0
