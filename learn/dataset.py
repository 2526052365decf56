"""A lazy PyTorch dataset over a FAULT-to-FAILURE HDF5 file (layout: docs/dataset.md).

Small per-sample columns (labels, waypoints, camera, IK targets) are read once when the
dataset is built; images are read lazily, one sample per ``__getitem__``. The HDF5 file is
opened on first use inside each process, so ``DataLoader(num_workers>0)`` works (h5py files
must not be shared across forked processes while open).

Usage::

    from learn.dataset import DataConfig, F2FDataset, split_indices
    ds = F2FDataset("blur.h5", DataConfig(height=240, width=320))
    split = split_indices(ds.labels, seed=0)               # stratified 80/20, val from train
    item = ds[0]   # dict: rgb (3,H,W), mask (3,H,W), pick/place (1,H,W), waypoints (K,7), label
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any, ClassVar, Literal

import cv2
import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from datagen.errors import DatasetError
from datagen.splits import (  # the split rule, beside the /mask sets f2f generate writes
    Split,
    kfold_split,
    split_indices,
)
from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.waypoints2img import (
    FKFunction,
    action_points_world,
    default_fk,
    dot_image,
    project_points,
)
from sim.config import Checked, Range, at_least

log = logging.getLogger(__name__)

__all__ = [
    "ConcatF2F", "DataConfig", "F2FDataset", "Split", "check_distinct", "collate",
    "file_sha256", "kfold_split", "open_dataset", "resample_waypoints", "split_indices",
]

PointSource = Literal["fk", "xyz"]


@dataclasses.dataclass(frozen=True)
class DataConfig(Checked):
    """How samples become model inputs."""

    height: int = C.INPUT_HEIGHT  # model input height [px] (images are resized to it)
    width: int = C.INPUT_WIDTH  # model input width [px]
    n_waypoints: int = 32  # the planned path resampled to this many rows (raw-waypoint models)
    # "fk": Waypoints2Img from FK of the ik_targets grasp/place rows (the paper);
    # "xyz": the file's pick_xyz/place_xyz (perception's planned points) projected instead.
    point_source: PointSource = "fk"
    with_clean: bool = False  # also return the clean frame (AEAD training and evaluation)
    cache: bool = False  # keep decoded, resized samples in memory (per process)

    RANGES: ClassVar[dict[str, Range]] = {
        "height": at_least(16, "px"), "width": at_least(16, "px"), "n_waypoints": at_least(1),
    }


_SHA_CACHE: dict[tuple[str, int, int], str] = {}


def file_sha256(path: str | os.PathLike[str], chunk: int = 1 << 22) -> str:
    """SHA-256 of a file's bytes (hex), as stored in checkpoints (memoized per size+mtime).

    Several files joined by "+" (a :class:`ConcatF2F` path): the SHA-256 of their hashes.
    """
    if "+" in str(path) and not os.path.exists(path):
        hs = [file_sha256(p, chunk) for p in str(path).split("+")]
        return hashlib.sha256("".join(hs).encode()).hexdigest()
    st = os.stat(path)
    key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
    if key in _SHA_CACHE:
        return _SHA_CACHE[key]
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    _SHA_CACHE[key] = h.hexdigest()
    return _SHA_CACHE[key]


def resample_waypoints(wp: np.ndarray, n_valid: int, k: int) -> np.ndarray:
    """The first ``n_valid`` rows of ``wp`` (Wmax,7) resampled to ``k`` evenly spaced rows.

    Zeros when no waypoint is valid (planning failed).
    """
    if n_valid <= 0:
        return np.zeros((k, wp.shape[1]), dtype=np.float32)
    rows = wp[:n_valid].astype(np.float64)
    if n_valid == 1:
        return np.repeat(rows, k, axis=0).astype(np.float32)
    s = np.linspace(0.0, n_valid - 1, k)
    src = np.arange(n_valid)
    return np.stack([np.interp(s, src, rows[:, j]) for j in range(rows.shape[1])], 1).astype(
        np.float32
    )


def _table_height(f: h5py.File) -> float | None:
    """scene.table_height of the generating Panda config (root attribute ``config``)."""
    raw = f.attrs.get("config")
    if raw is None:
        return None
    try:
        cfg = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
        return float(cfg["panda"]["scene"]["table_height"])
    except (ValueError, KeyError, TypeError):
        log.warning("could not read panda.scene.table_height from the file's config; "
                    "Waypoints2Img uses the simulator's default table height")
        return None


def _decode_strings(a: np.ndarray) -> np.ndarray:
    return np.array([x.decode() if isinstance(x, bytes) else str(x) for x in a], dtype=object)


class F2FDataset(Dataset[dict[str, torch.Tensor]]):
    """Samples of one f2f HDF5 file as model inputs.

    Args:
        path: the dataset file.
        config: input size and options.
        fk: forward kinematics for Waypoints2Img (default: ``sim.panda.kinematics``).

    Each item is a dict of tensors, keys from :mod:`learn.constants`: ``rgb`` and ``mask``
    (3,H,W) float32 in [0,1], ``pick`` and ``place`` (1,H,W) dot images, ``waypoints`` (K,7),
    ``label`` (failure, 0/1), ``is_faulty``, ``index``, and ``clean`` when ``with_clean``.

    Raises:
        DatasetError: missing file, missing columns or wrong shapes (the message names them).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        config: DataConfig | None = None,
        fk: FKFunction | None = None,
    ) -> None:
        self.path = Path(path)
        self.config = config or DataConfig()
        self._h5: h5py.File | None = None
        self._pid: int | None = None
        self._cache: dict[int, dict[str, np.ndarray]] = {}
        if not self.path.is_file():
            raise DatasetError(f"dataset file {str(self.path)!r} does not exist; generate it "
                               "with `f2f generate ... --out FILE` or pass the right path")
        try:
            with h5py.File(self.path, "r") as f:
                self._read_small(f, fk)
        except OSError as e:
            if isinstance(e, DatasetError):
                raise
            raise DatasetError(f"cannot read {str(self.path)!r} as HDF5 ({e}); the file is "
                               "corrupt or truncated: regenerate it") from e

    # ---- construction -------------------------------------------------------------------
    def _required(self) -> list[str]:
        cols = [C.COL_FAULTY_RGB, C.COL_MASK, C.COL_FAILURE, C.COL_WAYPOINTS,
                C.COL_WAYPOINTS_LEN, C.COL_CAMERA_K, C.COL_CAMERA_POSE]
        if self.config.point_source == "fk":
            cols.append(C.COL_IK_TARGETS)
        else:
            cols += [C.COL_PICK_XYZ, C.COL_PLACE_XYZ]
        if self.config.with_clean:
            cols += [C.COL_CLEAN_RGB, C.COL_FAULT_TYPE]
        return cols

    def _read_small(self, f: h5py.File, fk: FKFunction | None) -> None:
        if C.SAMPLES_GROUP not in f:
            raise DatasetError(f"{str(self.path)!r} has no /{C.SAMPLES_GROUP} group; it is not "
                               "an f2f dataset (docs/dataset.md)")
        g = f[C.SAMPLES_GROUP]
        missing = [c for c in self._required() if c not in g]
        if missing:
            raise DatasetError(
                f"{str(self.path)!r} lacks column(s) {missing} under /{C.SAMPLES_GROUP} "
                f"(has {sorted(g.keys())}); regenerate it with the docs/dataset.md layout"
            )
        n = int(g[C.COL_FAILURE].shape[0])
        for c in self._required():
            if g[c].shape[0] != n:
                raise DatasetError(f"column {c!r} has {g[c].shape[0]} rows, expected {n}")
        for c in (C.COL_FAULTY_RGB, C.COL_MASK) + ((C.COL_CLEAN_RGB,) if
                                                   self.config.with_clean else ()):
            if len(g[c].shape) != 4 or g[c].shape[-1] != 3:
                raise DatasetError(f"column {c!r} has shape {g[c].shape}, expected (N,H,W,3)")
        self.n = n
        self.raw_hw = tuple(int(s) for s in g[C.COL_FAULTY_RGB].shape[1:3])
        self.labels = np.asarray(g[C.COL_FAILURE][()]).astype(bool)
        if C.COL_FAULT_TYPE in g:
            self.fault_types = _decode_strings(g[C.COL_FAULT_TYPE][()])
        else:
            self.fault_types = np.full(n, "unknown", dtype=object)
        # Ground-truth outcome names and the clean-image counterfactual, for per-outcome
        # evaluation only (never a model input); "unknown" / False where a file lacks them.
        self.outcomes = np.full(n, "unknown", dtype=object)
        if C.COL_OUTCOME in g and C.ATTR_NAMES in g[C.COL_OUTCOME].attrs:
            outcome_names = _decode_strings(g[C.COL_OUTCOME].attrs[C.ATTR_NAMES])
            codes = np.asarray(g[C.COL_OUTCOME][()], dtype=np.int64)
            ok = (codes >= 0) & (codes < len(outcome_names))
            self.outcomes[ok] = outcome_names[codes[ok]]
        self.failure_clean = (np.asarray(g[C.COL_FAILURE_CLEAN][()]).astype(bool)
                              if C.COL_FAILURE_CLEAN in g else np.zeros(n, bool))
        wp = np.asarray(g[C.COL_WAYPOINTS][()], dtype=np.float32)
        wl = np.asarray(g[C.COL_WAYPOINTS_LEN][()], dtype=np.int64)
        if wp.ndim != 3 or wp.shape[-1] != 7:
            raise DatasetError(f"waypoints has shape {wp.shape}, expected (N,Wmax,7)")
        k = self.config.n_waypoints
        self.waypoints = np.stack(
            [resample_waypoints(wp[i], int(min(wl[i], wp.shape[1])), k) for i in range(n)]
        ) if n else np.zeros((0, k, 7), np.float32)
        cam_k = np.asarray(g[C.COL_CAMERA_K][()], dtype=np.float64)
        cam_t = np.asarray(g[C.COL_CAMERA_POSE][()], dtype=np.float64)
        if self.config.point_source == "fk":
            ds = g[C.COL_IK_TARGETS]
            if C.ATTR_NAMES not in ds.attrs:
                raise DatasetError("ik_targets has no 'names' attribute; regenerate the dataset")
            names = [x.decode() if isinstance(x, bytes) else str(x)
                     for x in ds.attrs[C.ATTR_NAMES]]
            ik = np.asarray(ds[()], dtype=np.float64)
            if fk is None:
                fk = default_fk(_table_height(f))
            xyz = np.stack([action_points_world(ik[i], names, fk) for i in range(n)]) if n \
                else np.zeros((0, 2, 3))
        else:
            xyz = np.stack([np.asarray(g[C.COL_PICK_XYZ][()], np.float64),
                            np.asarray(g[C.COL_PLACE_XYZ][()], np.float64)], axis=1)
        # (N,2,2) raw-image pixels of the pick and place action points; NaN = no dot.
        self.action_uv = np.stack(
            [project_points(xyz[i], cam_k[i], cam_t[i]) for i in range(n)]
        ) if n else np.zeros((0, 2, 2))
        # Scale pixels from the file's image size to the 480x640 convention of dot_image.
        self.action_uv = self.action_uv * (C.RAW_HEIGHT / self.raw_hw[0])

    # ---- access --------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.n

    def __getstate__(self) -> dict[str, Any]:  # never pickle an open h5py handle
        state = self.__dict__.copy()
        state["_h5"] = None
        state["_pid"] = None
        return state

    def _file(self) -> h5py.File:
        if self._h5 is None or self._pid != os.getpid():
            self._h5 = h5py.File(self.path, "r")
            self._pid = os.getpid()
        return self._h5

    def close(self) -> None:
        """Close this process's file handle (reopened on next access)."""
        if self._h5 is not None and self._pid == os.getpid():
            self._h5.close()
        self._h5 = None

    def _resize(self, img: np.ndarray) -> np.ndarray:
        h, w = self.config.height, self.config.width
        if img.shape[:2] == (h, w):
            return np.ascontiguousarray(img)
        return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)

    def _load(self, i: int) -> dict[str, np.ndarray]:
        if i in self._cache:
            return self._cache[i]
        g = self._file()[C.SAMPLES_GROUP]
        cols = {C.KEY_RGB: C.COL_FAULTY_RGB, C.KEY_MASK: C.COL_MASK}
        if self.config.with_clean:
            cols[C.KEY_CLEAN] = C.COL_CLEAN_RGB
        out = {}
        for key, col in cols.items():
            try:
                raw = g[col][i]
            except OSError as e:  # a damaged chunk: its checksum or its decompression fails
                raise DatasetError(
                    f"{self.path}: row {i} of {col} is unreadable ({' '.join(str(e).split())});"
                    " the file is damaged: check it with `f2f validate`, then regenerate it"
                ) from None
            out[key] = self._resize(raw)
        if self.config.cache:
            self._cache[i] = out
        return out

    def dots(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The pick and place dot images of sample ``i``, (H,W) float32 each."""
        h, w = self.config.height, self.config.width
        return (dot_image(self.action_uv[i, 0], h, w), dot_image(self.action_uv[i, 1], h, w))

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        i = int(i)
        if not 0 <= i < self.n:
            raise IndexError(f"sample {i} out of range [0, {self.n})")
        imgs = self._load(i)
        pick, place = self.dots(i)
        # (3,H,W) views of the HWC arrays: NHWC memory, which collate() keeps (see there).
        item = {k: torch.from_numpy(v).permute(2, 0, 1).float().div_(255.0)
                for k, v in imgs.items()}
        item[C.KEY_PICK] = torch.from_numpy(pick)[None]
        item[C.KEY_PLACE] = torch.from_numpy(place)[None]
        item[C.KEY_WAYPOINTS] = torch.from_numpy(self.waypoints[i])
        item[C.KEY_LABEL] = torch.tensor(float(self.labels[i]))
        item[C.KEY_FAULTY] = torch.tensor(float(self.fault_types[i] != C.FAULT_NONE))
        item[C.KEY_INDEX] = torch.tensor(i, dtype=torch.int64)
        return item


IMAGE_KEYS = (C.KEY_RGB, C.KEY_MASK, C.KEY_CLEAN, C.KEY_PICK, C.KEY_PLACE)


def collate(items: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack items into a batch; images come out (B,C,H,W) in channels_last memory.

    NHWC is the HDF5 files' own layout and the fast path of the CPU convolutions
    (learn.models.mfp_fast), so one copy builds the batch in it.
    """
    out: dict[str, torch.Tensor] = {}
    for k in items[0]:
        first = items[0][k]
        if k in IMAGE_KEYS and first.dim() == 3:
            c, h, w = first.shape
            if c == 1:
                batch = torch.stack([it[k] for it in items])
                out[k] = batch.as_strided(batch.shape, (h * w, 1, w, 1))
            else:
                batch = torch.empty((len(items), c, h, w), dtype=first.dtype,
                                    memory_format=torch.channels_last)
                for i, it in enumerate(items):
                    batch[i].copy_(it[k])
                out[k] = batch
        else:
            out[k] = torch.stack([it[k] for it in items])
    return out


class ConcatF2F(Dataset[dict[str, torch.Tensor]]):
    """Several f2f files as one dataset (e.g. the paper's Combination = Blur + Noise).

    Rows are numbered file after file; ``labels``, ``fault_types``, ``outcomes`` and
    ``failure_clean`` are concatenated. All
    parts must share one :class:`DataConfig`.
    """

    def __init__(self, parts: list[F2FDataset]) -> None:
        if not parts or len({p.config for p in parts}) != 1:
            raise InvalidParameterError("ConcatF2F needs one or more datasets of one DataConfig")
        self.parts = parts
        self.config = parts[0].config
        self.path = "+".join(str(p.path) for p in parts)
        self.offsets = np.cumsum([0] + [len(p) for p in parts])
        self.n = int(self.offsets[-1])
        self.labels = np.concatenate([p.labels for p in parts])
        self.fault_types = np.concatenate([p.fault_types for p in parts])
        self.outcomes = np.concatenate([p.outcomes for p in parts])
        self.failure_clean = np.concatenate([p.failure_clean for p in parts])

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        i = int(i)
        if not 0 <= i < self.n:
            raise IndexError(f"sample {i} out of range [0, {self.n})")
        k = int(np.searchsorted(self.offsets, i, side="right") - 1)
        item = self.parts[k][i - int(self.offsets[k])]
        item[C.KEY_INDEX] = torch.tensor(i, dtype=torch.int64)
        return item

    def close(self) -> None:
        for p in self.parts:
            p.close()


def open_dataset(
    paths: str | os.PathLike[str] | list[str] | list[os.PathLike[str]] | tuple[str, ...],
    config: DataConfig | None = None,
) -> F2FDataset | ConcatF2F:
    """One file, or several as one :class:`ConcatF2F` (also a ``"a.h5+b.h5"`` string)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = str(paths).split("+")
    parts = [str(p) for p in paths]
    if len(parts) == 1:
        return F2FDataset(parts[0], config)
    datasets = [F2FDataset(p, config) for p in parts]  # each file exists and is a dataset
    check_distinct(parts)
    return ConcatF2F(datasets)


def _row_digests(path: str) -> list[bytes]:
    """A digest of each row's stored ``faulty_rgb`` bytes (the compressed chunk, not decoded)."""
    with h5py.File(path, "r") as f:
        ds = f[C.SAMPLES_GROUP][C.COL_FAULTY_RGB]
        zeros = (0,) * (ds.ndim - 1)
        per_row = ds.chunks is not None and ds.chunks[0] == 1
        out = []
        for r in range(ds.shape[0]):
            raw = ds.id.read_direct_chunk((r, *zeros))[1] if per_row else ds[r].tobytes()
            out.append(hashlib.blake2b(raw, digest_size=16).digest())
    return out


def check_distinct(paths: list[str]) -> dict[tuple[str, str], int]:
    """Refuse a file given twice (by content); report rows that repeat across the files.

    Rows are compared by their stored faulty image bytes: the same sample generated twice
    (the same sample seed and config, e.g. ``--n 2000`` and ``--n 4000`` of one job seed) is
    byte-identical, and would fall on both sides of a train/test split. Returns
    ``{(earlier file, later file): repeated rows}`` (each pair is also logged).

    Raises:
        InvalidParameterError: two of ``paths`` have the same content (SHA-256).
    """
    by_sha: dict[str, str] = {}
    for p in paths:
        sha = file_sha256(p)
        if sha in by_sha:
            first = by_sha[sha]
            same = Path(first).resolve() == Path(p).resolve()
            what = (f"--data lists {p} twice" if same else
                    f"--data {first} and {p} have the same content (sha256 {sha[:12]}...)")
            raise InvalidParameterError(
                f"{what}; give each dataset once (a repeated file puts copies of training rows "
                "in the test split)"
            )
        by_sha[sha] = p
    seen: dict[bytes, str] = {}
    repeats: dict[tuple[str, str], int] = {}
    for p in paths:
        for d in _row_digests(p):
            first = seen.setdefault(d, p)
            if first != p:
                repeats[(first, p)] = repeats.get((first, p), 0) + 1
    for (a, b), k in repeats.items():
        log.warning("%d rows of %s repeat rows of %s (byte-identical faulty images): a repeated "
                    "row can fall in both the training and the test split", k, b, a)
    return repeats


def joined_path(paths: str | list[str]) -> str:
    """The ``"+"``-joined name of several files (what :func:`file_sha256` accepts)."""
    return paths if isinstance(paths, str) else "+".join(str(p) for p in paths)
