"""``f2f export hf``: a Panda dataset as a Hugging Face ``datasets`` parquet dataset.

Layout of ``OUT``::

    README.md                          dataset card: YAML (configs, splits) + prose
    data/train-00000-of-00001.parquet  the file's /mask/train rows, in index order
    data/validation-00000-of-00001.parquet
    data/test-00000-of-00001.parquet

Every column of the HDF5 layout (:mod:`datagen.layout`) becomes a feature: images are
``Image()`` holding lossless PNG bytes (decoded, bit-identical to the file's arrays),
``outcome``/``outcome_clean`` are ``ClassLabel`` over the outcome names and
``failure``/``failure_clean`` ``ClassLabel(["success", "failure"])``, fixed-shape arrays
``List``/``Array2D``, strings ``Value("string")``. The features travel in each parquet
file's schema metadata, so ``load_dataset("parquet" or DIR)`` restores them.

Usage::

    from datasets import load_dataset
    ds = load_dataset("out/blur_hf")                   # DatasetDict: train, validation, test
    ds["train"][0]["faulty_rgb"]                       # PIL image, 480x640
    ds["test"].with_format("torch")[0]["failure"]      # tensor(1)
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import layout, splits
from datagen.export.common import SPLIT_NAMES, Source, check_out, png, read_row, staged
from datagen.layout import OUTCOME_NAMES
from f2f.errors import F2FError

log = logging.getLogger(__name__)

FAILURE_NAMES = ("success", "failure")
BLOCK = 32  # rows encoded and written at once (one parquet row group)


class MissingExtraError(F2FError, ImportError):
    """An optional dependency of an export is not installed."""


def _datasets() -> Any:
    try:
        import datasets
    except ImportError:
        raise MissingExtraError("f2f export hf needs the Hugging Face datasets package: pip "
                                "install 'f2f[hf]'") from None
    return datasets


def features(src: Source) -> Any:
    """The ``datasets.Features`` of ``src``'s columns (see the module docstring)."""
    ds = _datasets()
    out: dict[str, Any] = {}
    for c in src.columns:
        if c.kind == "image":
            out[c.name] = ds.Image()
        elif c.name in (layout.OUTCOME, layout.OUTCOME_CLEAN):
            out[c.name] = ds.ClassLabel(names=list(OUTCOME_NAMES))
        elif c.name in (layout.FAILURE, layout.FAILURE_CLEAN):
            out[c.name] = ds.ClassLabel(names=list(FAILURE_NAMES))
        elif c.dtype == "str":
            out[c.name] = ds.Value("string")
        elif c.shape == ():
            out[c.name] = ds.Value(c.dtype)
        elif len(c.shape) == 1:
            out[c.name] = ds.List(ds.Value(c.dtype), length=c.shape[0])
        else:
            out[c.name] = ds.Array2D(shape=c.shape, dtype=c.dtype)
    return ds.Features(out)


def _value(c: layout.Column, v: Any) -> Any:
    if c.kind == "image":
        return {"bytes": png(np.asarray(v)), "path": None}
    if c.name in (layout.FAILURE, layout.FAILURE_CLEAN):
        return int(bool(v))
    if c.dtype == "str":
        return v
    a = np.asarray(v)
    return a.tolist() if a.ndim else a.item()


def export_hf(file: str | Path, out: str | Path) -> Path:
    """Write the Hugging Face dataset of ``file`` into the new directory ``out``."""
    from datagen.export.common import open_source

    ds = _datasets()
    import pyarrow.parquet as pq

    src = open_source(file)
    out = check_out(out)
    feats = features(src)
    cols = src.columns
    counts: dict[str, dict[str, int]] = {}
    with staged(out) as tmp, h5py.File(src.path, "r") as f:
        g = f[layout.SAMPLES]
        (tmp / "data").mkdir()
        for name, idx in zip(layout.SPLITS, src.split):
            hf_name = SPLIT_NAMES[name]
            if len(idx) == 0:  # a parquet file without rows is not loadable: no split at all
                log.warning("split %s of %s is empty: not exported", name, src.path)
                continue
            path = tmp / "data" / f"{hf_name}-00000-of-00001.parquet"
            writer = None
            try:
                for s in range(0, len(idx), BLOCK):
                    rows = [read_row(g, cols, int(i), src.path) for i in idx[s: s + BLOCK]]
                    batch = {c.name: [_value(c, r[c.name]) for r in rows] for c in cols}
                    table = ds.Dataset.from_dict(batch, features=feats).data.table
                    if writer is None:
                        writer = pq.ParquetWriter(path, table.schema)
                    writer.write_table(table)
            finally:
                if writer is not None:
                    writer.close()
            labels = np.asarray(g[layout.FAILURE][()])[idx]
            counts[hf_name] = {"n": len(idx), "failures": int(labels.sum())}
        outcomes = Counter(OUTCOME_NAMES[int(k)] for k in g[layout.OUTCOME][()])
        faults = Counter(str(x) for x in g[layout.FAULT_TYPE].asstr()[()])
        (tmp / "README.md").write_text(card(src, counts, outcomes, faults, feats))
    log.info("wrote %s: %s", out, counts)
    return out


def _yaml_str(s: str) -> str:
    return json.dumps(s)  # a JSON string is a valid YAML scalar


def card(src: Source, counts: dict[str, dict[str, int]], outcomes: Counter[str],
         faults: Counter[str], feats: Any) -> str:
    """The dataset card: YAML front matter a Hub or ``load_dataset`` reads, then prose built
    from the file's config, versions and counts."""
    job = src.config["job"]
    n = src.n
    size = ("n<1K" if n < 1_000 else "1K<n<10K" if n < 10_000 else "10K<n<100K"
            if n < 100_000 else "100K<n<1M")
    name = f"f2f Panda color-match, {job['preset']} preset, {n} samples"
    yaml = [
        "---",
        f"pretty_name: {_yaml_str(name)}",
        "task_categories:", "- image-classification", "- robotics",
        "tags:", "- f2f", "- mujoco", "- failure-prediction", "- camera-faults", "- simulation",
        "size_categories:", f"- {size}",
        "configs:", "- config_name: default", "  data_files:",
    ]
    for hf_name in counts:
        yaml += [f"  - split: {hf_name}", f"    path: data/{hf_name}-*.parquet"]
    yaml += ["---", ""]
    rule = ("the file's `/mask` sets" if src.split_from_file
            else "the sets the rule draws (the file predates `/mask`)")
    split_rows = "\n".join(f"| {k} | {v['n']} | {v['failures']} |" for k, v in counts.items())
    out_rows = "\n".join(f"| {k} | {outcomes.get(k, 0)} |" for k in OUTCOME_NAMES)
    fault_rows = "\n".join(f"| {k} | {v} |" for k, v in sorted(faults.items()))
    col_rows = "\n".join(
        f"| `{c.name}` | `{feats[c.name].__class__.__name__}` | {c.doc} |" for c in src.columns)
    ver_rows = "\n".join(f"| {k} | {v} |" for k, v in sorted(src.versions.items()))
    cfg = json.dumps(src.config, indent=2, sort_keys=True)
    a = src.attrs
    body = f"""# {name}

Simulated FAULT-to-FAILURE data from f2f (a MuJoCo benchmark of
camera faults in vision-based manipulation): a Franka Panda picks a colored cube and places
it on the cylinder of its color; the wrist image passes through a camera fault before HSV
detection, and the round's outcome is labelled from the simulator's ground truth. Each row
also carries the outcome the same seed had with the clean image (`outcome_clean`).

Exported by `f2f export hf` from `{src.path.name}` ({n} samples; preset `{job['preset']}`,
job seed {job['seed']}, f2f commit `{a.get(layout.ATTR_GIT, 'unknown')}`, generated
{a.get(layout.ATTR_CREATED, 'unknown')}). Sample `i` has seed
`{a.get(layout.ATTR_SEED_RULE, '')}` and is re-simulated by `f2f replay FILE --index i`.

## Loading

```python
from datasets import load_dataset
ds = load_dataset("path/to/this/directory")          # train, validation, test
row = ds["train"][0]                                 # faulty_rgb: PIL image (lossless PNG)
torch_ds = ds["train"].with_format("torch")          # images as uint8 tensors
```

## Splits

{rule}, drawn by `{splits.RULE}` with split seed {splits.DEFAULT_SEED}, test fraction
{splits.DEFAULT_TEST_FRAC} and validation fraction {splits.DEFAULT_VAL_FRAC}: stratified by
`failure`, the split `f2f train` uses by default.

| split | samples | failures |
|---|---|---|
{split_rows}

## Labels

`outcome` (ClassLabel) counts over all samples; `failure` is `outcome != success`.

| outcome | samples |
|---|---|
{out_rows}

| fault_type | samples |
|---|---|
{fault_rows}

## Columns

Images are 480x640 RGB PNG (lossless: the paper's saturated noise survives; lossy video
would not). Arrays keep the HDF5 file's fixed shapes: `waypoints` is zero padded to
`waypoints_len` rows; NaN marks a missed detection in `pick_xyz`/`place_xyz`/`pick_px`/
`place_px`/`ik_targets`.

| column | feature | meaning |
|---|---|---|
{col_rows}

## Versions (the generating environment)

| package | version |
|---|---|
{ver_rows}

## Configuration

The file's whole `config` attribute (feed it back with `f2f generate --config`):

<details><summary>config JSON</summary>

```json
{cfg}
```

</details>
"""
    return "\n".join(yaml) + body
