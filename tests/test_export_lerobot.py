"""f2f export lerobot: the LeRobot v3.0 layout, checked against LeRobot's documented schema
(the lerobot package does not install beside this project's pins: docs/export.md), read
back the way LeRobotDataset reads it (datasets over the data parquet with the features
info.json declares), with frame 0's wrist image bit-identical to the HDF5's faulty_rgb
(issue 18, part 2)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from datagen import layout

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pd = pytest.importorskip("pandas")

FPS = 5
N_EP = 3
# LeRobot v3.0 (lerobot/datasets/utils.py): the info.json keys, the five default features.
INFO_KEYS = {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
             "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
             "data_path", "video_path", "features"}
DEFAULT_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
                    "index": "int64", "task_index": "int64"}
EPISODE_COLUMNS = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                   "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
                   "meta/episodes/file_index"}


@pytest.fixture(scope="module")
def exported(panda40: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from datagen.export.lerobot import export_lerobot

    return export_lerobot(panda40, tmp_path_factory.mktemp("lerobot") / "panda40_lerobot",
                          fps=FPS, limit=N_EP)


def hf_features(features: dict) -> object:
    """LeRobot's get_hf_features_from_features, as documented: image -> Image, shape (1,)
    -> Value, 1-D -> a fixed-length sequence."""
    datasets = pytest.importorskip("datasets")
    out = {}
    for key, ft in features.items():
        if ft["dtype"] == "image":
            out[key] = datasets.Image()
        elif tuple(ft["shape"]) == (1,):
            out[key] = datasets.Value(ft["dtype"])
        else:
            out[key] = datasets.List(datasets.Value(ft["dtype"]), length=ft["shape"][0])
    return datasets.Features(out)


def test_info_follows_the_v3_schema(exported: Path) -> None:
    info = json.loads((exported / "meta" / "info.json").read_text())
    assert INFO_KEYS <= set(info)
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert info["total_episodes"] == N_EP and info["total_tasks"] >= 1
    assert info["video_path"] is None  # no lossy video: images are embedded PNG
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    feats = info["features"]
    for key, dtype in DEFAULT_FEATURES.items():
        assert feats[key]["dtype"] == dtype and feats[key]["shape"] == [1]
    for key in ("observation.images.wrist", "observation.images.overview"):
        assert feats[key]["dtype"] == "image"
        assert feats[key]["shape"] == [480, 640, 3]
        assert feats[key]["names"] == ["height", "width", "channels"]
    assert feats["observation.state"]["shape"] == [9] and feats["action"]["shape"] == [9]
    assert all("/" not in k for k in feats)  # LeRobot refuses '/' in feature names
    assert info["splits"] == {"train": f"0:{N_EP}"}
    stats = json.loads((exported / "meta" / "stats.json").read_text())
    for key, ft in feats.items():
        if ft["dtype"] == "string" or key == "fault.severity":  # NaN for paper presets
            continue
        assert {"min", "max", "mean", "std", "count"} <= set(stats[key]), key
    assert np.shape(stats["observation.images.wrist"]["mean"]) == (3, 1, 1)


def test_frames_read_back_bit_identical(exported: Path, panda40: Path) -> None:
    datasets = pytest.importorskip("datasets")
    info = json.loads((exported / "meta" / "info.json").read_text())
    files = sorted((exported / "data").glob("*/*.parquet"))
    table = pa.concat_tables([pq.read_table(p) for p in files])
    assert set(table.column_names) == set(info["features"])
    assert table.num_rows == info["total_frames"]
    # As LeRobotDataset loads it: datasets over the parquet files with the declared features.
    ds = datasets.Dataset.from_parquet([str(p) for p in files],
                                       features=hf_features(info["features"]))
    eps = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert EPISODE_COLUMNS <= set(eps[0])
    tasks = pd.read_parquet(exported / "meta" / "tasks.parquet")
    assert list(tasks["task_index"]) == list(range(len(tasks)))
    index = np.asarray(ds["index"])
    assert np.array_equal(index, np.arange(len(ds)))
    with h5py.File(panda40, "r") as f:
        g = f[layout.SAMPLES]
        train = f[layout.MASK_GROUP]["train"][()]
        assert [e["sample_index"] for e in eps] == train[:N_EP].tolist()
        for ep in eps:
            i = ep["sample_index"]
            lo, hi = ep["dataset_from_index"], ep["dataset_to_index"]
            assert hi - lo == ep["length"] >= 1
            rows = ds.select(range(lo, hi))
            assert rows["episode_index"] == [ep["episode_index"]] * ep["length"]
            assert rows["frame_index"] == list(range(ep["length"]))
            np.testing.assert_allclose(rows["timestamp"], np.arange(ep["length"]) / FPS,
                                       atol=1e-6)
            assert rows["next.done"] == [False] * (ep["length"] - 1) + [True]
            color = g[layout.TARGET_COLOR].asstr()[i]
            task = tasks.index[rows["task_index"][0]]
            assert ep["tasks"] == [task] and color in task
            first = rows[0]
            # the detection frame, bit-identical (the PNG decodes to the file's array)
            wrist = np.asarray(first["observation.images.wrist"])
            assert wrist.dtype == np.uint8 and np.array_equal(wrist, g[layout.FAULTY_RGB][i])
            state = np.asarray(first["observation.state"], np.float32)
            assert np.array_equal(state[:7], g[layout.LOOK_QPOS][i])
            for key, col in (("label.outcome", layout.OUTCOME),
                             ("label.outcome_clean", layout.OUTCOME_CLEAN),
                             ("label.failure", layout.FAILURE)):
                assert rows[key] == [type(rows[key][0])(g[col][i])] * ep["length"]
            assert rows["fault.type"] == [g[layout.FAULT_TYPE].asstr()[i]] * ep["length"]
            assert json.loads(rows["fault.params"][0]) == json.loads(
                g[layout.FAULT_PARAMS].asstr()[i])
            if g[layout.WAYPOINTS_LEN][i] > 0:  # the arm moved: later frames differ
                last = np.asarray(rows[-1]["observation.state"], np.float32)
                assert not np.allclose(last[:7], state[:7])
                assert ep["length"] > 1
            actions = np.asarray(rows["action"], np.float32)
            assert actions.shape == (ep["length"], 9) and np.isfinite(actions).all()
