"""Run a suite into a results document, and bless a results document as the new baseline.

    results = run_suite(load("default"), workers=2)
    write_json(results, "results.json")

The results document (JSON) holds, per case: the outcome of every seed, the failure rate with
its Wilson interval, content hashes of images and labels (per seed and per case), timings as
ratios to the in-run reference, and predictor scores when a predictor was given; and, for the
whole run: the environment (GL renderer, package versions; :mod:`bench.regress.env`), the
suite, the overrides, the git commit and thumbnails for comparisons across renderers.
A baseline is a results document that was blessed (``f2f regress bless``).
"""

from __future__ import annotations

import collections
import json
import logging
import math
import multiprocessing as mp
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from bench.regress import records as R
from bench.regress import stats as S
from bench.regress.env import env_key, environment, timing_key
from bench.regress.runners import TaskResult, cfg_json_key, config_json, run_task
from bench.regress.suite import Case, Suite, split_overrides
from f2f.errors import InvalidParameterError
from f2f.workers import exit_with_parent

log = logging.getLogger(__name__)

FORMAT = "f2f-regress/1"
PANDA_CHUNK = 12  # seeds per task


def _tasks(suite: Suite) -> list[tuple[Case, tuple[int, ...]]]:
    out = []
    for c in suite.cases:
        step = PANDA_CHUNK if c.scene == "panda" else 1
        out += [(c, c.seeds[i:i + step]) for i in range(0, len(c.seeds), step)]
    return out


def _execute(tasks: list[tuple[Case, tuple[int, ...]]], predictor: str | None, workers: int,
             progress: bool) -> list[TaskResult]:
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), desc="regress", unit="task", disable=not progress,
               leave=False)
    try:
        if workers <= 1:
            results = []
            for case, seeds in tasks:
                results.append(run_task(case, seeds, predictor))
                bar.update()
            return results
        # Spawned workers: never fork a process that holds GL contexts.
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                 initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(run_task, c, s, predictor) for c, s in tasks]
            for f in futures:
                f.add_done_callback(lambda _f: bar.update())
            return [f.result() for f in futures]
    finally:
        bar.close()


def _git_commit() -> str:
    from datagen.provenance import git_commit

    return git_commit()


def _case_result(case: Case, parts: list[TaskResult], level: float) -> dict[str, Any]:
    recs = [r for p in parts for r in p.records]
    ref_of = [p.ref_cpu_s for p in parts for _ in p.records]
    if case.scene == "forest":
        ref_of = [r["ref_cpu_s"] for r in recs]
    out: dict[str, Any] = {
        "scene": case.scene, "seeds": list(case.seeds), "overrides": list(case.overrides),
        "config_key": cfg_json_key(config_json(case)),
    }
    if case.scene == "panda":
        out.update(fault=case.fault, params=case.fault_params(), severity=case.severity,
                   profile=case.profile)
        k, n = sum(r["failed"] for r in recs), len(recs)
        out["counts"] = dict(collections.Counter(r["outcome"] for r in recs).most_common())
        unit = "episode"
    else:
        out.update(condition=case.condition, frames=case.frames, skip=case.skip)
        seqs = [[int(c) for c in r["failed_frames"]] for r in recs]
        k, n = sum(map(sum, seqs)), sum(map(len, seqs))
        out["rho"] = S.lag1_autocorrelation(seqs)
        out["n_eff"] = S.effective_n(n, out["rho"])
        unit = "frame"
    ci = S.wilson(k, n, level)
    out.update(k=int(k), n=int(n), rate=k / n if n else math.nan, ci=[ci.lo, ci.hi])
    out["hash"] = {"images": R.combine([r["img"] for r in recs]),
                   "labels": R.combine([r["lab"] for r in recs])}
    ratios = [r["cpu_s"] / ref for r, ref in zip(recs, ref_of)]
    out["timing"] = {"unit": unit, "cpu_s": statistics.median(r["cpu_s"] for r in recs),
                     "ratio": statistics.median(ratios)}
    if any("score" in r for r in recs):
        pc = [p.predictor_cpu_s for p in parts]
        refs = [p.ref_cpu_s for p in parts]
        out["predictor"] = {"cpu_s": statistics.median(pc),
                            "ratio": statistics.median(c / r for c, r in zip(pc, refs))}
    out["records"] = recs
    return out


def predictor_summary(cases: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """F1 (at 0.5) and ROC AUC of the predictor over every scored sample of the run."""
    from learn.metrics import binary_metrics

    y, s = [], []
    for c in cases.values():
        for r in c["records"]:
            if "score" in r:
                y.append(int(r["failed"]))
                s.append(r["score"])
    if not y:
        return None
    m = binary_metrics(y, s)
    return {k: m[k] for k in ("n", "n_positive", "f1", "roc_auc", "precision", "recall")}


def run_suite(suite: Suite, overrides: tuple[str, ...] = (), predictor: str | None = None,
              workers: int = 1, progress: bool = True) -> dict[str, Any]:
    """Run every case of ``suite``; ``overrides`` are ``--set`` items (scene-prefixed)."""
    if workers < 1:
        raise InvalidParameterError(f"--workers must be >= 1, got {workers}")
    per_scene = split_overrides(overrides)
    suite_cases = tuple(c.with_overrides(per_scene[c.scene]) for c in suite.cases)
    for c in suite_cases:
        config_json(c)  # a bad override fails before anything runs
    if predictor is not None:
        from bench.regress.predictor import load as load_predictor

        load_predictor(predictor)  # a bad spec fails before anything runs
    suite = Suite(suite.name, suite.description, suite_cases, suite.checks, suite.source,
                  suite.sha256)
    env = environment()
    t0, c0 = time.perf_counter(), time.process_time()
    parts = _execute(_tasks(suite), predictor, workers, progress)
    by_case: dict[str, list[TaskResult]] = collections.defaultdict(list)
    thumbs: dict[str, str] = {}
    for p in parts:
        by_case[p.case].append(p)
        thumbs.update(p.thumbs)
    cases = {c.name: _case_result(c, by_case[c.name], suite.checks.confidence)
             for c in suite.cases}
    return {
        "format": FORMAT,
        "suite": {"name": suite.name, "description": suite.description, "source": suite.source,
                  "sha256": suite.sha256, "checks": suite.checks.__dict__},
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "git_commit": _git_commit(),
        "env": env, "env_key": env_key(env), "timing_key": timing_key(env),
        "overrides": list(overrides), "predictor": predictor,
        "predictor_summary": predictor_summary(cases),
        "reference_cpu_s": statistics.median(p.ref_cpu_s for p in parts),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": sum(p.cpu_s for p in parts) if workers > 1 else time.process_time() - c0,
        "workers": workers,
        "cases": cases,
        "thumbs": dict(sorted(thumbs.items())),
    }


def write_json(doc: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``doc`` atomically (temp file, then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=False, allow_nan=True) + "\n")
    os.replace(tmp, p)
    return p


def read_json(path: str | os.PathLike[str], what: str = "baseline") -> dict[str, Any]:
    """A results document; errors say how to make one."""
    p = Path(path)
    if not p.is_file():
        raise InvalidParameterError(f"{what} {str(p)!r} does not exist; write one with "
                                    "`f2f regress bless --out FILE`")
    try:
        doc = json.loads(p.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise InvalidParameterError(f"{what} {str(p)!r} is not JSON ({e}); re-bless it") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InvalidParameterError(f"{what} {str(p)!r} is not an f2f regress document "
                                    f"(format {FORMAT}); re-bless it")
    return doc


def summary_text(doc: dict[str, Any]) -> str:
    """A few lines per run: wall and CPU time, each case's failure rate, hashes and timing."""
    lines = [f"suite {doc['suite']['name']!r}: {len(doc['cases'])} cases in {doc['wall_s']:.1f} s "
             f"wall ({doc['cpu_s']:.1f} s CPU, {doc['workers']} worker(s)); renderer "
             f"{doc['env']['gl'].get('renderer')!r}"]
    for name, c in doc["cases"].items():
        lo, hi = c["ci"]
        lines.append(f"  {name:<18} failure rate {100 * c['rate']:5.1f}% [{100 * lo:.1f}, "
                     f"{100 * hi:.1f}] ({c['k']}/{c['n']})  hash {c['hash']['images']}/"
                     f"{c['hash']['labels']}  {1000 * c['timing']['cpu_s']:.0f} ms CPU per "
                     f"{c['timing']['unit']}")
    ps = doc.get("predictor_summary")
    if ps:
        lines.append(f"  predictor {doc['predictor']!r}: F1 {ps['f1']:.3f}, ROC AUC "
                     f"{ps['roc_auc']:.3f} on {ps['n']} samples ({ps['n_positive']} failures)")
    return "\n".join(lines)


def false_alarm_table(suite: Suite) -> list[str]:
    """Each rate check's exact false-alarm rate (test size) at ``suite``'s sample sizes."""
    m = len(suite.cases)
    alpha = suite.checks.rate_alpha / m
    out = [f"suite {suite.name!r}: {m} cases; failure-rate check at {suite.checks.rate_alpha} "
           f"family-wise, {alpha:.4g} per case (one-sided, Bonferroni)"]
    total = 0.0
    for c in suite.cases:
        if c.scene == "panda":
            size = S.paired_size(len(c.seeds), alpha)
            un = S.unpaired_size(len(c.seeds), len(c.seeds), alpha)
            out.append(f"  {c.name:<18} {len(c.seeds)} seeds: paired exact test, size "
                       f"{size:.2e} (unpaired, when the seeds differ: {un:.2e})")
        else:
            n = len(c.seeds) * (c.frames - c.skip)
            size = S.unpaired_size(n, n, alpha)
            out.append(f"  {c.name:<18} {n} frames: unpaired exact test on the frames' "
                       f"effective sample size, size <= {alpha:.2e} ({size:.2e} at n = {n})")
            size = alpha
        total += size
    out.append(f"  whole suite: at most {total:.2e} when a change leaves every failure rate as "
               "it was; 0 on an unchanged tree (fixed seeds give identical outcomes)")
    return out
