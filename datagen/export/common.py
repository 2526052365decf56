"""What both exports share: the source file checked and described, the output directory
written atomically, lossless PNG encoding."""

from __future__ import annotations

import json
import logging
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import h5py
import numpy as np

from datagen import layout, splits
from datagen.errors import DatasetError
from f2f.errors import InvalidParameterError
from f2f.paths import input_file, output_dir

log = logging.getLogger(__name__)

# f2f's split names and the Hugging Face / LeRobot ones.
SPLIT_NAMES = {"train": "train", "val": "validation", "test": "test"}


@dataclass(frozen=True)
class Source:
    """A Panda dataset to export: its path, attributes and split sets."""

    path: Path
    n: int
    config: dict[str, Any]
    versions: dict[str, str]
    attrs: dict[str, str]  # git_commit, created_utc, preset, job_seed, sample_seed_rule
    split: splits.Split
    split_from_file: bool  # False: the file predates /mask; the same rule drew the sets
    height: int
    width: int
    wmax: int

    @property
    def columns(self) -> tuple[layout.Column, ...]:
        return layout.columns(self.height, self.width, self.wmax)

    def split_of(self) -> np.ndarray:
        """(n,) the f2f split name of each row."""
        out = np.empty(self.n, dtype=object)
        for name, idx in zip(layout.SPLITS, self.split):
            out[idx] = name
        return out


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def open_source(value: str | os.PathLike[str]) -> Source:
    """Check ``value`` is a readable Panda f2f dataset and describe it.

    Raises:
        InvalidParameterError: missing, a directory, a forest dataset.
        DatasetError: not HDF5, truncated, without the f2f attributes or columns.
    """
    path = input_file(value, "FILE")
    if not h5py.is_hdf5(path):
        raise DatasetError(f"{path}: not an HDF5 file (wrong file, or its header is damaged); "
                           "name an f2f dataset")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(f"{path}: cannot be opened as HDF5 ({' '.join(str(e).split())}); "
                           "the file is truncated or corrupt: regenerate it") from None
    with f:
        raw = f.attrs.get(layout.ATTR_CONFIG)
        if raw is None or layout.SAMPLES not in f:
            raise DatasetError(f"{path} has no 'config' attribute or /samples group; it is not "
                               "an f2f dataset (docs/dataset.md)")
        try:
            config = json.loads(_text(raw))
            scene = config["job"]["scene"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise DatasetError(f"{path}: its 'config' attribute is not f2f's ({e})") from None
        if scene != "panda":
            raise InvalidParameterError(f"{path} is a {scene} dataset; f2f export writes Panda "
                                        "datasets")
        try:
            versions = json.loads(_text(f.attrs.get(layout.ATTR_VERSIONS, "{}")))
        except json.JSONDecodeError:
            versions = {}
        g = f[layout.SAMPLES]
        cam = config["panda"]["camera"]
        h, w, wmax = int(cam["height"]), int(cam["width"]), int(config["job"]["wmax"])
        missing = [c.name for c in layout.columns(h, w, wmax) if c.name not in g]
        if missing:
            raise DatasetError(f"{path} lacks column(s) {missing}; it is not a complete f2f "
                               "dataset (f2f validate names the problems)")
        n = int(g[layout.FAILURE].shape[0])
        split = splits.read_masks(f)
        from_file = split is not None
        if split is None:
            log.warning("%s has no /mask split sets (written before they existed): exporting "
                        "the split the same rule draws (%s)", path, splits.RULE)
            split = splits.default_split(np.asarray(g[layout.FAILURE][()]))
        else:
            problems = splits.check_masks(f, np.asarray(g[layout.FAILURE][()]), n)
            if problems:
                raise DatasetError(f"{path}: {problems[0]}; check it with f2f validate")
        attrs = {k: _text(f.attrs[k]) for k in (layout.ATTR_GIT, layout.ATTR_CREATED,
                                                layout.ATTR_PRESET, layout.ATTR_SEED,
                                                layout.ATTR_SEED_RULE) if k in f.attrs}
    return Source(path, n, config, versions, attrs, split, from_file, h, w, wmax)


def check_out(value: str | os.PathLike[str]) -> Path:
    """``--out DIR``: a directory that does not exist yet (or is empty)."""
    out = output_dir(value, "--out")
    if out.exists() and any(out.iterdir()):
        raise InvalidParameterError(f"--out {out} exists and is not empty; choose a new "
                                    "directory (an export is never written over another)")
    tmp = out.with_name(out.name + ".tmp")
    if tmp.exists():
        raise InvalidParameterError(f"{tmp} exists (an interrupted export?); remove it, then "
                                    "rerun")
    return out


@contextmanager
def staged(out: Path) -> Iterator[Path]:
    """Write into ``OUT.tmp``; on success it becomes ``OUT``, on failure it is removed."""
    tmp = out.with_name(out.name + ".tmp")
    tmp.mkdir(parents=True)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        out.rmdir()  # empty (check_out)
    os.replace(tmp, out)


def png(rgb: np.ndarray) -> bytes:
    """Lossless PNG bytes of an (H, W, 3) uint8 RGB image (fast zlib level 1)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray:
    """(H, W, 3) uint8 RGB of PNG bytes."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError("not a decodable PNG image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_row(g: h5py.Group, cols: tuple[layout.Column, ...], i: int, path: Path
             ) -> dict[str, Any]:
    """Row ``i`` of ``cols`` (strings decoded); an unreadable chunk is a DatasetError."""
    out: dict[str, Any] = {}
    for c in cols:
        try:
            v = g[c.name][i]
        except OSError as e:
            raise DatasetError(f"{path}: row {i} of {c.name} is unreadable "
                               f"({' '.join(str(e).split())}); the file is damaged: check it "
                               "with f2f validate") from None
        out[c.name] = _text(v) if c.dtype == "str" else v
    return out
