"""Run a case's seeds and record what they produced: outcomes, hashes, thumbnails, timings
and predictor scores.

A *task* is one case and a chunk of its seeds; it runs in one process (the caller's, or a
pool worker's) and returns plain JSON-able records, one per seed, in seed order. Every
sample is a pure function of (case config, seed), so chunking and workers change no byte.

Timings are process CPU seconds per sample (Panda: one episode; forest: one frame), each
divided by the reference workload measured in the same process just before and after the
chunk (:func:`bench.regress.env.reference_cpu_s`).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bench.regress import records as R
from bench.regress.env import reference_cpu_s, single_threaded
from bench.regress.suite import NO_FAULT, Case

WMAX = 512  # waypoint rows of a predictor row (episodes plan 70-170)
FOREST_THUMB_EVERY = 16  # a thumbnail of every 16th forest frame


def panda_config(case: Case) -> Any:
    """The case's PandaConfig: defaults, then its profile, then its overrides."""
    from sim.config import apply_overrides
    from sim.panda.config import PandaConfig, profile_overrides

    return apply_overrides(PandaConfig(), profile_overrides(case.profile) + case.overrides)


def forest_config(case: Case) -> Any:
    """The case's forest SimConfig: defaults, then its condition, then its overrides."""
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    return apply_overrides(condition(case.condition, SimConfig()), case.overrides).validate()


def config_json(case: Case) -> str:
    from sim.config import to_json

    return to_json(panda_config(case) if case.scene == "panda" else forest_config(case))


_SIMS: dict[str, Any] = {}  # resolved config JSON -> PandaSim (episodes reset everything)


def _panda_sim(cfg_json: str, case: Case) -> Any:
    """The process's simulator of this config, shared by every case that resolves to it."""
    from sim.panda.episode import PandaSim

    if cfg_json not in _SIMS:
        if len(_SIMS) >= 4:
            _SIMS.pop(next(iter(_SIMS)))
        _SIMS[cfg_json] = PandaSim(panda_config(case))
    return _SIMS[cfg_json]


@dataclass
class TaskResult:
    case: str
    records: list[dict[str, Any]]  # one per seed, in seed order
    thumbs: dict[str, str] = field(default_factory=dict)  # key -> base64 thumbnail
    ref_cpu_s: float = float("nan")  # the chunk's reference workload [CPU s]
    predictor_cpu_s: float = float("nan")  # per sample, over the chunk
    cpu_s: float = 0.0  # CPU seconds of the whole task (its process)


def _reference(samples: list[float]) -> float:
    samples.append(reference_cpu_s())
    return float(statistics.median(samples))


def _label_hash(res: Any) -> str:
    """What perception, planning and physics made of the images: the target mask, the
    detections, the plan, the measurements and the outcome."""
    from datagen.schema import detections_json

    h = R.Hasher().add(res.outcome.value).add(res.target_color).add(res.mask)
    for a in (res.pick_xyz, res.place_xyz, res.ik_targets, res.waypoints, res.waypoint_times,
              res.gripper_commands):
        h.add(np.asarray(a))
    m = res.measurements
    if m is not None:
        h.add(np.array([m.offset_xy, m.max_corner_radius, m.tilt_deg, m.lift_height,
                        m.cube_height, m.max_contact_force, float(m.on_cylinder)]))
        h.add("|".join(m.contact_pairs))
    h.add(detections_json(res)).add(str(res.info.get("reason", "")))
    return h.hexdigest()


def run_panda(case: Case, seeds: tuple[int, ...], predictor_spec: str | None = None
              ) -> TaskResult:
    """Episodes of ``case`` for ``seeds`` (and predictor scores of them when asked)."""
    cfg_json = config_json(case)
    sim = _panda_sim(cfg_json, case)
    transform = None
    params = case.fault_params()
    severity = math.nan if case.severity is None else float(case.severity)
    if case.fault != NO_FAULT:
        import faults

        transform = faults.make_transform(case.fault, **params)
    predictor = None
    if predictor_spec is not None and case.predictor:
        from bench.regress.predictor import load as load_predictor

        predictor = load_predictor(predictor_spec)
    refs: list[float] = []
    _reference(refs)
    out = TaskResult(case.name, [])
    key = cfg_json_key(cfg_json)
    rows: list[dict[str, Any]] = []
    pred_cpu = 0.0
    for i, seed in enumerate(seeds):
        c0 = time.process_time()
        res = sim.run(seed, transform)
        cpu = time.process_time() - c0
        img = R.Hasher().add(res.clean_rgb).add(res.faulty_rgb).add(res.depth)
        thumb_key = f"panda:{key}:{seed}"
        out.thumbs[thumb_key] = R.thumbnail(res.clean_rgb)
        # "img": what the camera delivered (clean, faulty RGB, depth); "lab": everything after.
        rec: dict[str, Any] = {
            "seed": int(seed), "outcome": res.outcome.value, "failed": bool(res.failure),
            "img": img.hexdigest(), "lab": _label_hash(res), "thumb": thumb_key,
            "pick": [round(float(v), 5) for v in res.pick_xyz],
            "place": [round(float(v), 5) for v in res.place_xyz],
            "cpu_s": cpu,
        }
        out.records.append(rec)
        if predictor is not None:
            from datagen.schema import make_row

            rows.append(make_row(res, outcome_clean=res.outcome, clean_rerun=False,
                                 fault_type=case.fault, fault_params=params,
                                 severity=severity, sample_index=i,
                                 wmax=WMAX, time_sample=0.0))
            if len(rows) == 16 or i == len(seeds) - 1:
                c0 = time.process_time()
                scores = predictor(rows, json.dumps({"panda": json.loads(cfg_json)}))
                pred_cpu += time.process_time() - c0
                for rec_, s in zip(out.records[len(out.records) - len(rows):], scores):
                    rec_["score"] = float(s)
                rows = []
    out.ref_cpu_s = _reference(refs)
    if predictor is not None:
        out.predictor_cpu_s = pred_cpu / max(len(seeds), 1)
    return out


def cfg_json_key(cfg_json: str) -> str:
    """12 hex digits naming a resolved config (thumbnail keys, results)."""
    import hashlib

    return hashlib.sha256(cfg_json.encode()).hexdigest()[:12]


def run_forest(case: Case, seed: int) -> TaskResult:
    """One short flight of ``case`` from forest ``seed`` (policy none: no maneuvers)."""
    from datagen.forest import frame_row, make_flight

    cfg = forest_config(case)
    key = cfg_json_key(config_json(case))
    refs: list[float] = []
    _reference(refs)
    route = case.frames / cfg.camera.fps * cfg.flight.speed + 10.0
    flight = make_flight(cfg, seed, route)  # with the condition's camera fault, if any
    img = R.Hasher()
    out = TaskResult(case.name, [])
    count = [0]

    def on_frame(obs: Any, _rec: Any) -> None:
        img.add(obs.image).add(obs.depth)
        if count[0] % FOREST_THUMB_EVERY == 0:
            out.thumbs[f"forest:{key}:{seed}:{count[0]}"] = R.thumbnail(obs.image)
        count[0] += 1

    flight.on_frame = on_frame
    cpu: list[float] = []
    try:
        for _ in range(case.frames):
            c0 = time.process_time()
            flight.step(None)
            cpu.append(time.process_time() - c0)
    finally:
        flight.close()
    lab = R.Hasher()
    keys = ("frame", "x", "y", "z", "yaw", "failed", "raw_failed", "reason", "rel_error",
            "coverage", "n_points", "primitive", "event")
    rows = [frame_row(r) for r in flight.log]
    for row in rows:
        lab.add(json.dumps([row.get(k) for k in keys]))
    failed = [int(bool(r["failed"])) for r in rows][case.skip:]
    out.records.append({
        "seed": int(seed), "img": img.hexdigest(), "lab": lab.hexdigest(),
        "failed_frames": "".join(str(f) for f in failed),
        "thumbs": sorted(out.thumbs), "cpu_s": float(statistics.median(cpu)),
        "distance": round(float(flight.stats.distance), 4),
    })
    out.ref_cpu_s = _reference(refs)
    return out


def run_task(case: Case, seeds: tuple[int, ...], predictor_spec: str | None) -> TaskResult:
    """Entry point of a task (picklable arguments: runs in a pool worker as well), with
    OpenCV and BLAS on one thread (:func:`bench.regress.env.single_threaded`)."""
    c0 = time.process_time()
    with single_threaded():
        out = _run_task(case, seeds, predictor_spec)
    out.cpu_s = time.process_time() - c0
    return out


def _run_task(case: Case, seeds: tuple[int, ...], predictor_spec: str | None) -> TaskResult:
    if case.scene == "panda":
        return run_panda(case, seeds, predictor_spec)
    results = [run_forest(case, s) for s in seeds]
    merged = TaskResult(case.name, [r for t in results for r in t.records])
    for t in results:
        merged.thumbs.update(t.thumbs)
    merged.ref_cpu_s = float(statistics.median([t.ref_cpu_s for t in results]))
    for t, rec in zip(results, merged.records):
        rec["ref_cpu_s"] = t.ref_cpu_s
    return merged
