"""``f2f bench paper2`` end to end: data, introspection, policies, flights, the report.

    doc = run(get_scale("small"), Path("out/paper2"))

Steps (each reused when its inputs are unchanged, so a killed run resumes):

1. recorded flights on training and held-out forests (``f2f generate --scene forest
   --preset introspection``); the introspection model trained on the first
   (:mod:`learn.forest.introspection_fit`), evaluated once on the second;
2. failures triggered by that model, each replayed with all four maneuvers (``--preset
   failures``), on training and on held-out forests;
3. the response policies fitted on the training failures and evaluated on the held-out
   ones (:func:`learn.forest.response_eval.compare`, Fig. 7a's hand-flown analogue), the
   bandits' regret;
4. the reactive controller learned by DAgger on its own training forests;
5. every system of Fig. 8 flown through the same held-out forests
   (:mod:`learn.forest.systems`), and the in-flight recovery rates (Fig. 7b);
6. ``OUT/results.json``, ``OUT/report.md`` and the figures.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import pickle
import resource
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from bench.paper2 import data as D
from bench.paper2.compute import Compute, pool_map
from bench.paper2.scales import DAGGER_SEED, FIG8_SEED, Scale
from datagen.errors import DatasetError
from datagen.provenance import forest_fingerprint as fingerprint  # a cache kind's, once
from datagen.provenance import git_commit
from f2f.errors import InvalidParameterError
from f2f.shipped import ShippedFile

log = logging.getLogger(__name__)


def _cpu_seconds() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def base_config(scale: Scale) -> Any:
    from datagen.forest_jobs import ForestDataConfig
    from sim.config import apply_overrides

    return apply_overrides(ForestDataConfig(), scale.sim).sim


def resolved_sim(scale: Scale) -> str:
    """The simulator configuration every flight of ``scale`` flies, resolved (defaults and
    ``scale.sim``), as canonical JSON: part of the reactive controller's key and of every
    Fig. 8 flight's tag, so a changed simulator default (e.g. the 48 m forest) names new
    ones instead of reusing those flown under the old default."""
    from sim.config import to_dict

    d: dict[str, Any] = to_dict(base_config(scale))
    if scale.situations != "flight":  # the default's names are unchanged
        d = {"sim": d, "situations": scale.situations}
    return json.dumps(d, sort_keys=True)


def situations(job_seed: int, n: int, scale: Scale, mixture: str = "flight"
               ) -> list[tuple[int, Any]]:
    """(forest seed, situation) of ``n`` forests of a job seed (the datasets' seed rule)."""
    from datagen.forest_conditions import draw
    from datagen.sample import sample_seed

    base = base_config(scale)
    out = []
    for i in range(n):
        s = sample_seed(job_seed, i)
        out.append((s, draw(mixture, np.random.default_rng([s, 5]), base,
                            extent=scale.situations)))
    return out


# -- step 1: introspection ------------------------------------------------------------------
def introspection_step(scale: Scale, data_dir: Path, compute: Compute, progress: bool,
                       generate: bool, refuse_stale: bool = False
                       ) -> tuple[dict[str, D.DataFile], Path, dict[str, Any]]:
    from learn.forest.introspection import Introspector
    from learn.forest.introspection_fit import evaluate, read_frames

    files: dict[str, D.DataFile] = {}
    for role, spec in D.frames_specs(scale).items():
        # flown now: the trajectory labels come with the flights, into the folder
        # trajectory_step reads them from (it flies only the flights whose labels are not
        # there, e.g. a file resumed across a source change: another ident). Not on Ray: a
        # node writes no file (the driver's folder is not its), so they are flown again.
        if compute.backend == "local":
            spec = dataclasses.replace(spec,
                                       trajectory_dir=str(trajectory_dir(data_dir, spec)))
        f = D.ensure(role, spec, data_dir, compute, progress, generate)
        if f is None:
            raise DatasetError(f"{role}: {D.file_for(data_dir, spec)} is missing; run without "
                               "--no-generate to generate it")
        files[role] = f
    check_sources("frames", [(f.path.name, f.source) for f in files.values()],
                  refuse_stale, "recorded-flight files")
    model, fit_info, reused = D.ensure_introspector(scale, files["frames_train"], data_dir,
                                                    progress=progress)
    ev_path = model.with_name(model.stem + f"_eval_{files['frames_test'].ident}.json")
    if ev_path.is_file():
        ev = D.read_json(ev_path)
    else:
        ev = evaluate(Introspector.load(model), read_frames([files["frames_test"].path]))
        D.write_json(ev_path, ev, default=float)
    return files, model, {"fit": fit_info, "eval": ev, "model": str(model),
                          "model_sha256": D.sha_prefix(model), "reused": reused}


def trajectory_dir(data_dir: Path, spec: Any) -> Path:
    """The folder :func:`trajectory_step` reads the trajectory labels of ``spec``'s
    recorded-flight file from when the file is generated now: named by its
    ``DataFile.ident`` then (its key and this checkout's source, which it records)."""
    return data_dir / f"trajectory_{D.key_hash(spec)}-{fingerprint('frames')}"


def _traj_one(job: tuple[np.ndarray, int, Any, str]) -> tuple[np.ndarray, str]:
    """Worker (any node): the trajectory label of the recorded flight over forest ``seed``
    whose stored thumbnails are ``images``, made by job ``spec``; with the fingerprint of
    the source that flew it."""
    from datagen.forest_frames import trajectory_labels

    images, seed, spec, _ = job
    return (trajectory_labels(seed, spec.config.frames, spec.config.sim, images),
            fingerprint("trajectory"))


def _save_labels(job: tuple[np.ndarray, int, Any, str], res: tuple[np.ndarray, str]) -> None:
    """In the driver, as each re-flight finishes: its labels to the job's ``.npy``."""
    from datagen.forest_frames import save_trajectory_labels

    save_trajectory_labels(Path(job[3]), *res)


def _load_labels(path: Path) -> np.ndarray:
    """One flight's saved trajectory labels; a damaged file is refused in one line."""
    try:
        return np.load(path)
    except (ValueError, EOFError, OSError) as e:
        raise DatasetError(f"{path} is not a readable label file ({e}); move or delete it "
                           "and rerun: the benchmark flies that flight again") from None


def trajectory_step(scale: Scale, files: dict[str, D.DataFile], model: Path, data_dir: Path,
                    compute: Compute, progress: bool, refuse_stale: bool = False
                    ) -> dict[str, Any]:
    """The trajectory-labelling label on the recorded flights (issue 16: the introspection
    ROC-AUC for it): one ``.npy`` per flight under ``data_dir/trajectory_<file ident>/`` (a
    rerun reuses them), written with the flight when the recorded-flight file was generated
    by :func:`introspection_step` (:func:`trajectory_dir`), else made here by flying the
    recorded flight again with the label on (checked frame for frame against the stored
    thumbnails); then the model's failure score
    and an fc7 SVM fitted to this label on the training flights, scored on the held-out
    ones (:func:`learn.forest.introspection_fit.evaluate_label`), and that SVM's decision
    averaged causally over a window chosen on the calibration forests (``"smoothed"``, the
    row issue 16's check reads; cached as ``trajectory_smoothed_<key>.json``). Each label
    file's sidecar ``<seed>.source.json`` records the source it was flown by; the reused ones
    made by other source are counted (``"source"``), or refused with ``refuse_stale``."""
    import h5py

    from datagen import forest_layout as FL
    from datagen.layout import SAMPLES
    from learn.forest.introspection import Introspector
    from learn.forest.introspection_fit import evaluate_label, read_frames

    specs = D.frames_specs(scale)
    roles = ("frames_test", "frames_train")
    jobs, paths = [], {}
    for role in roles:
        f = files[role]
        d = data_dir / f"trajectory_{f.ident}"
        d.mkdir(parents=True, exist_ok=True)
        with h5py.File(f.path, "r") as h:
            seeds = [int(x) for x in h[SAMPLES][FL.SEED][:]]
            paths[role] = [d / f"{s}.npy" for s in seeds]
            # the thumbnails travel with the job (~5 MB a flight): no shared file system
            jobs += [(h[SAMPLES][FL.IMAGES][i], s, specs[role], str(p))
                     for i, (s, p) in enumerate(zip(seeds, paths[role])) if not p.is_file()]
    check_sources("trajectory", [(f"{p.parent.name}/{p.name}", sidecar_source(p))
                                   for r in roles for p in paths[r] if p.is_file()],
                  refuse_stale, "reused trajectory-label files")
    t0, c0 = time.perf_counter(), _cpu_seconds()
    if jobs:
        log.info("trajectory label: flying %d recorded flights again", len(jobs))
        pool_map(_traj_one, jobs, compute, progress, "trajectory label", _save_labels)
    labels = {r: np.concatenate([_load_labels(p) for p in paths[r]]) for r in roles}
    intro = Introspector.load(model)
    test = read_frames([files["frames_test"].path])
    train = read_frames([files["frames_train"].path])
    for r, fr in (("frames_test", test), ("frames_train", train)):
        if len(labels[r]) != len(fr.images):
            raise DatasetError(f"{r}: {len(labels[r])} trajectory labels for "
                               f"{len(fr.images)} frames; delete {paths[r][0].parent} and rerun")
    # the declared row (issue 16's check): the fc7 SVM's decision averaged causally over a
    # window chosen on the calibration forests; its fit is cached by key like the models
    from learn.forest.smoothing import WINDOWS, SmoothedScore

    key = json.dumps({"model": D.sha_prefix(model), "frames": files["frames_train"].path.name,
                      "trajectory": files["frames_train"].ident, "windows": list(WINDOWS),
                      "C": 0.01, "cal_frac": 0.2, "seed": 0}, sort_keys=True)
    sm_path = data_dir / f"trajectory_smoothed_{hashlib.sha256(key.encode()).hexdigest()[:12]}.json"
    cached = (SmoothedScore.from_dict(D.read_json(sm_path))
              if sm_path.is_file() else None)
    res = evaluate_label(intro, test, labels["frames_test"], train, labels["frames_train"],
                         windows=WINDOWS, smoothed=cached)
    if cached is None and "smoothed" in res:
        D.write_json(sm_path, res["smoothed"]["score"])
    if "smoothed" in res:
        res["smoothed"]["model"] = str(sm_path)
    if "score" in res.get("svm", {}):
        res["trigger_file"] = str(trajectory_trigger(res["svm"]["score"], key, data_dir))
    res["joint"] = joint_introspector(scale, files, train, test, labels, data_dir, progress)
    res["flown_again"] = {"flights": len(jobs), "wall_s": time.perf_counter() - t0,
                          "cpu_s_parent": _cpu_seconds() - c0}
    # the reused label files' sources and the ones flown now (this checkout's)
    res["source"] = source_count("trajectory", [
        (f"{p.parent.name}/{p.name}", sidecar_source(p)) for r in roles for p in paths[r]])
    y = labels["frames_train"]  # NaN: a frame that planned nothing
    res["train_failure_rate"] = float(np.nanmean(y)) if np.isfinite(y).any() else None
    return res


def trajectory_trigger(score: dict[str, Any], key: str, data_dir: Path) -> Path:
    """The trajectory-label trigger of the ``*_trajectory`` Fig. 8 systems
    (:data:`learn.forest.systems.TRIGGERED`), written once and reused by its key: the per-frame
    fc7 SVM fitted to the trajectory label on the training forests, Platt-scaled, its
    threshold the best F1 on the calibration forests (``LinearScore.fit``'s operating point,
    the rule the depth-label trigger of the introspection model was chosen by; issue 16's
    Fig. 8 variant). A flight's tag hashes this file."""
    path = data_dir / ("trajectory_trigger_"
                       f"{hashlib.sha256((key + '|per_frame').encode()).hexdigest()[:12]}.json")
    if not path.is_file():
        D.write_json(path, {"label": "trajectory", "kind": "per-frame fc7 SVM, best-F1 "
                            "threshold on the calibration forests", "score": score})
    return path


def load_trigger(path: Path) -> Any:
    """The :class:`~learn.forest.introspection.LinearScore` of a trigger file
    (:func:`trajectory_trigger`); a damaged one is refused in one line."""
    from learn.forest.introspection import LinearScore

    try:
        return LinearScore.from_dict(D.read_json(path)["score"])
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(f"{path} is not a trigger file ({type(e).__name__}: {e}); move or "
                           "delete it and rerun: the benchmark writes it again") from None


def joint_introspector(scale: Scale, files: dict[str, D.DataFile], train: Any, test: Any,
                       labels: dict[str, np.ndarray], data_dir: Path,
                       progress: bool = True) -> dict[str, Any]:
    """The introspection network trained on both labels (the depth-quality label and the
    trajectory label: two heads, one SVM each, the same protocol and size as the collection's
    model, which is trained on the depth label alone), evaluated once on the held-out
    flights; its file is reused by its key."""
    from learn.forest.introspection import Introspector
    from learn.forest.introspection_fit import evaluate, fit_introspector

    cfg, tc = D.intro_configs(scale)
    cfg = dataclasses.replace(cfg, labels=(*cfg.labels, "trajectory"))
    key = json.dumps({"frames": files["frames_train"].path.name,
                      "trajectory": files["frames_train"].ident, "net": dataclasses.asdict(cfg),
                      "train": dataclasses.asdict(tc)}, sort_keys=True)
    path = data_dir / f"introspection_joint_{hashlib.sha256(key.encode()).hexdigest()[:12]}.pt"
    info_path = path.with_suffix(".json")

    def both(fr: Any, y: np.ndarray) -> Any:
        return fr._replace(labels=np.column_stack([fr.labels[:, 0], y]).astype(np.float32))

    if path.is_file() and info_path.is_file():
        intro, info = Introspector.load(path), D.read_json(info_path)
    else:
        intro, info = fit_introspector(both(train, labels["frames_train"]), cfg, tc,
                                       trigger="trajectory", progress=progress)
        intro.save(path)
        D.write_json(info_path, info, default=float)
    return {"fit": info, "eval": evaluate(intro, both(test, labels["frames_test"])),
            "model": str(path), "model_sha256": D.sha_prefix(path)}


# -- step 2-3: failures and policies ----------------------------------------------------------
def failure_counts(paths: list[Path]) -> dict[str, int]:
    import h5py

    from datagen import forest_layout as FL
    from datagen.layout import SAMPLES

    n = k = kept = frames = 0
    for p in paths:
        with h5py.File(p, "r") as f:
            g = f[SAMPLES]
            has = g[FL.HAS_FAILURE][:]
            n += len(has)
            k += int(has.sum())
            frames += int(g[FL.MANEUVER_VALID][:][has].sum())
            kept += int(g[FL.MANEUVER_KEPT][:][has].sum())
    return {"samples": n, "failures": k, "maneuver_frames": frames, "kept_frames": kept}


def split_failures(failures: list[D.DataFile]) -> tuple[list[Path], list[Path]]:
    """(training, held-out) failure files; both are needed (a one-line error else)."""
    tr = [f.path for f in failures if f.role == "failures_train"]
    te = [f.path for f in failures if f.role == "failures_test"]
    if not tr or not te:
        raise DatasetError(f"{len(tr)} training and {len(te)} held-out failure files: both are "
                           "needed; run without --no-generate (or let the collection go on)")
    return tr, te


def policy_step(scale: Scale, failures: list[D.DataFile], out: Path, seed: int = 0
                ) -> tuple[dict[str, Any], Path]:
    from learn.forest.response_eval import compare, read_failures

    tr, te = split_failures(failures)
    train, train_frames = read_failures(tr)
    test, _ = read_failures(te)
    res, learned = compare(train, train_frames, test, seed=seed, bandit_reps=scale.bandit_reps,
                           grid=scale.c_grid)
    pol = out / "learned_policy.pkl"
    pol.write_bytes(pickle.dumps(learned))
    res["counts"] = {"train": failure_counts(tr), "test": failure_counts(te)}
    res["random_regret_per_step"] = float(np.mean(
        np.concatenate([train.recovered, test.recovered]).max(1)
        - np.concatenate([train.recovered, test.recovered]).mean(1)))
    res["forests"] = {"train": sorted(set(train.group.tolist())),
                      "test": sorted(set(test.group.tolist()))}
    return res, pol


# -- step 4: the reactive controller ------------------------------------------------------------
def reactive_config(scale: Scale) -> Any:
    from learn.forest.introspection import IntrospectionConfig
    from learn.forest.reactive import ReactiveConfig

    net = IntrospectionConfig(channels=scale.intro_channels, fc6=scale.intro_fc6,
                              feat=scale.intro_feat, labels=())
    return ReactiveConfig(net=net, epochs=scale.reactive_epochs)


def reactive_path(scale: Scale, data_dir: Path) -> Path:
    """The reactive controller's file, named by the key of its DAgger run."""
    from sim.config import to_dict

    key = json.dumps({"reactive": to_dict(reactive_config(scale)), "sim": list(scale.sim),
                      "sim_resolved": resolved_sim(scale),
                      "forests": scale.dagger_forests, "seconds": scale.dagger_seconds,
                      "iterations": scale.dagger_iterations, "seed": DAGGER_SEED},
                     sort_keys=True)
    return data_dir / f"reactive_{hashlib.sha256(key.encode()).hexdigest()[:12]}.pt"


def reactive_step(scale: Scale, data_dir: Path, refly_stale: bool = False
                  ) -> tuple[Path, dict[str, Any]]:
    """The reactive controller trained by DAgger, reused by its key (its info records the
    source fingerprint it was flown by); with ``refly_stale`` one made by other source is
    moved into DATA/stale/ and trained again."""
    import torch

    from learn.forest.systems import dagger_reactive

    cfg = reactive_config(scale)
    path = reactive_path(scale, data_dir)
    if path.is_file():
        info = _reactive_payload(path)["info"]
        fp = info.get("source_fingerprint")
        if not (refly_stale and fp != fingerprint("reactive")):
            return path, info
        move_aside(path, fp)
    sits = situations(DAGGER_SEED, scale.dagger_forests, scale)
    t0 = time.perf_counter()
    res = dagger_reactive(sits, scale.dagger_seconds, scale.dagger_iterations, cfg)
    info = {"history": res.history, "sizes": res.sizes, "seconds": time.perf_counter() - t0,
            "forests": [s for s, _ in sits], "source_fingerprint": fingerprint("reactive")}
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"state_dict": res.net.state_dict(), "info": info}, tmp)
    os.replace(tmp, path)
    return path, info


def _reactive_payload(path: Path) -> dict[str, Any]:
    """The reactive controller's saved ``{"state_dict", "info"}``; a damaged file is
    refused in one line naming it and the fix."""
    import torch

    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
        if not isinstance(payload, dict) or not {"state_dict", "info"} <= payload.keys():
            raise KeyError("state_dict, info")
    except (RuntimeError, EOFError, KeyError, pickle.UnpicklingError) as e:
        raise DatasetError(f"{path} is not a readable reactive controller ({type(e).__name__}: "
                           f"{e}); move or delete it and rerun: the benchmark trains it "
                           "again") from None
    return payload


def load_reactive(scale: Scale, path: Path) -> Any:
    from learn.forest.reactive import ReactiveNet

    net = ReactiveNet(reactive_config(scale))
    net.load_state_dict(_reactive_payload(path)["state_dict"])
    return net.eval()


# -- step 5: flights ---------------------------------------------------------------------------
_PARTS: dict[str, Any] = {}

# -- the source each cache was made by ------------------------------------------------------
# Every cache records the fingerprint of the source that made it
# (:data:`datagen.provenance.FOREST_SOURCES`: an HDF5 file attribute, a flight's JSON field, a
# trajectory label's sidecar JSON, the reactive controller's info), not in its name or key: a
# change of the source does not silently orphan hours of data. A cache made by other source
# (or one that recorded none) is *stale*; stale datasets are reused with a warning and counted
# in results.json's ``sources`` and the report (``--refuse-stale``: refused instead); stale
# Fig. 8 flights and reactive controllers are made again with ``--refly-stale``, the old file
# moved into a ``stale/`` folder beside it.
SOURCE_KINDS = ("frames", "failures", "trajectory", "reactive", "flight")


def flight_source(flight: dict[str, Any]) -> str | None:
    """The fingerprint a cached flight recorded: ``source_fingerprint``; a flight flown
    before it was recorded may hold the older ``sim_fingerprint`` (of sim/forest and
    assets/forest only: never this checkout's); None when neither."""
    fp = flight.get("source_fingerprint")
    if fp is None and flight.get("sim_fingerprint") is not None:
        return "sim:" + str(flight["sim_fingerprint"])
    return None if fp is None else str(fp)


def stale(flight: dict[str, Any]) -> bool:
    """A cached flight flown by other source than this checkout's, or by one not recorded
    (flights cached before the fingerprint was)."""
    return flight_source(flight) != fingerprint("flight")


def sidecar_source(path: Path) -> str | None:
    from datagen.forest_frames import trajectory_sidecar

    side = trajectory_sidecar(path)
    return str(D.read_json(side)["source_fingerprint"]) if side.is_file() else None


def source_count(kind: str, items: list[tuple[str, str | None]]) -> dict[str, Any]:
    """How many caches of ``kind`` (``items``: (name, recorded fingerprint)) were made by this
    checkout's source, by other source (``older``) and by unrecorded source (``unknown``),
    and the names of the stale ones: one entry of results.json's ``sources``."""
    fp = fingerprint(kind)
    older = [n for n, f in items if f is not None and f != fp]
    unknown = [n for n, f in items if f is None]
    return {"fingerprint": fp, "n": len(items), "current": len(items) - len(older) - len(unknown),
            "older": len(older), "unknown": len(unknown), "stale": sorted(older + unknown)}


def check_sources(kind: str, items: list[tuple[str, str | None]], refuse: bool, what: str,
                  remake: str = "move them aside to make them again") -> dict[str, Any]:
    """:func:`source_count`, a warning when some are stale, and with ``refuse`` a one-line
    error naming them and the fixes (``remake``: how to make them again) instead."""
    c = source_count(kind, items)
    bad = c["older"] + c["unknown"]
    if bad:
        names = ", ".join(c["stale"][:3]) + (" ..." if bad > 3 else "")
        msg = (f"{bad} of {c['n']} {what} were made by other source than this checkout's "
               f"({c['older']} another fingerprint, {c['unknown']} none recorded; this "
               f"checkout's {kind} fingerprint is {c['fingerprint']}): {names}")
        if refuse:
            raise DatasetError(msg + "; rerun without --refuse-stale to reuse them (the report "
                               f"counts them), or {remake}")
        log.warning("%s; reused (the report counts them; %s)", msg, remake)
    return c


def move_aside(path: Path, fp: str | None) -> Path:
    """Move a stale cache into ``stale/`` beside it, named by the fingerprint it was made by
    (``unknown``: none recorded), never over another file: it is kept, not lost."""
    d = path.parent / "stale"
    d.mkdir(exist_ok=True)
    tag = (fp or "unknown").replace(":", "-")
    dest, k = d / f"{path.stem}.{tag}{path.suffix}", 1
    while dest.exists():
        dest, k = d / f"{path.stem}.{tag}.{k}{path.suffix}", k + 1
    os.replace(path, dest)
    log.info("%s: made by other source; moved to %s", path, dest)
    return dest


def simulator_summary(flights: list[dict[str, Any]]) -> dict[str, Any]:
    """How many flights were flown under this checkout's source and how many under an older
    (other) or unknown one: results.json's ``fig8.simulator``."""
    c = source_count("flight", [(str(f.get("system")), flight_source(f)) for f in flights])
    return {"fingerprint": c["fingerprint"], "flights": c["n"], "older": c["older"],
            "unknown": c["unknown"]}


def _parts(scale: Scale, model: str, policy: str, reactive: str, trigger: str) -> Any:
    """The models of the files at these paths (``trigger`` "": none), loaded once per
    process."""
    key = f"{model}|{policy}|{reactive}|{trigger}"
    if key not in _PARTS:
        from learn.forest.introspection import (
            IntrospectionDetector,
            Introspector,
            LabelDetector,
        )
        from learn.forest.policies import choose
        from learn.forest.side import side_features
        from learn.forest.systems import Components

        pol = pickle.loads(Path(policy).read_bytes())
        # the model loaded once: both detectors share it (a flight uses one of them and
        # resets it at its start, so their motion stream is never interleaved)
        intro = Introspector.load(model)
        triggers = ({"trajectory": LabelDetector(intro, load_trigger(Path(trigger)),
                                                 "trajectory")} if trigger else {})
        _PARTS[key] = Components(detector=IntrospectionDetector(intro),
                                 choose_learned=lambda x, th, mp: choose(
                                     pol, x, side_features(th), mp),
                                 reactive=load_reactive(scale, Path(reactive)),
                                 triggers=triggers)
    return _PARTS[key]


FlightJob = tuple[Scale, str, int, int, tuple["ShippedFile | None", ...], str]


def _fly_one(job: FlightJob) -> dict[str, Any]:
    """Worker (any node): one Fig. 8 flight; the models travel with the job (model,
    policy, reactive controller, trigger or None)."""
    import torch

    from learn.forest.systems import fly_system

    scale, system, index, seed, files, _ = job
    torch.set_num_threads(1)
    sit = dict(situations(FIG8_SEED, index + 1, scale))[seed]
    paths = [str(f.local_path()) if f is not None else "" for f in files]
    res = fly_system(system, sit, seed, scale.route, scale.max_seconds,
                     _parts(scale, *paths)).as_dict()
    res["source_fingerprint"] = fingerprint("flight")
    return res


def _save_flight(job: FlightJob, res: dict[str, Any]) -> None:
    """In the driver, as each flight lands: its JSON (the cache a rerun reuses)."""
    D.write_json(Path(job[5]), res)


# Scale fields a flight's tag leaves out: they choose which flights are flown, not how one
# flies (added after the medium flights were named, so those keep their names)
_UNTAGGED = ("trigger_systems",)


def flight_tag(system: str, scale: Scale, model: Path, policy: Path, reactive: Path,
               trigger: Path | None = None) -> str:
    """The hash a Fig. 8 flight's file is named by: the scale, the resolved simulator
    configuration (:func:`resolved_sim`) and the models ``system`` flies with, only those
    (``fly_system``: the deliberative planner uses none, the reactive controller its
    network, the responding systems the introspection model, the learned response also the
    policy, and a system with its own trigger source
    (:data:`learn.forest.systems.TRIGGERED`) also its trigger file), so a new policy re-flies
    the learned responses alone and a new trigger only the systems it triggers."""
    from learn.forest.systems import RESPONDING, response_of

    response, source = response_of(system)
    used = {"reactive": [reactive], "learned_response": [model, policy]}.get(
        response, [model] if response in RESPONDING else [])
    if source is not None:
        if trigger is None:
            raise InvalidParameterError(f"system {system!r} needs its {source!r} trigger file")
        used = [*used, trigger]
    sc = {k: v for k, v in dataclasses.asdict(scale).items() if k not in _UNTAGGED}
    return hashlib.sha256("|".join(D.sha_prefix(p) for p in used).encode()
                          + json.dumps(sc, sort_keys=True).encode()
                          + resolved_sim(scale).encode()).hexdigest()[:10]


def flights_step(scale: Scale, out: Path, model: Path, policy: Path, reactive: Path,
                 compute: Compute, progress: bool, trigger: Path | None = None,
                 refly_stale: bool = False, refuse_stale: bool = False
                 ) -> list[dict[str, Any]]:
    """Every system (``scale.systems``, then ``scale.trigger_systems``, those with the
    trigger file ``trigger``) through every Fig. 8 forest; one JSON per flight under
    OUT/flights/, named by the hashes of the models that system flies with
    (:func:`flight_tag`; reused on a rerun, also one flown by other source (:func:`stale`),
    with a warning, or refused with ``refuse_stale``; with ``refly_stale`` that one is moved
    into OUT/flights/stale/ (:func:`move_aside`) and flown again)."""
    d = out / "flights"
    d.mkdir(parents=True, exist_ok=True)
    seeds = [s for s, _ in situations(FIG8_SEED, scale.fig8_forests, scale)]
    systems = (*scale.systems, *scale.trigger_systems)
    if scale.trigger_systems and trigger is None:
        raise DatasetError(f"{list(scale.trigger_systems)} need the trajectory-label trigger, "
                           "which this run did not fit (no trajectory label on both classes "
                           "of the training and calibration forests)")
    jobs: list[FlightJob] = []
    done: list[dict[str, Any]] = []
    shipped: dict[Path, ShippedFile] = {}

    def ship(p: Path | None) -> ShippedFile | None:  # each file read once
        if p is None:
            return None
        if p not in shipped:
            shipped[p] = ShippedFile.of(p)
        return shipped[p]

    for system in systems:
        tag = flight_tag(system, scale, model, policy, reactive,
                         trigger if system in scale.trigger_systems else None)
        for i, s in enumerate(seeds):
            f = d / f"{system}_{s}_{tag}.json"
            cached = D.read_json(f) if f.is_file() else None
            if cached is not None and refly_stale and stale(cached):
                move_aside(f, flight_source(cached))
                cached = None
            if cached is not None:
                done.append(cached)
            else:
                jobs.append((scale, system, i, s, (ship(model), ship(policy), ship(reactive),
                                                   ship(trigger)), str(f)))
    check_sources("flight", [(f"{r['system']}_{r['seed']}", flight_source(r)) for r in done],
                  refuse_stale, "reused Fig. 8 flights", "fly them again with --refly-stale")
    if jobs:
        log.info("flights: %d to fly (%s), %d reused", len(jobs),
                 ", ".join(sorted({j[1] for j in jobs})), len(done))
    # longest first: the responding systems fly maneuvers
    jobs.sort(key=lambda j: j[1] == "deliberative")
    done += pool_map(_fly_one, jobs, compute, progress, "flights", _save_flight)
    order = {s: i for i, s in enumerate(systems)}
    return sorted(done, key=lambda r: (order[r["system"]], seeds.index(r["seed"])))


def fig8_summary(flights: list[dict[str, Any]], scale: Scale, seed: int = 0) -> dict[str, Any]:
    """Distance per intervention per system (censored-aware, bootstrap over forests), paired
    ratios on the same forests (the learned response over each system; a system with its own
    trigger over the deliberative planner and over its model-triggered version), alarms per
    km, in-flight recovery rates."""
    from learn.forest.systems import TRIGGERED, distance_per_intervention

    rng = np.random.default_rng(seed)
    labelled = base_config(scale).failure.depth_label
    # the trigger systems' resamples come from a stream of their own, so that adding them
    # leaves every other system's and pair's interval as it was
    rng_trig = np.random.default_rng([seed, 1])
    by: dict[str, list[dict[str, Any]]] = {}
    for r in flights:
        by.setdefault(r["system"], []).append(r)
    out: dict[str, Any] = {"systems": {}, "paired": {}, "flight_recovery": {}}
    seeds = sorted({r["seed"] for r in flights})
    for name, rows in by.items():
        g = rng_trig if name in TRIGGERED else rng
        rows = sorted(rows, key=lambda r: r["seed"])
        d = np.array([r["distance"] for r in rows])
        k = np.array([r["interventions"] for r in rows])
        s: dict[str, Any] = dict(distance_per_intervention(d, k, g, scale.n_resamples))
        s.update({"completed": int(sum(r["completed"] for r in rows)),
                  "crashes": int(sum(r["crashes"] for r in rows)),
                  "too_close": int(sum(r["too_close"] for r in rows)),
                  "failed_recoveries": int(sum(r["failed_recoveries"] for r in rows)),
                  "alarms": int(sum(r["alarms"] for r in rows)),
                  "maneuvers": int(sum(r["maneuvers"] for r in rows)),
                  "recovered": int(sum(r["recovered"] for r in rows)),
                  "sim_s": float(sum(r["sim_s"] for r in rows)),
                  # None: the depth-quality label was off (scale.sim), not measured
                  "failed_frame_rate": float(sum(r["failed_frames"] for r in rows)
                                             / max(sum(r["frames"] for r in rows), 1))
                  if labelled else None,
                  "wall_s": float(sum(r["wall_s"] for r in rows))})
        s["alarms_per_km"] = float(1000.0 * s["alarms"] / s["distance"]) if s["distance"] else 0.0
        out["systems"][name] = s
        if s["maneuvers"]:
            m = np.array([r["maneuvers"] for r in rows], float)
            ok = np.array([r["recovered"] for r in rows], float)
            idx = g.integers(0, len(rows), (scale.n_resamples, len(rows)))
            with np.errstate(invalid="ignore", divide="ignore"):
                boot = ok[idx].sum(1) / m[idx].sum(1)
            boot = boot[np.isfinite(boot)]
            out["flight_recovery"][name] = {
                "mean": float(ok.sum() / m.sum()), "lo": float(np.quantile(boot, 0.025)),
                "hi": float(np.quantile(boot, 0.975)), "n": int(m.sum())}
    # the learned response over every other system; each system with its own trigger over
    # the deliberative planner and over its model-triggered version
    pairs = [("learned_response", name) for name in by if "learned_response" in by
             and name != "learned_response" and name not in TRIGGERED]
    pairs += [(name, other) for name in by if name in TRIGGERED
              for other in ("deliberative", TRIGGERED[name][0]) if other in by]
    for num, name in pairs:
        a = {r["seed"]: r for r in by[num]}
        b = {r["seed"]: r for r in by[name]}
        common = [s for s in seeds if s in a and s in b]
        if not common:
            continue
        da = np.array([a[s]["distance"] for s in common])
        ka = np.array([a[s]["interventions"] for s in common], float)
        db = np.array([b[s]["distance"] for s in common])
        kb = np.array([b[s]["interventions"] for s in common], float)
        g = rng_trig if num in TRIGGERED else rng
        idx = g.integers(0, len(common), (scale.n_resamples, len(common)))
        # ratio of the two systems' distance per intervention (+1 intervention each:
        # finite when a resample has none; the point estimate uses the same rule)
        ra = da[idx].sum(1) / (ka[idx].sum(1) + 1)
        rb = db[idx].sum(1) / (kb[idx].sum(1) + 1)
        r = ra / np.maximum(rb, 1e-9)
        out["paired"][f"{num}/{name}"] = {
            "mean": float((da.sum() / (ka.sum() + 1)) / max(db.sum() / (kb.sum() + 1), 1e-9)),
            "lo": float(np.quantile(r, 0.025)), "hi": float(np.quantile(r, 0.975)),
            "n": len(common), "rule": "(total distance / (interventions + 1)) ratio"}
    return out


def render(out: Path) -> dict[str, Any]:
    """Figures and ``report.md`` again from ``OUT/results.json`` (no simulation)."""
    from bench.paper2 import figures, report

    doc = D.read_json(out / "results.json")
    figures.all_figures(doc, out)
    (out / "report.md").write_text(report.render(doc))
    return dict(doc)


# -- the whole run -------------------------------------------------------------------------------
def check_disjoint(doc: dict[str, Any], scale: Scale) -> dict[str, Any]:
    tr = set(doc["fig7"]["forests"]["train"])
    te = set(doc["fig7"]["forests"]["test"])
    f8 = {s for s, _ in situations(FIG8_SEED, scale.fig8_forests, scale)}
    dg = set(doc["dagger"]["forests"])
    res = {"failures_train&test": len(tr & te), "fig8&failures_train": len(f8 & tr),
           "fig8&dagger": len(f8 & dg), "test&dagger": len(te & dg)}
    if any(res.values()):
        raise DatasetError(f"training and held-out forests overlap: {res}")
    return res


def run(scale: Scale, out: Path, *, data_dir: Path | None = None,
        compute: Compute | None = None,
        progress: bool = True, command: str = "", generate: bool = True,
        refly_stale: bool = False, refuse_stale: bool = False) -> dict[str, Any]:
    """The benchmark (module doc); returns the ``results.json`` document. Caches made by
    other source than this checkout's (*stale*, :func:`check_sources`) are reused with a
    warning and counted in ``sources``; ``refuse_stale``: refused instead; ``refly_stale``:
    the stale Fig. 8 flights and reactive controller are moved aside and made again."""
    from bench.paper2 import figures, report

    compute = compute or Compute()
    out.mkdir(parents=True, exist_ok=True)
    data_dir = data_dir or out / "data"
    t0, c0 = time.perf_counter(), _cpu_seconds()
    load0 = os.getloadavg()
    started = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
    steps: dict[str, float] = {}

    def tick(name: str, t: float) -> float:
        now = time.perf_counter()
        steps[name] = now - t
        log.info("%s: %.0f s", name, now - t)
        return now

    t = time.perf_counter()
    rp = reactive_path(scale, data_dir)
    if refuse_stale and not refly_stale and rp.is_file():  # refused before hours of work
        check_sources("reactive", [(rp.name, _reactive_payload(rp)["info"].get(
            "source_fingerprint"))], True, "reactive controllers",
            "train it again with --refly-stale")
    frames, model, intro = introspection_step(scale, data_dir, compute, progress, generate,
                                              refuse_stale)
    t = tick("introspection", t)
    # the complete failure chunks already there: stale ones warned of (or refused) before
    # the collection goes on
    found = D.ensure_failures(scale, model, data_dir, compute, progress, False)
    check_sources("failures", [(f.path.name, f.source) for f in found], refuse_stale,
                  "failure chunks")
    if not generate:  # a partial collection: refuse one without both kinds of chunk before
        # the trajectory re-flights (~900 CPU-s at medium scale when not cached)
        split_failures(found)
    intro["trajectory"] = trajectory_step(scale, frames, model, data_dir, compute, progress,
                                          refuse_stale)
    t = tick("trajectory label", t)
    failures = (found if not generate
                else D.ensure_failures(scale, model, data_dir, compute, progress, generate))
    t = tick("failures", t)
    fig7, policy = policy_step(scale, failures, out)
    t = tick("policies", t)
    reactive, dagger = reactive_step(scale, data_dir, refly_stale)
    reactive_source = check_sources("reactive", [(reactive.name,
                                                  dagger.get("source_fingerprint"))],
                                    refuse_stale, "reactive controllers",
                                    "train it again with --refly-stale")
    t = tick("reactive", t)
    trig = intro["trajectory"].get("trigger_file")
    flights = flights_step(scale, out, model, policy, reactive, compute, progress,
                           Path(trig) if trig else None, refly_stale, refuse_stale)
    t = tick("flights", t)
    doc: dict[str, Any] = {
        "header": {
            "scale": scale.name, "describe": scale.describe(), "scale_config":
            dataclasses.asdict(scale), "command": command, "commit": git_commit(),
            "started_utc": started, "data_dir": str(data_dir), "workers": compute.workers,
            "backend": compute.backend, "compute": compute.describe(),
            "nice": os.nice(0), "load_average_start": [round(x, 2) for x in load0],
            "cpu_count": os.cpu_count(),
            "files": [f.as_dict() for f in (*frames.values(), *failures)],
        },
        "introspection": intro, "fig7": fig7, "dagger": dagger, "flights": flights,
        "fig8": {**fig8_summary(flights, scale), "simulator": simulator_summary(flights)},
        # per kind of cache: made by this checkout's source, by other source, by unrecorded
        "sources": {
            "frames": source_count("frames", [(f.path.name, f.source)
                                              for f in frames.values()]),
            "failures": source_count("failures", [(f.path.name, f.source)
                                                  for f in failures]),
            "trajectory": intro["trajectory"].pop("source", None),
            "reactive": reactive_source,
            "flight": source_count("flight", [(f"{r['system']}_{r['seed']}", flight_source(r))
                                              for r in flights]),
        },
    }
    doc["disjoint"] = check_disjoint(doc, scale)
    doc["header"].update({"wall_s": time.perf_counter() - t0, "cpu_s": _cpu_seconds() - c0,
                          "steps_s": steps,
                          "load_average_end": [round(x, 2) for x in os.getloadavg()]})
    figures.all_figures(doc, out)
    D.write_json(out / "results.json", doc, indent=1, default=float)
    (out / "report.md").write_text(report.render(doc))
    return doc
