"""The lazy HDF5 dataset: shapes, resizing, dots, split, DataLoader workers, clear errors."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from datagen.errors import DatasetError
from learn import constants as C
from learn.dataset import DataConfig, F2FDataset, collate, resample_waypoints, split_indices
from learn.synthetic import fake_fk, write_synthetic_dataset


@pytest.fixture(scope="module")
def h5file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("learn_ds") / "tiny.h5"
    write_synthetic_dataset(p, n=24, seed=1, height=96, width=128)
    return p


def test_item_shapes_and_ranges(h5file: Path) -> None:
    ds = F2FDataset(h5file, DataConfig(height=48, width=64, n_waypoints=10,
                                       with_clean=True), fk=fake_fk)
    assert len(ds) == 24
    it = ds[3]
    assert it[C.KEY_RGB].shape == (3, 48, 64) and it[C.KEY_CLEAN].shape == (3, 48, 64)
    assert it[C.KEY_PICK].shape == (1, 48, 64) and it[C.KEY_WAYPOINTS].shape == (10, 7)
    assert 0.0 <= float(it[C.KEY_RGB].min()) and float(it[C.KEY_RGB].max()) <= 1.0
    assert set(np.unique(it[C.KEY_PICK].numpy())) <= {0.0, 1.0}
    assert float(it[C.KEY_LABEL]) == float(ds.labels[3])


def test_fk_and_xyz_point_sources_agree(h5file: Path) -> None:
    a = F2FDataset(h5file, DataConfig(height=48, width=64), fk=fake_fk)
    b = F2FDataset(h5file, DataConfig(height=48, width=64, point_source="xyz"))
    np.testing.assert_allclose(a.action_uv, b.action_uv, atol=1e-4)
    # The pick dot lies on the cube (pick error is small at low severity).
    with h5py.File(h5file) as f:
        sev_free = [i for i, t in enumerate(f["samples/fault_type"][()]) if t == b"none"]
    i = sev_free[0]
    pick = a[i][C.KEY_PICK][0].numpy()
    clean = F2FDataset(h5file, DataConfig(height=48, width=64, with_clean=True,
                                          point_source="xyz"))[i][C.KEY_CLEAN].numpy()
    red = (clean[0] > 0.6) & (clean[1] < 0.3)
    assert pick.sum() > 0 and (red & (pick > 0)).sum() == pick.sum()


def test_dataloader_with_workers_and_channels_last(h5file: Path) -> None:
    ds = F2FDataset(h5file, DataConfig(height=48, width=64), fk=fake_fk)
    ds[0]  # open the file in this process first: workers must reopen their own
    dl = DataLoader(ds, batch_size=8, num_workers=2, collate_fn=collate)
    batches = list(dl)
    assert sum(len(b[C.KEY_LABEL]) for b in batches) == 24
    b = batches[0]
    assert b[C.KEY_RGB].is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(b[C.KEY_RGB][1], ds[1][C.KEY_RGB])
    torch.testing.assert_close(b[C.KEY_PICK][2], ds[2][C.KEY_PICK])


def test_missing_columns_and_files_are_clear(tmp_path: Path, h5file: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        F2FDataset(tmp_path / "nope.h5")
    bad = tmp_path / "bad.h5"
    with h5py.File(h5file) as src, h5py.File(bad, "w") as dst:
        g = dst.create_group("samples")
        for k in src["samples"]:
            if k != "mask":
                src.copy(src["samples"][k], g, k)
    with pytest.raises(DatasetError, match=r"lacks column\(s\) \['mask'\]"):
        F2FDataset(bad, fk=fake_fk)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(DatasetError, match="corrupt"):
        F2FDataset(junk)


def test_split_is_stratified_disjoint_and_seeded() -> None:
    labels = np.r_[np.zeros(80, bool), np.ones(20, bool)]
    s = split_indices(labels, seed=0)
    assert (len(s.train), len(s.val), len(s.test)) == (72, 8, 20)
    assert labels[s.test].sum() == 4 and labels[s.val].sum() == 2
    allidx = np.concatenate(s)
    assert len(np.unique(allidx)) == 100
    assert all((a == b).all() for a, b in zip(s, split_indices(labels, seed=0)))
    assert not (s.test == split_indices(labels, seed=1).test).all()


def test_resample_waypoints() -> None:
    wp = np.zeros((6, 7), np.float32)
    wp[:3, 0] = [0.0, 1.0, 2.0]
    r = resample_waypoints(wp, 3, 5)
    np.testing.assert_allclose(r[:, 0], [0, 0.5, 1, 1.5, 2])
    assert not resample_waypoints(wp, 0, 4).any()


def test_table_height_is_read_from_the_file_config(tmp_path: Path) -> None:
    import json

    from learn.dataset import _table_height

    p = tmp_path / "cfg.h5"
    with h5py.File(p, "w") as f:
        assert _table_height(f) is None
        f.attrs["config"] = json.dumps({"panda": {"scene": {"table_height": 0.55}}})
        assert _table_height(f) == 0.55


def test_concat_datasets(h5file: Path) -> None:
    from learn.dataset import ConcatF2F

    cfg = DataConfig(height=48, width=64)
    a, b = F2FDataset(h5file, cfg, fk=fake_fk), F2FDataset(h5file, cfg, fk=fake_fk)
    both = ConcatF2F([a, b])
    assert len(both) == 48 and both.labels.shape == (48,)
    assert (both.labels[24:] == b.labels).all()
    torch.testing.assert_close(both[30][C.KEY_RGB], b[6][C.KEY_RGB])
    assert int(both[30][C.KEY_INDEX]) == 30


def test_outcomes_and_by_outcome_breakdown(h5file: Path) -> None:
    """Outcome names come from the file's code -> name attribute; by_outcome counts per group."""
    from learn.metrics import by_outcome

    ds = F2FDataset(h5file, DataConfig(height=48, width=64, point_source="xyz"))
    (fail_name,) = set(ds.outcomes) - {"success"}  # the synthetic file's one failure kind
    assert np.array_equal(ds.outcomes != "success", ds.labels)
    score = ds.labels.astype(float)  # a perfect predictor
    score[np.flatnonzero(ds.labels)[0]] = 0.0  # ... that misses one failure
    g = by_outcome(score, ds.outcomes, ds.failure_clean)
    n_fail = int(ds.labels.sum())
    assert g["success"] == {"n": len(ds) - n_fail, "flagged": 0.0}
    assert g[fail_name]["flagged"] == pytest.approx((n_fail - 1) / n_fail)
    assert g["fault-caused"]["n"] == n_fail and g["also-clean"]["n"] == 0
    fc = ds.labels.copy()  # now every failure happens with the clean image too
    assert by_outcome(score, ds.outcomes, fc)["also-clean"]["n"] == n_fail
    with pytest.raises(ValueError, match="lengths differ"):
        by_outcome(score[:-1], ds.outcomes, fc)
