"""Re-simulate rows of a Panda dataset from what the file stores and compare the bytes
(``f2f replay``).

A row is a pure function of (preset, sample seed, config): the job is rebuilt from the
file's ``config`` attribute alone, sample ``i``'s seed from the job seed by the sample seed
rule, and the row made again exactly as ``f2f generate`` made it. Every deterministic
column (all but the wall-clock timings) is compared byte for byte with the stored row.
Rows reproduce on the renderer that wrote them (the ``versions`` attribute names it):
another GL renderer rasterizes a few edge pixels differently.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import layout
from datagen.errors import DatasetError
from datagen.job_config import check_document, scene_config
from datagen.sample import JobSpec, SampleMaker, make_spec, sample_seed
from f2f.errors import InvalidParameterError

__all__ = ["ColumnDiff", "RowReplay", "replay_rows", "spec_from_file"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ColumnDiff:
    """One deterministic column of a replayed row that differs from the stored one."""

    name: str
    differing: int  # differing bytes (numeric columns) or 1 (strings)
    size: int  # bytes of the column's value


@dataclass(frozen=True)
class RowReplay:
    """The comparison of one replayed row with the stored row."""

    index: int
    seed: int
    compared: tuple[str, ...]  # the deterministic columns compared
    diffs: tuple[ColumnDiff, ...]

    @property
    def match(self) -> bool:
        return not self.diffs


def _open(path: Path) -> h5py.File:
    if not path.is_file():
        raise DatasetError(f"{path}: no such file; name an f2f dataset (f2f generate --out)")
    if not h5py.is_hdf5(path):
        raise DatasetError(f"{path}: not an HDF5 file (wrong file, or its header is damaged)")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(f"{path}: cannot be opened as HDF5 ({' '.join(str(e).split())}); "
                           "the file is truncated or corrupt") from None


def spec_from_file(f: h5py.File, where: str) -> JobSpec:
    """The job that wrote ``f``, rebuilt from its ``config`` attribute (Panda datasets)."""
    raw = f.attrs.get(layout.ATTR_CONFIG)
    if raw is None:
        raise DatasetError(f"{where} has no 'config' attribute; it is not an f2f dataset")
    try:
        doc = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
    except json.JSONDecodeError as e:
        raise DatasetError(f"{where}: its 'config' attribute is not JSON ({e})") from None
    doc = check_document(doc, where)
    job = doc["job"]
    if job["scene"] != "panda":
        raise InvalidParameterError(f"{where} is a {job['scene']} dataset; f2f replay "
                                    "re-simulates Panda datasets")
    from sim.panda.config import PandaConfig

    try:
        return make_spec(
            scene="panda", preset=str(job["preset"]), n=int(job["n"]), seed=int(job["seed"]),
            wmax=int(job["wmax"]), compression=str(job["compression"]),
            counterfactual=job["counterfactual"], profile=None,
            base=scene_config(doc, PandaConfig, where),
        )
    except KeyError as e:
        raise DatasetError(f"{where}: its config lacks job.{e.args[0]}; the file was not "
                           "written by f2f generate") from None


def _value_bytes(value: Any, col: layout.Column) -> bytes:
    if col.dtype == "str":
        text = value.decode() if isinstance(value, bytes) else str(value)
        return text.encode()
    return np.ascontiguousarray(np.asarray(value, dtype=col.dtype)).tobytes()


def replay_rows(path: str | Path, indices: Sequence[int]) -> tuple[list[RowReplay], str]:
    """Re-simulate ``indices`` of the dataset at ``path``; return the comparisons and a note
    (empty, or what differs between the writer's environment and this one).

    Raises:
        DatasetError: not a readable f2f dataset.
        InvalidParameterError: an index outside the file, a forest dataset, a config the
            current f2f cannot build (an unknown field names it).
    """
    path = Path(path)
    with _open(path) as f:
        if layout.SAMPLES not in f:
            raise DatasetError(f"{path} has no /{layout.SAMPLES} group; it is not an f2f dataset")
        spec = spec_from_file(f, str(path))
        g = f[layout.SAMPLES]
        n = int(g[layout.SEED].shape[0]) if layout.SEED in g else 0
        for i in indices:
            if not 0 <= i < n:
                raise InvalidParameterError(f"--index {i} is out of range: {path} has {n} "
                                            f"samples (0..{n - 1})")
        notes = []
        stored_key = f.attrs.get(layout.ATTR_JOB_KEY)
        if stored_key is not None and str(stored_key) != json.dumps(spec.key(), sort_keys=True):
            notes.append("this f2f's job key differs from the file's (config fields added or "
                         "changed since): rows may differ for that reason")
        try:
            then = json.loads(str(f.attrs.get(layout.ATTR_VERSIONS, "{}")))
        except json.JSONDecodeError:
            then = {}
        cols = tuple(c for c in layout.columns(spec.height, spec.width, spec.wmax)
                     if c.deterministic)
        missing = [c.name for c in cols if c.name not in g]
        if missing:
            raise DatasetError(f"{path} lacks column(s) {missing}; it is not a complete f2f "
                               "dataset (f2f validate names the problems)")
        maker = SampleMaker(spec)
        out = []
        for i in indices:
            seed = sample_seed(spec.seed, i)
            if int(g[layout.SEED][i]) != seed:
                raise DatasetError(f"{path}: row {i} stores seed {int(g[layout.SEED][i])}, the "
                                   f"sample seed rule gives {seed}; the file is damaged")
            row = maker.make(i)
            diffs = []
            for c in cols:
                try:
                    stored = _value_bytes(g[c.name][i], c)
                except OSError as e:
                    raise DatasetError(f"{path}: row {i} of {c.name} is unreadable "
                                       f"({' '.join(str(e).split())}); the file is damaged: "
                                       "check it with f2f validate") from None
                new = _value_bytes(row[c.name], c)
                if stored != new:
                    k = (len(new) if len(new) != len(stored) or c.dtype == "str" else
                         int(np.count_nonzero(np.frombuffer(stored, np.uint8)
                                              != np.frombuffer(new, np.uint8))))
                    diffs.append(ColumnDiff(c.name, k, len(stored)))
            out.append(RowReplay(i, seed, tuple(c.name for c in cols), tuple(diffs)))
    from sim.gl import renderer_info

    now = renderer_info()
    if then.get("gl_renderer") and then.get("gl_renderer") != now.get("gl_renderer"):
        notes.append(f"written on renderer {then.get('gl_renderer')!r}, replayed on "
                     f"{now.get('gl_renderer')!r}")
    return out, "; ".join(notes)
