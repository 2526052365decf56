"""``f2f export lerobot``: a Panda dataset as a LeRobot v3.0 dataset, one episode per sample
re-simulated from its stored seed and config at a fixed frame rate.

Layout of ``OUT`` (LeRobot's ``CODEBASE_VERSION = "v3.0"``)::

    meta/info.json                          schema: fps, features, path templates, splits
    meta/stats.json                         per-feature min/max/mean/std/count
    meta/tasks.parquet                      task string (index) -> task_index
    meta/episodes/chunk-000/file-000.parquet  per episode: length, tasks, data file, row range
    data/chunk-000/file-000.parquet         one row per frame (images embedded as PNG)

Images are LeRobot ``"image"`` features (not ``"video"``): each frame's PNG bytes are stored
in the data parquet as ``{"bytes", "path"}`` structs, the form LeRobot itself writes for
image features, so they are lossless (AV1/yuv420p video keeps 5 % of the paper's saturated
noise pixels instead of 37 %: NOTES.md). ``video_path`` is null.

Each episode is sample ``i`` run again: the file's config rebuilds the job, the row's seed
and fault rebuild the round (:meth:`sim.panda.episode.PandaSim.begin`), and the round
executes in ticks of ``1/fps``. Frame 0 is the look pose: its wrist image is the round's
detection image, checked bit-identical to the file's ``faulty_rgb`` (else the export stops:
this machine does not reproduce the file; ``f2f replay`` names the columns). Later wrist
frames are the live wrist camera through the same fault (its noise from
``default_rng([seed, 1, frame])``), the overview camera is rendered clean. The outcome the
re-run reaches is checked against the file's. Episodes are ordered train, val, test (the
file's ``/mask``), so ``info.json``'s ``splits`` are LeRobot's episode ranges; each
episode's ``sample_index`` maps it back to its HDF5 row.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import layout
from datagen.errors import DatasetError
from datagen.export.common import SPLIT_NAMES, Source, check_out, open_source, png, staged
from datagen.layout import OUTCOME_NAMES
from datagen.replay import spec_from_file
from f2f.errors import InvalidParameterError
from sim.panda import constants as PC

log = logging.getLogger(__name__)

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk directory (LeRobot's default)
DATA_FILE_MB = 100  # a data file is closed once it holds this much (at an episode boundary)
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
WRIST = "observation.images.wrist"
OVERVIEW = "observation.images.overview"
STATE_NAMES = (*PC.ARM_JOINTS, *PC.FINGER_JOINTS)
ACTION_NAMES = (*PC.ARM_ACTUATORS, *PC.FINGER_ACTUATORS)
DEFAULT_FPS = 10


def task_string(color: str) -> str:
    return f"pick the {color} cube and place it on the {color} cylinder"


def _missing_extra() -> DatasetError:
    return DatasetError("f2f export lerobot needs pyarrow and pandas: pip install "
                        "'f2f[lerobot]'")


def lerobot_features(src: Source) -> dict[str, dict[str, Any]]:
    """``info.json``'s ``features``: LeRobot's five defaults, then f2f's frame fields."""
    cam = src.config["panda"]["camera"]
    img_names = ["height", "width", "channels"]
    f32, i64 = "float32", "int64"
    return {
        "observation.state": {"dtype": f32, "shape": [len(STATE_NAMES)],
                              "names": list(STATE_NAMES)},
        "action": {"dtype": f32, "shape": [len(ACTION_NAMES)], "names": list(ACTION_NAMES)},
        WRIST: {"dtype": "image", "shape": [src.height, src.width, 3], "names": img_names},
        OVERVIEW: {"dtype": "image", "shape": [int(cam["overview_height"]),
                                               int(cam["overview_width"]), 3],
                   "names": img_names},
        "fault.type": {"dtype": "string", "shape": [1], "names": None},
        "fault.params": {"dtype": "string", "shape": [1], "names": None},
        "fault.severity": {"dtype": f32, "shape": [1], "names": None},
        "label.outcome": {"dtype": i64, "shape": [1], "names": list(OUTCOME_NAMES)},
        "label.failure": {"dtype": "bool", "shape": [1], "names": None},
        "label.outcome_clean": {"dtype": i64, "shape": [1], "names": list(OUTCOME_NAMES)},
        "label.failure_clean": {"dtype": "bool", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": f32, "shape": [1], "names": None},
        "frame_index": {"dtype": i64, "shape": [1], "names": None},
        "episode_index": {"dtype": i64, "shape": [1], "names": None},
        "index": {"dtype": i64, "shape": [1], "names": None},
        "task_index": {"dtype": i64, "shape": [1], "names": None},
    }


def _arrow_schema(features: dict[str, dict[str, Any]]) -> Any:
    import pyarrow as pa

    fields = []
    for key, ft in features.items():
        dt, shape = ft["dtype"], ft["shape"]
        if dt == "image":
            t = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
        elif dt == "string":
            t = pa.string()
        elif shape == [1]:
            t = pa.from_numpy_dtype(np.dtype(dt))
        else:
            t = pa.list_(pa.from_numpy_dtype(np.dtype(dt)), shape[0])
        fields.append(pa.field(key, t))
    meta = _hf_metadata(features)
    return pa.schema(fields, metadata=meta)


def _hf_metadata(features: dict[str, dict[str, Any]]) -> dict[bytes, bytes] | None:
    """The ``huggingface`` schema metadata ``datasets`` reads features from (when installed:
    the features are LeRobot's own mapping, ``get_hf_features_from_features``)."""
    try:
        import datasets
    except ImportError:
        return None
    hf: dict[str, Any] = {}
    for key, ft in features.items():
        if ft["dtype"] == "image":
            hf[key] = datasets.Image()
        elif ft["shape"] == [1]:
            hf[key] = datasets.Value(ft["dtype"])
        else:
            hf[key] = datasets.List(datasets.Value(ft["dtype"]), length=ft["shape"][0])
    info = {"info": {"features": datasets.Features(hf).to_dict()}}
    return {b"huggingface": json.dumps(info).encode()}


@dataclass
class _Stats:
    """Running min/max/sum/sum of squares of one feature, per element (per channel for
    images); ``count`` is frames, as LeRobot counts them."""

    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    s: np.ndarray | None = None
    ss: np.ndarray | None = None
    rows: int = 0  # value rows summed (pixels for an image)
    count: int = 0  # frames

    def add(self, x: np.ndarray, frames: int) -> None:
        x = np.asarray(x, np.float64)  # (rows, d)
        x = x[np.isfinite(x).all(axis=1)]  # NaN (a paper preset's severity) has no statistics
        if not len(x):
            return
        lo, hi = x.min(0), x.max(0)
        self.lo = lo if self.lo is None else np.minimum(self.lo, lo)
        self.hi = hi if self.hi is None else np.maximum(self.hi, hi)
        s, ss = x.sum(0), (x * x).sum(0)
        self.s = s if self.s is None else self.s + s
        self.ss = ss if self.ss is None else self.ss + ss
        self.rows += len(x)
        self.count += frames

    def as_dict(self, image: bool) -> dict[str, Any]:
        assert self.s is not None and self.ss is not None
        mean = self.s / self.rows
        std = np.sqrt(np.maximum(self.ss / self.rows - mean * mean, 0.0))

        def shaped(a: Any) -> Any:
            a = np.asarray(a)
            return a.reshape(3, 1, 1).tolist() if image else a.tolist()

        return {"min": shaped(self.lo), "max": shaped(self.hi), "mean": shaped(mean),
                "std": shaped(std), "count": [self.count]}


def _image_stats(st: _Stats, img: np.ndarray) -> None:
    # In [0, 1] as LeRobot's image stats are, over every 4th row and column (as LeRobot
    # subsamples frames for its statistics).
    px = img[::4, ::4].reshape(-1, 3).astype(np.float64) / 255.0
    st.add(px, 1)


def check_fps(fps: int, control_dt: float) -> int:
    """Ticks per frame; ``fps`` must divide the control rate."""
    rate = round(1.0 / control_dt)
    if not isinstance(fps, int) or fps < 1 or abs(rate * control_dt - 1.0) > 1e-9 or rate % fps:
        valid = [k for k in range(1, rate + 1) if rate % k == 0]
        raise InvalidParameterError(f"--fps {fps}: frames are taken at control ticks "
                                    f"({rate} Hz), so fps must divide {rate}: one of {valid}")
    return rate // fps


def export_lerobot(file: str | Path, out: str | Path, fps: int = DEFAULT_FPS,
                   limit: int = 0) -> Path:
    """Write the LeRobot v3 dataset of ``file`` into the new directory ``out`` (``limit``:
    only the first that many episodes of the train/val/test order, 0 = all)."""
    try:
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise _missing_extra() from None
    src = open_source(file)
    if limit < 0:
        raise InvalidParameterError(f"--limit must be >= 0 (0: every sample), got {limit}")
    out = check_out(out)
    with h5py.File(src.path, "r") as f:
        spec = spec_from_file(f, str(src.path))
    tpf = check_fps(fps, spec.panda.executor.control_dt)
    order = [(name, int(i)) for name, idx in zip(layout.SPLITS, src.split) for i in idx]
    if limit:
        order = order[:limit]
    from sim.panda.episode import PandaSim

    sim = PandaSim(spec.panda)
    feats = lerobot_features(src)
    schema = _arrow_schema(feats)
    tasks: dict[str, int] = {}
    episodes: list[dict[str, Any]] = []
    stats = {k: _Stats() for k in feats if feats[k]["dtype"] not in ("string",)}
    total = 0
    with staged(out) as tmp, h5py.File(src.path, "r") as f:
        g = f[layout.SAMPLES]
        chunk, file_i, writer, written = 0, 0, None, 0
        try:
            for ep, (split, i) in enumerate(order):
                frames = _episode(sim, g, i, tpf, fps, src.path)
                color = str(g[layout.TARGET_COLOR].asstr()[i])
                task = task_string(color)
                t_idx = tasks.setdefault(task, len(tasks))
                n = len(frames["timestamp"])
                frames["episode_index"] = [ep] * n
                frames["index"] = list(range(total, total + n))
                frames["task_index"] = [t_idx] * n
                if writer is not None and written > DATA_FILE_MB * 2**20:
                    writer.close()
                    writer, written = None, 0
                    file_i += 1
                    if file_i == CHUNKS_SIZE:
                        chunk, file_i = chunk + 1, 0
                if writer is None:
                    path = tmp / DATA_PATH.format(chunk_index=chunk, file_index=file_i)
                    path.parent.mkdir(parents=True, exist_ok=True)
                    writer = pq.ParquetWriter(path, schema)
                table = pa.Table.from_pydict({k: frames[k] for k in feats}, schema=schema)
                writer.write_table(table)
                written += sum(len(x["bytes"]) for k in (WRIST, OVERVIEW) for x in frames[k])
                episodes.append({
                    "episode_index": ep, "tasks": [task], "length": n,
                    "data/chunk_index": chunk, "data/file_index": file_i,
                    "dataset_from_index": total, "dataset_to_index": total + n,
                    "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                    "sample_index": i, "sample_seed": int(g[layout.SEED][i]),
                    "split": SPLIT_NAMES[split],
                    "outcome": OUTCOME_NAMES[int(g[layout.OUTCOME][i])],
                })
                for key, st in stats.items():
                    if feats[key]["dtype"] == "image":
                        for img in frames.pop(f"_{key}"):
                            _image_stats(st, img)
                    else:
                        v = np.asarray(frames[key], dtype=np.float64).reshape(n, -1)
                        st.add(v, n)
                total += n
                log.info("episode %d (sample %d, %s): %d frames", ep, i, split, n)
        finally:
            if writer is not None:
                writer.close()
        ep_path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        ep_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(episodes), ep_path)
        task_df = pd.DataFrame({"task_index": list(tasks.values())},
                               index=pd.Index(list(tasks), name="task"))
        task_df.to_parquet(tmp / "meta" / "tasks.parquet")
        splits_info: dict[str, str] = {}
        start = 0
        for name in layout.SPLITS:
            count = sum(1 for s, _ in order if s == name)
            if count:
                splits_info[SPLIT_NAMES[name]] = f"{start}:{start + count}"
            start += count
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": "panda",
            "total_episodes": len(episodes),
            "total_frames": total,
            "total_tasks": len(tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_MB,
            "video_files_size_in_mb": 200,
            "fps": fps,
            "splits": splits_info,
            "data_path": DATA_PATH,
            "video_path": None,
            "features": feats,
            "f2f": {"source": src.path.name, "preset": src.config["job"]["preset"],
                    "job_seed": src.config["job"]["seed"], "config": src.config,
                    "versions": src.versions, "git_commit": src.attrs.get(layout.ATTR_GIT),
                    "wrist_frame_0": "the detection image, bit-identical to faulty_rgb"},
        }
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
        st_out = {k: st.as_dict(feats[k]["dtype"] == "image")
                  for k, st in stats.items() if st.rows}
        (tmp / "meta" / "stats.json").write_text(json.dumps(st_out, indent=4, allow_nan=False))
    log.info("wrote %s: %d episodes, %d frames at %d fps", out, len(episodes), total, fps)
    return out


def _episode(sim: Any, g: h5py.Group, i: int, tpf: int, fps: int, path: Path
             ) -> dict[str, list[Any]]:
    """The frames of sample ``i`` re-simulated (see the module docstring)."""
    import faults

    seed = int(g[layout.SEED][i])
    fault = str(g[layout.FAULT_TYPE].asstr()[i])
    params_json = str(g[layout.FAULT_PARAMS].asstr()[i])
    params = json.loads(params_json)
    transform = None if fault == layout.NO_FAULT else faults.make_transform(fault, **params)
    try:
        stored = g[layout.FAULTY_RGB][i]
    except OSError as e:
        raise DatasetError(f"{path}: row {i} of {layout.FAULTY_RGB} is unreadable "
                           f"({' '.join(str(e).split())}); the file is damaged: check it with "
                           "f2f validate") from None
    rnd = sim.begin(seed, transform)
    if not np.array_equal(rnd.partial.faulty_rgb, stored):
        raise DatasetError(f"{path}: sample {i} does not reproduce on this machine (its wrist "
                           f"image differs); `f2f replay {path} --index {i}` names the "
                           "columns; export on the renderer that generated the file")
    d, ex = sim.data, sim.executor
    run = rnd.run
    hold_q = d.ctrl[ex.arm_act].astype(np.float32).copy()
    hold_g = d.ctrl[ex.finger_act].astype(np.float32).copy()
    labels = {name: int(g[c][i]) for name, c in (("label.outcome", layout.OUTCOME),
                                          ("label.outcome_clean", layout.OUTCOME_CLEAN))}
    fails = {name: bool(g[c][i]) for name, c in (("label.failure", layout.FAILURE),
                                          ("label.failure_clean", layout.FAILURE_CLEAN))}
    severity = float(g[layout.SEVERITY][i])
    # Frames stay on the 1/fps grid (LeRobot checks timestamps against fps); the last one is
    # the first grid tick at or after the round's end, showing the final state (held).
    ticks = list(range(0, -(-rnd.n_ticks // tpf) * tpf + 1, tpf))
    frames: dict[str, list[Any]] = {name: [] for name in (
        "observation.state", "action", WRIST, OVERVIEW, f"_{WRIST}", f"_{OVERVIEW}",
        "timestamp", "frame_index", "next.done")}
    for k, t in enumerate(ticks):
        rnd.advance_to(min(t, rnd.n_ticks))
        q = np.concatenate([d.qpos[sim.arm_qadr], d.qpos[sim.finger_qadr]]).astype(np.float32)
        if run is not None and t < run.n_ticks:
            act = np.concatenate([run.ref[t], [run.grip[t]] * len(ex.finger_act)])
        elif run is not None:
            act = np.concatenate([d.ctrl[ex.arm_act], d.ctrl[ex.finger_act]])
        else:
            act = np.concatenate([hold_q, hold_g])
        if k == 0:
            wrist = rnd.partial.faulty_rgb
        else:
            live = sim.cameras.wrist_rgb(d)
            wrist = live if transform is None else np.asarray(
                transform(live.copy(), np.random.default_rng([seed, 1, k])))
        over = sim.cameras.overview_rgb(d)
        frames["observation.state"].append(q.tolist())
        frames["action"].append(np.asarray(act, np.float32).tolist())
        frames[WRIST].append({"bytes": png(wrist), "path": None})
        frames[OVERVIEW].append({"bytes": png(over), "path": None})
        frames[f"_{WRIST}"].append(wrist)
        frames[f"_{OVERVIEW}"].append(over)
        frames["timestamp"].append(np.float32(k / fps).item())
        frames["frame_index"].append(k)
        frames["next.done"].append(k == len(ticks) - 1)
    res = rnd.result()
    if layout.outcome_code(res.outcome) != labels["label.outcome"]:
        raise DatasetError(f"{path}: sample {i} re-simulated to {res.outcome.value}, the file "
                           f"says {OUTCOME_NAMES[labels['label.outcome']]}; `f2f replay {path} "
                           f"--index {i}` names the columns that differ")
    n = len(ticks)
    for key, v in labels.items():
        frames[key] = [v] * n
    for key, b in fails.items():
        frames[key] = [b] * n
    frames["fault.type"] = [fault] * n
    frames["fault.params"] = [params_json] * n
    frames["fault.severity"] = [severity] * n
    return frames
