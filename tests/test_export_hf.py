"""f2f export hf: a 40-sample dataset read back with datasets.load_dataset and
with_format("torch") has the file's image bytes and labels, split as its /mask says
(issue 18, part 2)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from datagen import layout

datasets = pytest.importorskip("datasets")


@pytest.fixture(scope="module")
def exported(panda40: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from datagen.export.hf import export_hf

    return export_hf(panda40, tmp_path_factory.mktemp("hf") / "panda40_hf")


IMAGES = (layout.FAULTY_RGB, layout.CLEAN_RGB, layout.MASK)
LABELS = (layout.OUTCOME, layout.FAILURE, layout.OUTCOME_CLEAN, layout.FAILURE_CLEAN)


def test_load_dataset_reads_identical_images_and_labels(exported: Path, panda40: Path,
                                                        tmp_path: Path) -> None:
    # A cache of its own: datasets keys its cache of a local directory by the directory's
    # name, so a ~/.cache from an earlier run of this test served that run's rows.
    ds = datasets.load_dataset(str(exported), cache_dir=str(tmp_path / "hf_cache"))
    with h5py.File(panda40, "r") as f:
        g = f[layout.SAMPLES]
        masks = {name: f[layout.MASK_GROUP][name][()] for name in layout.SPLITS}
        names = {"train": "train", "val": "validation", "test": "test"}
        present = {names[k]: v for k, v in masks.items() if len(v)}
        assert set(ds) == set(present)
        assert sum(len(ds[k]) for k in ds) == 40
        feats = ds["train"].features
        assert isinstance(feats[layout.FAULTY_RGB], datasets.Image)
        assert isinstance(feats[layout.OUTCOME], datasets.ClassLabel)
        assert feats[layout.OUTCOME].names == list(layout.OUTCOME_NAMES)
        assert feats[layout.FAILURE].names == ["success", "failure"]
        for split, idx in present.items():
            part = ds[split]
            assert part[layout.SAMPLE_INDEX] == idx.tolist()  # the file's split, in order
            torch_part = part.with_format("torch")
            for k, i in enumerate(idx):
                row, trow = part[k], torch_part[k]
                for col in IMAGES:
                    want = g[col][i]
                    got = np.asarray(row[col])
                    assert got.dtype == np.uint8 and np.array_equal(got, want), (split, i, col)
                    t = trow[col].numpy()  # torch: (C, H, W) uint8
                    assert t.dtype == np.uint8
                    assert np.array_equal(np.moveaxis(t, 0, -1) if t.shape[0] == 3 else t, want)
                for col in LABELS:
                    assert row[col] == int(g[col][i]), (split, i, col)
                    assert int(trow[col]) == int(g[col][i])
                assert row[layout.FAULT_TYPE] == g[layout.FAULT_TYPE].asstr()[i]
                assert json.loads(row[layout.FAULT_PARAMS]) == json.loads(
                    g[layout.FAULT_PARAMS].asstr()[i])
                np.testing.assert_array_equal(np.asarray(row[layout.WAYPOINTS], np.float32),
                                              g[layout.WAYPOINTS][i])
                np.testing.assert_array_equal(trow[layout.IK_TARGETS].numpy(),
                                              g[layout.IK_TARGETS][i])  # NaN where unsolved


def test_the_card_is_built_from_the_file(exported: Path, panda40: Path) -> None:
    card = (exported / "README.md").read_text()
    with h5py.File(panda40, "r") as f:
        versions = json.loads(f.attrs[layout.ATTR_VERSIONS])
        git = f.attrs[layout.ATTR_GIT]
        config = json.loads(f.attrs[layout.ATTR_CONFIG])
    assert card.startswith("---\n") and "configs:" in card
    assert "path: data/train-*.parquet" in card
    assert f"| mujoco | {versions['mujoco']} |" in card
    assert str(git) in card
    start = card.index("```json\n") + len("```json\n")
    assert json.loads(card[start: card.index("```", start)]) == config
    assert "40 samples" in card
