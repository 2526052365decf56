"""The training grid of the benchmark: every model, dataset, fold and init seed, one protocol.

A *unit* is what one worker process runs in order: one training run, or a chain whose
later runs take weights from earlier ones on the same fold and seed (``paad_backbone`` then
``paad_frozen``, from the registry's ``pretrained_by``). Units are run longest first
on ``workers`` processes (each with ``threads`` torch threads); each process keeps the
decoded samples of the files it has opened, so a file is decoded once per process. A run
whose directory already holds the same configuration's results is not run again, so a
killed benchmark resumes where it stopped.

Run directories: ``RUNS/<dataset>/<model>/f<fold>_s<seed>/`` (``learn.train`` writes
``model.pt``, ``metrics.csv``, ``test_metrics.json`` and ``predictions.npz`` there).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bench.paper1.scales import Scale
from f2f.workers import exit_with_parent
from learn.dataset import ConcatF2F, DataConfig, F2FDataset
from learn.models.registry import entry
from learn.train import TrainConfig, train
from sim.config import to_dict

log = logging.getLogger(__name__)

# Training cost [CPU ms per image and epoch] at 120x160, bf16 autocast, 1 thread, measured
# (docs/benchmark.md, Run times; cui_flatten: not measured, its larger head): only the order
# in which units start depends on it.
COST = {"fino": 48.0, "cui_flatten": 20.0, "paad": 14.6, "paad_backbone": 11.7,
        "cui": 13.5, "paad_frozen": 5.8, "aead": 1.6, "mfp": 1.3}


@dataclasses.dataclass(frozen=True)
class Job:
    """One training run of the grid."""

    dataset: str  # blur, noise or combination
    paths: tuple[str, ...]  # its files (the Combination: both)
    model: str
    fold: int
    seed: int
    config: TrainConfig
    out: str  # run directory
    init_from: str = ""  # run directory of the model this one takes weights from


def run_dir(runs: Path, dataset: str, model: str, fold: int, seed: int) -> Path:
    return runs / dataset / model / f"f{fold}_s{seed}"


def train_config(scale: Scale, model: str, fold: int, seed: int, device: str,
                 threads: int, init_from: str = "") -> TrainConfig:
    """The one protocol of ``scale``; only the model, fold, seed and init source differ."""
    data = DataConfig(height=scale.height, width=scale.width, cache=True,
                      with_clean=model == "aead")  # the AEAD trains on the clean frames
    return TrainConfig(model=model, epochs=scale.aead_epochs if model == "aead" else
                       scale.epochs, batch_size=scale.batch_size, lr=scale.lr,
                       weight_decay=scale.weight_decay, seed=seed, split_seed=0,
                       fold=fold, n_folds=scale.n_folds, val_frac=scale.val_frac,
                       threads=threads, device=device, amp=scale.amp, data=data,
                       init_from=init_from)


def plan(scale: Scale, files: dict[str, Path], runs: Path, device: str, threads: int
         ) -> list[list[Job]]:
    """The grid as units (chains of jobs), longest first."""
    sets = {"blur": (str(files["blur"]),), "noise": (str(files["noise"]),),
            "combination": (str(files["blur"]), str(files["noise"]))}
    units: list[tuple[float, list[Job]]] = []
    for dataset, paths in sets.items():
        if dataset not in scale.datasets:
            continue
        models = list(scale.models) + (list(scale.ablations) if dataset == "combination"
                                       else [])
        n = len(paths) * scale.n_per_fault
        for fold in scale.folds:
            for seed in scale.seeds:
                for model in models:
                    chain: list[Job] = []
                    pre = entry(model).pretrained_by
                    if pre:
                        d = run_dir(runs, dataset, pre, fold, seed)
                        chain.append(Job(dataset, paths, pre, fold, seed, train_config(
                            scale, pre, fold, seed, device, threads), str(d)))
                    d = run_dir(runs, dataset, model, fold, seed)
                    src = chain[0].out if chain else ""
                    chain.append(Job(dataset, paths, model, fold, seed, train_config(
                        scale, model, fold, seed, device, threads, src), str(d), src))
                    cost = sum(COST.get(j.model, 0.7) for j in chain) * n
                    units.append((cost * scale.epochs, chain))
            d = run_dir(runs, dataset, "aead", fold, scale.seeds[0])  # one AEAD per fold
            units.append((COST["aead"] * n * scale.aead_epochs, [Job(
                dataset, paths, "aead", fold, scale.seeds[0], train_config(
                    scale, "aead", fold, scale.seeds[0], device, threads), str(d))]))
    units.sort(key=lambda u: -u[0])
    return [u for _, u in units]


def is_done(job: Job) -> bool:
    """The run directory holds results of exactly this configuration, trained on exactly
    these files (their names carry the config hash, ``bench.paper1.datasets``): results of
    an older dataset in the same --out are trained again, not reused."""
    p = Path(job.out) / "test_metrics.json"
    q = Path(job.out) / "predictions.npz"
    if not (p.is_file() and q.is_file()):
        return False
    try:
        done = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(done, dict) or done.get("data") != data_arg(job.paths):
        return False
    return bool(done.get("config") == json.loads(json.dumps(to_dict(job.config), default=str)))


def data_arg(paths: tuple[str, ...]) -> str:
    """The data argument ``learn.train.train`` gets for a job's files (and records)."""
    return "+".join(paths)


_OPEN: dict[tuple[tuple[str, ...], DataConfig], F2FDataset | ConcatF2F] = {}
_FILES: dict[tuple[str, DataConfig], F2FDataset] = {}


def _dataset(paths: tuple[str, ...], data: DataConfig) -> F2FDataset | ConcatF2F:
    """This process's dataset of ``paths`` (each file opened and decoded once)."""
    key = (paths, data)
    if key not in _OPEN:
        parts = []
        for p in paths:
            if (p, data) not in _FILES:
                _FILES[(p, data)] = F2FDataset(p, data)
            parts.append(_FILES[(p, data)])
        _OPEN[key] = parts[0] if len(parts) == 1 else ConcatF2F(parts)
    return _OPEN[key]


def run_unit(chain: list[Job]) -> list[dict[str, Any]]:
    """Train the jobs of one unit in order (skipping finished ones); their summaries."""
    out = []
    for job in chain:
        t0 = time.perf_counter()
        if is_done(job):
            res = json.loads((Path(job.out) / "test_metrics.json").read_text())
            skipped = True
        else:
            ds = _dataset(job.paths, job.config.data)
            res = train(job.config, data_arg(job.paths), job.out, progress=False, dataset=ds)
            skipped = False
        out.append({"dataset": job.dataset, "model": job.model, "fold": job.fold,
                    "seed": job.seed, "out": job.out, "f1": res.get("f1"),
                    "selected_epoch": res.get("selected_epoch"), "skipped": skipped,
                    "seconds": time.perf_counter() - t0})
    return out


def run_all(units: list[list[Job]], workers: int, progress: bool = True
            ) -> list[dict[str, Any]]:
    """Every unit, on ``workers`` processes (1: in this process)."""
    done: list[dict[str, Any]] = []
    n_jobs = sum(len(u) for u in units)
    bar = tqdm(total=n_jobs, desc="train", unit="run", disable=not progress,
               dynamic_ncols=True)
    if workers <= 1:
        for u in units:
            rows = run_unit(u)
            done += rows
            bar.update(len(rows))
            bar.set_postfix_str(f"{rows[-1]['dataset']} {rows[-1]['model']}")
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=exit_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            futures = [pool.submit(run_unit, u) for u in units]
            for fut in as_completed(futures):
                rows = fut.result()
                done += rows
                bar.update(len(rows))
                bar.set_postfix_str(f"{rows[-1]['dataset']} {rows[-1]['model']}")
    bar.close()
    return done


def load_predictions(out: str | Path) -> dict[str, np.ndarray]:
    with np.load(Path(out) / "predictions.npz") as z:
        return {k: z[k] for k in z.files}
