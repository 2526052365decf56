"""datagen.forest_*: situations, recorded flights and counterfactual failures (small
forests, short maneuvers)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from datagen.forest_conditions import MIXTURES, draw
from datagen.forest_failures import collect_failure, counterfactual_frames, l1_thin_mask
from datagen.forest_frames import fly_frames, make_flight, recorded_frames, trajectory_labels
from datagen.forest_layout import (
    FailuresConfig,
    FramesConfig,
    failure_columns,
    frames_columns,
    probes_per_maneuver,
)
from datagen.schema import check_row
from f2f.errors import InvalidNameError
from learn.forest.thinning import l1_thin
from sim.forest.config import ForestConfig, ManeuverConfig, PlannerConfig, SimConfig

# The first version's sparse perception (the scenarios below were chosen with it; the
# default planner.depth_source is now "semidense").
BASE = dataclasses.replace(
    SimConfig(forest=ForestConfig(length=40.0, width=16.0),
              planner=PlannerConfig(depth_source="sparse")),
    maneuver=ManeuverConfig(hover_before=0.25, duration=0.5, hover_after=0.25, probe_every=4))


def test_situations_are_pure_functions_of_the_generator() -> None:
    a = [draw("failures", np.random.default_rng([s, 5])) for s in range(60)]
    b = [draw("failures", np.random.default_rng([s, 5])) for s in range(60)]
    assert [x.params for x in a] == [y.params for y in b]
    fams = {x.family.split(":")[0] for x in a}
    assert {"glare", "fault"} <= fams and len(fams) >= 6
    f = next(x for x in a if x.fault is not None)
    assert f.cfg.fault.name == "" and f.frame_transform(0) is not None
    with pytest.raises(InvalidNameError, match="mixture"):
        draw("nope", np.random.default_rng(0))
    assert set(MIXTURES) >= {"introspection", "failures"}


def test_l1_thin_mask_agrees_with_learn() -> None:
    x = np.random.default_rng(0).normal(size=(37, 16)).astype(np.float32)
    mask, eps = l1_thin_mask(x, 0.1)
    th = l1_thin(x, 0.1)
    assert np.flatnonzero(mask).tolist() == sorted(th.indices.tolist())
    assert np.isclose(eps, th.epsilon)


@pytest.fixture(scope="module")
def glare_flight():
    sit = draw("failures", np.random.default_rng(0), BASE)
    fl = make_flight(sit, seed=4, distance=30.0)
    for _ in range(20):
        fl.step(None, record=False)
    yield fl
    fl.close()


@pytest.mark.parametrize("bad", ["frames.seconds=0", "frames.width=0", "failures.window=0",
                                 "failures.max_seconds=-1", "failures.route=0",
                                 "failures.keep=0", "failures.delay=[3,1]"])
def test_dataset_settings_out_of_range_are_refused_by_name(bad: str) -> None:
    """They were unchecked: frames.seconds=0 stopped the job in h5py's chunking with 'rerun
    to resume', failures.max_seconds=-1 flew no frame; now the override is refused before
    any sample, naming the field and its range."""
    from datagen.forest_jobs import ForestDataConfig
    from sim.config import ConfigValueError, apply_overrides

    with pytest.raises(ConfigValueError, match=f"{bad.split('=')[0]}=.* is out of range"):
        apply_overrides(ForestDataConfig(), [bad])
    assert apply_overrides(ForestDataConfig(), ["failures.delay=[0,0]"]).failures.delay == (
        0.0, 0.0)


def test_counterfactual_frames_replay_bit_exactly(glare_flight) -> None:
    import mujoco

    fl = glare_flight
    fc = FailuresConfig()
    snap = fl.snapshot()
    a = counterfactual_frames(fl, fc)
    st = np.empty_like(snap.mj)
    mujoco.mj_getState(fl.model, fl.data, st, mujoco.mjtState.mjSTATE_INTEGRATION)
    assert np.array_equal(st, snap.mj)  # the state is back where it was
    b = counterfactual_frames(fl, fc)
    assert [r.recovered for _, r, _ in a] == [r.recovered for _, r, _ in b]
    for (_, ra, pa), (_, rb, pb) in zip(a, b):
        assert len(pa) == len(pb) >= 1 and ra.frames == rb.frames
        for (ia, la), (ib, lb) in zip(pa, pb):
            assert np.array_equal(ia, ib) and np.array_equal(la, lb)


def test_replay_probes_without_the_unread_depth_render_give_the_same_frames(monkeypatch) -> None:
    """The collector's probes render no true depth of the current view (it reads only the
    image and the label; not glare, which needs it): the same thumbnails and labels as the
    probes that render it, in a shadowed forest, where a render's output can depend on the
    scene's previous update (docs/paper2.md, "Rendering history")."""
    import sim.forest.probe as P

    sit = draw("failures", np.random.default_rng(18), BASE)
    assert sit.family == "dark_shadows" and sit.cfg.forest.shadows
    assert sit.cfg.illumination.bloom == 0 == sit.cfg.illumination.veil
    fl = make_flight(sit, seed=4, distance=30.0)
    try:
        for _ in range(20):
            fl.step(None, record=False)
        passes: list[tuple[bool, bool]] = []
        render = P.render
        monkeypatch.setattr(P, "render", lambda *a, needs=(True, True), **k: (
            passes.append(needs), render(*a, needs=needs, **k))[1])
        lean = counterfactual_frames(fl, FailuresConfig())
        skipped = passes.count((True, False))
        probe = P.probe
        monkeypatch.setattr(P, "probe", lambda *a: probe(*a[:10], depth=True))
        passes.clear()
        full = counterfactual_frames(fl, FailuresConfig())
    finally:
        fl.close()
    assert skipped >= 4 and passes.count((True, False)) == 0  # one per probe, then none
    def outcome(r: Any) -> tuple[Any, ...]:
        return (r.recovered, r.recovery_frame, r.frames, r.crashed,
                [lab.failed for lab in r.labels])

    assert [outcome(r) for _, r, _ in lean] == [outcome(r) for _, r, _ in full]
    for (_, _, pa), (_, _, pb) in zip(lean, full):
        assert len(pa) == len(pb) >= 1
        for (ia, la), (ib, lb) in zip(pa, pb):
            assert np.array_equal(ia, ib) and np.array_equal(la, lb)


def test_failure_sample_row_matches_its_columns_and_reproduces() -> None:
    fc = FailuresConfig(max_seconds=3.0, delay=(0.0, 0.2), route=40.0)
    row = collect_failure(12, 0, fc, BASE)
    cols = failure_columns(fc, BASE, 1, 1)
    check_row(row, cols)
    assert probes_per_maneuver(BASE) == 3  # frames 4, 8, 12 of 16
    assert row["has_failure"]  # seed 12: textureless bark, the label fails within 3 s
    if row["has_failure"]:
        v = row["maneuver_valid"]
        assert v.any(axis=1).all() and row["trigger_valid"][-1]
        assert (row["maneuver_kept"] <= v).all() and row["maneuver_kept"].any(axis=1).all()
        rec = row["recovered"]
        # A recovered maneuver stops at its recovering probe, whose label is ok.
        for a in np.flatnonzero(rec):
            j = int(row["recovery_probe"][a])
            assert row["maneuver_labels"][a, j, 0] == 0 and not v[a, j + 1 :].any()
    again = collect_failure(12, 0, fc, BASE)
    for c in cols:
        if c.deterministic:
            assert np.array_equal(np.asarray(row[c.name]), np.asarray(again[c.name])), c.name


class _AlarmAfter:
    """A deterministic detector (the Detector protocol): alarms from the 2nd frame of a
    segment on; features from the image, so the rows carry what it saw."""

    feature_dim, response_dim = 2, 3

    def __init__(self) -> None:
        self.n = 0
        self.last_features = np.zeros(2, np.float32)

    def reset(self) -> None:
        self.n = 0

    def push(self, image: np.ndarray) -> float:
        self.n += 1
        self.last_features = np.array([image.mean(), self.n], np.float32)
        return float(image.mean()) / 255.0

    def alarm(self, score: float) -> bool:
        return self.n >= 2

    def response_features(self, th: np.ndarray) -> np.ndarray:
        return th.reshape(len(th), -1)[:, :3].astype(np.float32)


@pytest.mark.parametrize("family", ["glare", "textureless"])
def test_a_label_free_flight_to_the_alarm_stores_the_labels_of_a_labelled_one(family) -> None:
    # The collector flies to the alarm without labels and labels the stored window at the
    # alarm (re-rendering true depth unless the frame had it, as glare frames do): every
    # stored byte equals the row of a flight labelled frame by frame.
    base = dataclasses.replace(BASE, planner=PlannerConfig(depth_source="semidense"))
    fc = FailuresConfig(max_seconds=3.0, delay=(0.4, 0.6), route=40.0)
    seed = next(s for s in range(100)
                if draw(fc.mixture, np.random.default_rng([s, 5]), base).family == family)
    later = collect_failure(seed, 0, fc, base, _AlarmAfter())
    every = collect_failure(seed, 0, fc, base, _AlarmAfter(), label_later=False)
    assert later["has_failure"] and later["trigger_valid"].all()
    for c in failure_columns(fc, base, 2, 3):
        if c.deterministic:
            assert np.array_equal(np.asarray(later[c.name]), np.asarray(every[c.name])), c.name


def test_frame_row_rounds_and_leaves_cells_empty_where_a_field_does_not_apply() -> None:
    from datagen.forest import FRAME_COLUMNS, frame_row
    from sim.forest.failure import FailureLabel
    from sim.forest.record import FrameRecord

    lab = FailureLabel(True, float("nan"), 0.123456, 0, "points")
    rec = FrameRecord(7, 0.4375001, 1.234567, -2.0, 1.5, 0.333333, lab, 3.14159, 2.71828,
                      "maneuver", False, maneuver="rotate_left")
    row = frame_row(rec)
    assert tuple(row) == FRAME_COLUMNS
    assert row["t"] == 0.4375 and row["x"] == 1.2346 and row["render_ms"] == 3.14
    assert row["rel_error"] == "" and row["p_collision"] == "" and row["primitive"] == -1
    assert row["raw_failed"] is True and row["failed"] is False and row["reason"] == "points"
    flown = frame_row(rec._replace(label=lab._replace(rel_error=0.061234, n_points=40),
                                   mode="fly", p_collision=0.123456, primitive=3))
    assert flown["rel_error"] == 0.0612 and flown["p_collision"] == 0.1235
    # the depth-quality label off (coverage NaN): its cells are empty, not False / nan
    off = frame_row(rec._replace(label=lab._replace(coverage=float("nan"))))
    assert off["raw_failed"] == "" and off["coverage"] == ""
    assert row["coverage"] == 0.1235 and row["band_coverage"] == ""


def test_recorded_flight_row_matches_its_columns() -> None:
    fc = FramesConfig(seconds=1.0)
    row = fly_frames(3, 0, fc, BASE)
    check_row(row, frames_columns(fc, BASE.camera.fps))
    assert row["images"].any() and set(np.unique(row["labels"])) <= {0, 1}


def test_trajectory_label_flies_the_recorded_flight_again() -> None:
    # The label only measures: the flight flown again with it on gives the stored frames
    # byte for byte (checked inside), and a frame that differs is refused.
    from datagen.errors import DatasetError

    fc = FramesConfig(seconds=1.0)
    base = dataclasses.replace(BASE, planner=PlannerConfig(depth_source="semidense"))
    row = fly_frames(4, 0, fc, base)
    y = trajectory_labels(4, fc, base, row["images"])
    assert y.shape == (len(row["images"]),) and np.isfinite(y).any()
    assert set(np.unique(y[np.isfinite(y)])) <= {0.0, 1.0}
    bad = row["images"].copy()
    bad[5, 0, 0] ^= 1
    with pytest.raises(DatasetError, match="frame 5 flown again differs"):
        trajectory_labels(4, fc, base, bad)
    # the recorded flight flown with the label on gives the same row and, with it, the
    # same labels: the flight need not be flown again (the pipeline's recorded flights)
    both, y2 = recorded_frames(4, 0, fc, base, trajectory=True)
    assert y2 is not None and y2.tobytes() == y.tobytes()
    assert both.keys() == row.keys()
    for k in row:
        if k != "time_sample":
            assert np.asarray(both[k]).tobytes() == np.asarray(row[k]).tobytes(), k


def test_a_recorded_flights_job_with_a_trajectory_dir_writes_their_labels(tmp_path) -> None:
    """``trajectory_dir``: each recorded flight's trajectory labels are written beside the
    job (with their sidecar) from the same flight, as flying it again would make them, and
    the job's rows and key are those of the job without it."""
    import json

    from datagen.forest_jobs import json_key, make_forest_spec
    from datagen.provenance import forest_fingerprint

    over = ("frames.seconds=0.5", "sim.forest.length=30")
    plain = make_forest_spec(preset="introspection", n=1, seed=5, overrides=over)
    spec = dataclasses.replace(plain, trajectory_dir=str(tmp_path / "traj"))
    assert json_key(spec) == json_key(plain) and spec == plain
    row = spec.new_maker().make(0)
    seed = int(row["seed"])
    y = np.load(tmp_path / "traj" / f"{seed}.npy")
    side = json.loads((tmp_path / "traj" / f"{seed}.source.json").read_text())
    assert side == {"source_fingerprint": forest_fingerprint("trajectory")}
    assert y.tobytes() == trajectory_labels(seed, spec.config.frames, spec.config.sim,
                                            row["images"]).tobytes()
    ref = plain.new_maker().make(0)
    assert all(np.asarray(row[k]).tobytes() == np.asarray(ref[k]).tobytes()
               for k in ref if k != "time_sample")


def test_forest_job_writes_a_resumable_dataset(tmp_path) -> None:
    import h5py

    from datagen.forest_jobs import make_forest_spec
    from datagen.jobs import run_job
    from datagen.layout import ATTR_CONFIG, ATTR_JOB_KEY, ATTR_MJCF, ATTR_SOURCE, SAMPLES
    from datagen.provenance import forest_fingerprint

    over = ("frames.seconds=0.5", "sim.forest.length=30")
    spec = make_forest_spec(preset="introspection", n=2, seed=5, overrides=over)
    out = tmp_path / "frames.h5"
    res = run_job(spec, out, workers=1, progress=False)  # type: ignore[arg-type]
    assert res.produced == 2
    with h5py.File(out, "r") as f:
        g = f[SAMPLES]
        assert g["images"].shape == (2, 8, 60, 80, 3) and g["labels"].shape == (2, 8, 1)
        assert "quadrotor" in f.attrs[ATTR_MJCF] and '"frames"' in f.attrs[ATTR_CONFIG]
        # the source that made it: an attribute, not part of the job key
        assert f.attrs[ATTR_SOURCE] == spec.source_fingerprint() == forest_fingerprint("frames")
        assert ATTR_SOURCE not in f.attrs[ATTR_JOB_KEY]
        seeds = g["seed"][:].tolist()
    again = run_job(spec, out, workers=1, progress=False)  # type: ignore[arg-type]
    assert again.produced == 0
    other = make_forest_spec(preset="introspection", n=2, seed=6, overrides=over)
    run_job(other, tmp_path / "other.h5", workers=1, progress=False,  # type: ignore[arg-type]
            shard_size=1, keep_shards=True)
    with h5py.File(tmp_path / "other.h5", "r") as f:
        assert not set(seeds) & set(f[SAMPLES]["seed"][:].tolist())  # disjoint forests
        data = f[SAMPLES]["images"][:]
    # a job resumed across a source change: the merged file names every shard's source
    shards = sorted((tmp_path / "other.h5.shards").glob("*.h5"))
    assert len(shards) == 2
    with h5py.File(shards[0], "r+") as f:
        assert f.attrs[ATTR_SOURCE] == forest_fingerprint("frames")
        f.attrs[ATTR_SOURCE] = "b" * 16  # as if written by other code
    (tmp_path / "other.h5").unlink()
    again = run_job(other, tmp_path / "other.h5", workers=1,  # type: ignore[arg-type]
                    progress=False)
    assert again.produced == 0  # merged from the shards, nothing flown
    with h5py.File(tmp_path / "other.h5", "r") as f:
        assert f.attrs[ATTR_SOURCE] == ",".join(sorted(["b" * 16, forest_fingerprint("frames")]))
        assert np.array_equal(f[SAMPLES]["images"][:], data)
    with pytest.raises(InvalidNameError, match="forest preset"):
        make_forest_spec(preset="blur", n=1, seed=0)
    with pytest.raises(Exception, match="--introspection"):
        make_forest_spec(preset="failures", n=1, seed=0)


def test_a_forest_job_on_ray_gives_the_local_bytes(tmp_path) -> None:
    """The Ray backend writes a scene's own columns (it once built the Panda layout from a
    forest spec and died with an AttributeError): same rows as the local pool."""
    import h5py

    ray = pytest.importorskip("ray")
    from datagen.forest_jobs import make_forest_spec
    from datagen.jobs import run_job
    from datagen.layout import SAMPLES

    spec = make_forest_spec(preset="introspection", n=2, seed=5,
                            overrides=("frames.seconds=0.25", "sim.forest.length=30"))
    run_job(spec, tmp_path / "local.h5", workers=1, progress=False)  # type: ignore[arg-type]
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        run_job(spec, tmp_path / "ray.h5", backend="ray",  # type: ignore[arg-type]
                progress=False)
    finally:
        ray.shutdown()
    with h5py.File(tmp_path / "local.h5", "r") as a, h5py.File(tmp_path / "ray.h5", "r") as b:
        names = sorted(k for k in a[SAMPLES] if k != "time_sample")  # wall time differs
        assert names == sorted(k for k in b[SAMPLES] if k != "time_sample")
        for k in names:
            assert np.array_equal(a[SAMPLES][k][()], b[SAMPLES][k][()]), k


def test_a_forest_dataset_without_its_label_is_refused() -> None:
    """With the depth-quality label off every stored label would read 0, "ok"."""
    from datagen.forest_jobs import make_forest_spec
    from f2f.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="drop --set sim.failure.depth_label"):
        make_forest_spec(preset="introspection", n=1, seed=0,
                         overrides=("sim.failure.depth_label=false",))


def test_generate_and_validate_forest_files_from_the_cli(tmp_path, capsys) -> None:
    from bench.cli import main

    small = ["--set", "sim.forest.length=40", "--set", "sim.forest.width=16",
             "--set", "sim.maneuver.duration=0.5", "--set", "sim.maneuver.hover_before=0.25",
             "--set", "sim.maneuver.hover_after=0.25", "--set", "sim.maneuver.probe_every=4"]
    fr, fa = tmp_path / "frames.h5", tmp_path / "fail.h5"
    assert main(["generate", "--scene", "forest", "--preset", "introspection", "--n", "1",
                 "--workers", "1", "--no-progress", "--set", "frames.seconds=0.5", *small,
                 "--out", str(fr)]) == 0
    assert main(["generate", "--scene", "forest", "--preset", "failures_gt", "--n", "1",
                 "--seed", "9", "--workers", "1", "--no-progress", "--set",
                 "failures.max_seconds=3", "--set", "failures.delay=[0.0,0.2]", *small,
                 "--out", str(fa)]) == 0
    assert main(["validate", str(fr), str(fa)]) == 0
    assert capsys.readouterr().out.count("OK ") == 2
    import shutil

    import h5py

    from learn.forest.response_eval import read_failures

    # a file collected before trigger_map_features existed still validates and loads; the
    # readers treat the map features as absent as soon as one file lacks them
    old = tmp_path / "old.h5"
    shutil.copy(fa, old)
    with h5py.File(old, "r+") as f:
        del f["samples/trigger_map_features"]
    assert main(["validate", str(old)]) == 0
    assert capsys.readouterr().out.count("OK ") == 1
    assert read_failures([fa])[0].map is not None
    assert read_failures([old])[0].map is None and read_failures([fa, old])[0].map is None

    with h5py.File(fa, "r+") as f:  # a kept probe that was never recorded: caught
        kept = f["samples/maneuver_kept"][:]
        kept[0, 0, -1] = True
        f["samples/maneuver_valid"][0, 0, -1] = False
        f["samples/maneuver_kept"][...] = kept
    assert main(["validate", str(fa)]) == 1
    assert "maneuver_kept marks unrecorded probes" in capsys.readouterr().out
    assert main(["generate", "--scene", "forest", "--list-presets"]) == 0
    assert "failures_gt" in capsys.readouterr().out
    assert main(["generate", "--scene", "forest", "--preset", "failures", "--n", "1",
                 "--out", str(tmp_path / "x.h5")]) == 2
    assert "--introspection" in capsys.readouterr().err
    assert main(["view", "--scene", "forest", "--out", str(tmp_path / "v.png")]) == 2
    assert "f2f fly" in capsys.readouterr().err


def test_the_stored_map_features_are_what_the_learned_flight_chooses_on(monkeypatch) -> None:
    """At the alarm the collector stores the vehicle's own obstacle-map features; the learned
    response's flight, choosing in that state, hands the policy the same row."""
    import copy
    from types import SimpleNamespace

    import datagen.forest_failures as FF
    from datagen import forest_layout as FL
    from learn.forest.introspection import IntrospectionConfig
    from learn.forest.systems import Components, _chooser
    from sim.forest.map_features import MAP_FEATURE_DIM, map_features

    seen: list[np.ndarray] = []
    det = SimpleNamespace(intro=SimpleNamespace(cfg=IntrospectionConfig()),
                          response_features=lambda th: np.ones((len(th), 3), np.float32))
    parts = Components(choose_learned=lambda x, th, mp: seen.append(mp) or np.zeros(1, int))
    choose = _chooser("learned_response", det, parts)
    at_alarm: dict[str, Any] = {}
    real = FF._fill_failure

    def spy(row, fl, *rest):  # the flight at its alarm, before the replays
        at_alarm.update(map=copy.deepcopy(fl.nav.map), pos=fl.pos(), yaw=fl.yaw())
        choose(fl, SimpleNamespace(image=np.zeros((240, 320, 3), np.uint8)))
        real(row, fl, *rest)

    monkeypatch.setattr(FF, "_fill_failure", spy)
    fc = FailuresConfig(max_seconds=3.0, delay=(0.0, 0.2), route=40.0)
    row = collect_failure(12, 0, fc, BASE)
    stored = row[FL.TRIGGER_MAP]
    assert row["has_failure"] and stored.shape == (MAP_FEATURE_DIM,) and stored.dtype == np.float32
    assert len(seen) == 1 and seen[0].shape == (1, MAP_FEATURE_DIM)
    np.testing.assert_array_equal(seen[0][0], stored)
    # and they are the map's at the alarm (not after the replays): recomputed from a copy
    m = at_alarm["map"]
    np.testing.assert_array_equal(map_features(m, at_alarm["pos"], at_alarm["yaw"]), stored)
    assert np.abs(stored).sum() > 0
