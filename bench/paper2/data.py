"""The benchmark's datasets and trained models, each made once and reused by its key.

A dataset file is named by its job key (``datagen.forest_jobs.json_key``: preset, n, job
seed, the whole resolved forest config, the introspection model's SHA-256), so a rerun
reuses a file only for the same job, and ``f2f generate``'s resume
(``datagen.jobs.run_job``) finishes one a killed run left half done. The introspection
model is named by the key of its training (the frame files' names, both configs): the
failure files it triggered name its SHA-256, so they are reused only with the same model.
Failures are collected in chunks (one file per job seed) interleaved training / held-out,
so a collection stopped early still has both, and :func:`available_failures` reads
whatever chunks are complete.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.paper2.compute import Compute
from bench.paper2.scales import (
    FAIL_TEST_SEED0,
    FAIL_TRAIN_SEED0,
    FRAMES_SEEDS,
    Scale,
)
from datagen.forest_jobs import ForestJobSpec, file_sha256, json_key, make_forest_spec
from datagen.jobs import run_job
from f2f import jsonio
from learn.forest.introspection import IntrospectionConfig, TrainConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DataFile:
    role: str  # frames_train, frames_test, failures_train, failures_test
    preset: str
    seed: int
    n: int
    path: Path
    key_hash: str
    reused: bool
    seconds: float
    source: str | None = None  # its source_fingerprint attribute (None: not recorded)

    @property
    def ident(self) -> str:
        """What the caches made from this file are named by: its job key's hash, and the
        source that made it where recorded, so a file made again by other source under the
        same name gets new models and labels (a file from before keeps its caches' names)."""
        return self.key_hash if self.source is None else f"{self.key_hash}-{self.source}"

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["path"] = str(self.path)
        return d


def write_json(path: Path, obj: Any, **dumps: Any) -> None:
    """``obj`` as JSON in ``path``, written whole or not at all (a killed run leaves no
    half-written cache behind)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(jsonio.dumps(obj, **dumps))
    os.replace(tmp, path)


def read_json(path: Path) -> Any:
    """A JSON cache or result this benchmark wrote; a damaged one is refused in one line
    naming it and the fix (it is left as it is)."""
    try:
        return json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        from datagen.errors import DatasetError

        raise DatasetError(f"{path} is damaged ({e}); move or delete it and rerun: the "
                           "benchmark makes it again") from None


def key_hash(spec: ForestJobSpec) -> str:
    return hashlib.sha256(json_key(spec).encode()).hexdigest()[:12]


def file_for(data_dir: Path, spec: ForestJobSpec) -> Path:
    return data_dir / f"forest_{spec.preset}_n{spec.n}_s{spec.seed}_{key_hash(spec)}.h5"


def ensure(role: str, spec: ForestJobSpec, data_dir: Path, compute: Compute, progress: bool,
           generate: bool = True) -> DataFile | None:
    """The file of ``spec`` in ``data_dir``: reused when complete, else generated (resumed)
    unless ``generate`` is False (then None)."""
    path = file_for(data_dir, spec)
    reused = path.is_file()
    t0 = time.perf_counter()
    if reused:
        check_reused(role, path, spec)
    else:
        if not generate:
            return None
        data_dir.mkdir(parents=True, exist_ok=True)
        log.info("%s: generating %d samples (seed %d) into %s", role, spec.n, spec.seed, path)
        run_job(spec, path, progress=progress,  # type: ignore[arg-type]
                **compute.job_kwargs())
    return DataFile(role, spec.preset, spec.seed, spec.n, path, key_hash(spec), reused,
                    time.perf_counter() - t0, h5_source(path))


def h5_source(path: Path) -> str | None:
    """A dataset's ``source_fingerprint`` attribute (None: made before it was recorded, or
    from shards that were: ``unknown``; several comma-separated: resumed across a source
    change, ``datagen.provenance.merged_source``)."""
    from datagen.provenance import recorded_source

    fp = recorded_source(path)
    return None if fp == "unknown" else fp


def check_reused(role: str, path: Path, spec: ForestJobSpec) -> None:
    """Refuse a file found under ``spec``'s name that is not ``spec``'s complete dataset (a
    truncated copy, a file from elsewhere): a one-line error naming it and the fix; the
    file is left as it is."""
    import h5py

    from datagen.errors import DatasetError
    from datagen.layout import ATTR_JOB_KEY

    fix = "move or delete it and rerun: the benchmark generates it again"
    try:
        with h5py.File(path, "r") as f:
            key = str(f.attrs.get(ATTR_JOB_KEY, ""))
    except OSError as e:
        raise DatasetError(f"{role}: {path} is not a readable HDF5 file ({e}); {fix}") from None
    if key != json_key(spec):
        raise DatasetError(f"{role}: {path} holds another job's data (its job key differs "
                           f"from its name's); {fix}")


def frames_specs(scale: Scale) -> dict[str, ForestJobSpec]:
    over = scale.frames_overrides()
    return {role: make_forest_spec(preset="introspection", n=n, seed=seed, overrides=over)
            for role, n, seed in (("frames_train", scale.frames_train, FRAMES_SEEDS[0]),
                                  ("frames_test", scale.frames_test, FRAMES_SEEDS[1]))}


def intro_configs(scale: Scale, flip: bool = True) -> tuple[IntrospectionConfig, TrainConfig]:
    """The introspection net's configs at ``scale``; ``flip=False``: trained without the
    left-right mirroring (the response features' second net, :mod:`bench.paper2.noflip`)."""
    from datagen.forest_layout import LABELS

    return (IntrospectionConfig(channels=scale.intro_channels, fc6=scale.intro_fc6,
                                feat=scale.intro_feat, labels=LABELS),
            TrainConfig(epochs=scale.intro_epochs, seed=0, flip=flip))


def introspector_path(scale: Scale, frames_train: DataFile, data_dir: Path,
                      flip: bool = True) -> Path:
    """Where :func:`ensure_introspector` keeps its model: named by the key of its training
    (the frame file's name and, where recorded, its source; both configs)."""
    cfg, tc = intro_configs(scale, flip)
    key = json.dumps({"frames": frames_train.path.name, "net": dataclasses.asdict(cfg),
                      "train": dataclasses.asdict(tc),
                      **({"frames_source": frames_train.source} if frames_train.source else {})},
                     sort_keys=True)
    return data_dir / f"introspection_{hashlib.sha256(key.encode()).hexdigest()[:12]}.pt"


def ensure_introspector(scale: Scale, frames_train: DataFile, data_dir: Path,
                        flip: bool = True, progress: bool = True
                        ) -> tuple[Path, dict[str, Any], bool]:
    """The introspection model trained on the training flights (its file, the fit's info,
    reused?). The trigger label is the first of ``datagen.forest_layout.LABELS``. The
    file's name hashes both configs, so ``flip=False`` is another file (the default's key,
    and so its name, is unchanged)."""
    from datagen.forest_layout import LABELS
    from learn.forest.introspection_fit import fit_introspector, read_frames

    cfg, tc = intro_configs(scale, flip)
    path = introspector_path(scale, frames_train, data_dir, flip)
    info_path = path.with_suffix(".json")
    if path.is_file() and info_path.is_file():
        return path, read_json(info_path), True
    frames = read_frames([frames_train.path])
    intro, info = fit_introspector(frames, cfg, tc, trigger=LABELS[0], progress=progress)
    intro.save(path)
    write_json(info_path, info, default=float)
    return path, info, False


def failure_spec(scale: Scale, seed: int, model: Path) -> ForestJobSpec:
    from f2f.shipped import ShippedFile
    from learn.forest.introspection import load_shipped_detector

    over = scale.failures_overrides()
    # the model travels with the job (a worker on another Ray node reads no path)
    return make_forest_spec(preset="failures", n=scale.chunk, seed=seed, overrides=over,
                            introspection=str(model), detector=functools.partial(
                                load_shipped_detector, ShippedFile.of(model)))


def chunk_order(scale: Scale) -> list[tuple[str, int]]:
    """(role, job seed) of every failure chunk, training and held-out interleaved in the
    ratio of their counts (a partial collection has both)."""
    tr = [("failures_train", FAIL_TRAIN_SEED0 + j) for j in range(scale.train_chunks)]
    te = [("failures_test", FAIL_TEST_SEED0 + j) for j in range(scale.test_chunks)]
    out: list[tuple[str, int]] = []
    i = j = 0
    while i < len(tr) or j < len(te):
        # take from the list that is behind its share
        if j < len(te) and (i >= len(tr) or j * len(tr) <= i * len(te)):
            out.append(te[j])
            j += 1
        else:
            out.append(tr[i])
            i += 1
    return out


def ensure_failures(scale: Scale, model: Path, data_dir: Path, compute: Compute,
                    progress: bool, generate: bool = True) -> list[DataFile]:
    """Every failure chunk of ``scale`` (generated in :func:`chunk_order`), or with
    ``generate`` False only the complete ones found."""
    out = []
    for role, seed in chunk_order(scale):
        f = ensure(role, failure_spec(scale, seed, model), data_dir, compute, progress,
                   generate)
        if f is not None:
            out.append(f)
    return out


def sha_prefix(path: Path) -> str:
    return file_sha256(path)[:16]
