"""``f2f fly`` over many forests: serially, on a local process pool, or on Ray.

Each forest (seed) is flown by :func:`datagen.forest.fly` into a temporary folder inside a
worker; the worker returns the folder's files as bytes and this process writes them to
``out/seed_<seed>/``, so the local pool and Ray (whose workers may not share a disk) give
the same files as a serial run. A flight depends only on its config and seed, so the
per-forest logs are identical whatever the backend or worker count, except the wall-clock
columns (``render_ms``, ``perception_ms`` in frames.csv; ``wall_s``, ``*_ms`` and
``*_cpu_ms`` in summary.json), which measure the machine. ``out/summary.json`` gathers the
per-forest summaries and the distance between interventions
(:func:`sim.forest.metrics.distance_between_interventions`).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

from f2f import jsonio
from sim.forest.config import SimConfig

TIMING_COLUMNS = ("render_ms", "perception_ms")


def fly_one(cfg: SimConfig, seed: int, distance: float, policy: str, video: bool,
            max_frames: int, condition: str) -> dict[str, bytes]:
    """Fly forest ``seed``; the run folder's files (name -> bytes)."""
    from datagen.forest import fly, make_policy

    with tempfile.TemporaryDirectory(prefix="f2f-fly-") as tmp:
        fly(cfg, seed, distance, make_policy(policy), Path(tmp), video=video,
            max_frames=max_frames, condition=condition, policy_name=policy, progress=False)
        return {p.name: p.read_bytes() for p in Path(tmp).iterdir() if p.is_file()}


def _fly_job(job: tuple[Any, ...]) -> dict[str, bytes]:
    return fly_one(*job)


def _write(out: Path, seed: int, files: dict[str, bytes]) -> dict[str, Any]:
    d = out / f"seed_{seed}"
    d.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (d / name).write_bytes(data)
    return dict(json.loads(files["summary.json"]))


def fly_many(
    cfg: SimConfig,
    seeds: list[int],
    distance: float,
    policy: str,
    out: Path,
    *,
    workers: int = 1,
    backend: str = "local",
    video: bool = False,
    max_frames: int = 0,
    condition: str = "",
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Fly every seed; write ``out/seed_<seed>/`` and ``out/summary.json``; return the latter."""
    from datagen.forest import run_fields
    from datagen.tasks import pool_map
    from sim.forest.metrics import distance_between_interventions

    out.mkdir(parents=True, exist_ok=True)
    jobs = [(cfg, s, distance, policy, video, max_frames, condition) for s in seeds]
    summaries: dict[int, dict[str, Any]] = {}

    def keep(job: tuple[Any, ...], files: dict[str, bytes]) -> None:
        summaries[job[1]] = _write(out, job[1], files)  # as each forest lands

    pool_map(_fly_job, jobs, workers=1 if len(seeds) == 1 else workers, backend=backend,
             ray_address=ray_address, progress=True, desc="fly", unit="forest",
             on_result=keep)
    runs = [summaries[s] for s in seeds]
    est = distance_between_interventions(
        [r["distance"] for r in runs], [r["interventions"] for r in runs]
    )
    total = dict(
        seeds=seeds,
        **run_fields(cfg, condition, policy),
        distance=est.distance,  # flown in the forest (FlightStats.distance)
        outside_distance=sum(float(r.get("outside_distance", 0.0)) for r in runs),
        interventions=est.interventions,
        censored_runs=est.censored_runs,
        estimator="sum(distance in the forest) / sum(interventions), runs without one "
                  "censored",
        distance_between_interventions=est.mean,
        ci95_bootstrap_over_forests=list(est.ci_bootstrap),
        ci95_poisson=list(est.ci_poisson),
        runs=runs,
    )
    (out / "summary.json").write_text(jsonio.dumps(total, indent=1))
    return total
