"""Check a dataset file: schema, shapes, dtypes, counts, label consistency, the ``/mask``
split sets, readability (``f2f validate``: :mod:`bench.commands.validate`).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import h5py
import numpy as np

from datagen import layout
from datagen.errors import DatasetError
from datagen.layout import OUTCOME_NAMES
from datagen.sample import sample_seed
from datagen.splits import check_masks
from f2f.errors import F2FError

log = logging.getLogger(__name__)

REQUIRED_ATTRS = (
    layout.ATTR_SCHEMA, layout.ATTR_N, layout.ATTR_CONFIG, layout.ATTR_JOB_KEY,
    layout.ATTR_VERSIONS, layout.ATTR_GIT, layout.ATTR_MJCF, layout.ATTR_SEED,
)
BLOCK = 256  # rows read at once when checking small columns


def _open(path: Path) -> h5py.File:
    if not path.exists():
        raise DatasetError(f"{path}: no such file; generate it with `f2f generate --out {path}`")
    if not h5py.is_hdf5(path):
        raise DatasetError(
            f"{path}: not an HDF5 file (wrong file, or its header is damaged); regenerate it "
            "with f2f generate"
        )
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(
            f"{path}: cannot be opened as HDF5 ({e}); the file is truncated or corrupt: "
            "regenerate it with f2f generate (a rerun of the same command resumes)"
        ) from None


def _read_all(ds: h5py.Dataset, image: bool, problems: list[str], quick: bool) -> np.ndarray | None:
    """Read a whole dataset (images: chunk by chunk, checksums verified, nothing kept).

    Unreadable blocks are recorded in ``problems``; returns None for images or on errors.
    """
    if image and quick:
        return None
    n = ds.shape[0]
    step = 1 if image else max(BLOCK, ds.chunks[0] if ds.chunks else BLOCK)
    blocks: list[np.ndarray] = []
    bad = 0
    for s in range(0, n, step):
        try:
            block = ds[s : s + step]
        except (OSError, ValueError, RuntimeError) as e:
            bad += 1
            if bad <= 5:
                problems.append(f"{ds.name}: rows {s}..{min(n, s + step) - 1} unreadable ({e})")
            continue
        if not image:
            blocks.append(block)
    if bad > 5:
        problems.append(f"{ds.name}: {bad} unreadable blocks in all")
    if bad or image:
        return None
    return np.concatenate(blocks) if blocks else np.empty(ds.shape, dtype=ds.dtype)


def check_file(path: Path, quick: bool = False) -> tuple[int, list[str]]:
    """Return (number of samples, problems) for the dataset at ``path``.

    Raises:
        DatasetError: the file cannot be opened as an HDF5 file at all.
    """
    path = Path(path)
    problems: list[str] = []
    f = _open(path)
    try:
        with f:
            return _check_open(f, problems, quick)
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as e:
        problems.append(f"file structure unreadable ({type(e).__name__}: {e}); the file is "
                        "corrupt: regenerate it")
        return 0, problems


def _check_open(f: h5py.File, problems: list[str], quick: bool) -> tuple[int, list[str]]:
    for a in REQUIRED_ATTRS:
        if a not in f.attrs:
            problems.append(f"missing file attribute {a!r}")
    version = int(f.attrs.get(layout.ATTR_SCHEMA, -1))
    if version != layout.SCHEMA_VERSION:
        problems.append(f"schema_version {version}, this f2f reads {layout.SCHEMA_VERSION}")
    forest = False
    try:
        config = json.loads(str(f.attrs.get(layout.ATTR_CONFIG, "{}")))
        if config.get("job", {}).get("scene") == "forest":
            from datagen.forest_jobs import columns_from_config

            forest, wmax = True, 0
            forest_cols = columns_from_config(config)
        else:
            cam = config["panda"]["camera"]
            h, w = int(cam["height"]), int(cam["width"])
            wmax = int(config["job"]["wmax"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, F2FError) as e:
        problems.append(f"attribute 'config' is not the expected JSON ({e}); cannot check shapes")
        return 0, problems
    try:
        json.loads(str(f.attrs.get(layout.ATTR_VERSIONS, "{}")))
    except json.JSONDecodeError:
        problems.append("attribute 'versions' is not JSON")
    n = int(f.attrs.get(layout.ATTR_N, -1))
    if layout.SAMPLES not in f:
        problems.append(f"no /{layout.SAMPLES} group")
        return n, problems
    g = f[layout.SAMPLES]
    cols = forest_cols if forest else layout.columns(h, w, wmax)
    known = {c.name for c in cols}
    for extra in sorted(set(g) - known):
        problems.append(f"unexpected dataset /samples/{extra}")
    data: dict[str, np.ndarray] = {}
    for c in cols:
        if c.name not in g:
            if not c.optional:
                problems.append(f"missing dataset /samples/{c.name}")
            continue
        try:
            ds = g[c.name]
        except (OSError, KeyError, ValueError) as e:
            problems.append(f"/samples/{c.name}: unreadable object header ({e})")
            continue
        if not isinstance(ds, h5py.Dataset):
            problems.append(f"/samples/{c.name} is not a dataset")
            continue
        if ds.shape != (n, *c.shape):
            problems.append(f"/samples/{c.name}: shape {ds.shape}, expected {(n, *c.shape)}")
            continue
        if c.dtype == "str":
            if h5py.check_string_dtype(ds.dtype) is None:
                problems.append(f"/samples/{c.name}: dtype {ds.dtype}, expected a string")
                continue
        elif ds.dtype != np.dtype(c.dtype):
            problems.append(f"/samples/{c.name}: dtype {ds.dtype}, expected {c.dtype}")
            continue
        arr = _read_all(ds, c.kind == "image", problems, quick)
        if arr is not None:
            data[c.name] = arr
    if forest:
        from datagen.forest_jobs import check_rows

        check_rows(data, n, problems)
        _check_seeds(f, data, n, problems)
    else:
        _check_labels(f, data, n, wmax, problems)
        problems.extend(check_masks(f, data.get(layout.FAILURE), n))
    return n, problems


def _check_seeds(f: h5py.File, d: dict[str, np.ndarray], n: int, problems: list[str]) -> None:
    if layout.SAMPLE_INDEX in d:
        bad = d[layout.SAMPLE_INDEX] != np.arange(n)
        if bad.any():
            problems.append(f"/samples/sample_index is not 0..{n - 1} in order at "
                            f"{_bad_rows(bad)}")
    if layout.SEED in d and layout.ATTR_SEED in f.attrs:
        job_seed = int(f.attrs[layout.ATTR_SEED])
        expect = np.asarray([sample_seed(job_seed, i) for i in range(n)], dtype=np.int64)
        bad = d[layout.SEED] != expect
        if bad.any():
            problems.append(f"/samples/seed does not follow the sample seed rule at "
                            f"{_bad_rows(bad)}")


def _bad_rows(mask: np.ndarray) -> str:
    rows = np.flatnonzero(mask)
    more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
    return f"rows {rows[:5].tolist()}{more}"


def _check_labels(f: h5py.File, d: dict[str, np.ndarray], n: int, wmax: int,
                  problems: list[str]) -> None:
    g = f[layout.SAMPLES]
    for name in (layout.OUTCOME, layout.OUTCOME_CLEAN):
        if name in g:
            names = [str(x) for x in g[name].attrs.get(layout.ATTR_NAMES, [])]
            if names != list(OUTCOME_NAMES):
                problems.append(f"/samples/{name}: attribute names {names}, expected "
                                f"{list(OUTCOME_NAMES)}")
        if name in d:
            bad = (d[name] < 0) | (d[name] >= len(OUTCOME_NAMES))
            if bad.any():
                problems.append(f"/samples/{name}: codes out of range 0..{len(OUTCOME_NAMES) - 1}"
                                f" at {_bad_rows(bad)}")
    for fail, out in ((layout.FAILURE, layout.OUTCOME),
                      (layout.FAILURE_CLEAN, layout.OUTCOME_CLEAN)):
        if fail in d and out in d:
            bad = d[fail] != (d[out] != layout.SUCCESS_CODE)
            if bad.any():
                problems.append(f"/samples/{fail} disagrees with {out} != success at "
                                f"{_bad_rows(bad)}")
    if layout.WAYPOINTS_LEN in d:
        wl = d[layout.WAYPOINTS_LEN]
        bad = (wl < 0) | (wl > wmax)
        if bad.any():
            problems.append(f"/samples/waypoints_len outside 0..{wmax} at {_bad_rows(bad)}")
    _check_seeds(f, d, n, problems)
    if layout.FAULT_TYPE in d and layout.OUTCOME in d and layout.OUTCOME_CLEAN in d:
        none = layout.NO_FAULT
        clean = np.asarray([x in (none, none.encode()) for x in d[layout.FAULT_TYPE]])
        bad = clean & (d[layout.OUTCOME] != d[layout.OUTCOME_CLEAN])
        if bad.any():
            problems.append(f"clean samples whose outcome_clean differs from outcome at "
                            f"{_bad_rows(bad)}")
    for name in (layout.FAULT_PARAMS, layout.DETECTIONS, layout.CONTACT_PAIRS, layout.TIMINGS):
        if name in d:
            bad = np.zeros(n, dtype=bool)
            for i, s in enumerate(d[name]):
                try:
                    json.loads(s)
                except (json.JSONDecodeError, UnicodeDecodeError, TypeError):
                    bad[i] = True
            if bad.any():
                problems.append(f"/samples/{name}: not JSON at {_bad_rows(bad)}")
