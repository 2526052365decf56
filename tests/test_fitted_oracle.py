"""The fitted geometric oracle (bench.fitted_oracle): its features read only the true poses
and the plan, a fitted model predicts a held-out synthetic geometry, and the stored model
round-trips and is refused when it does not match the code's features."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench import fitted_oracle as fo
from bench.reference_rules import RuleColumns
from datagen.errors import DatasetError

S, R, TABLE, DEPTH = 0.04, 0.045, 0.4, 0.018
Z_GRASP = TABLE + S - DEPTH


def _scenes(n: int, rng: np.random.Generator) -> RuleColumns:
    """``n`` rounds of one target (red) with random true poses and a plan whose grasp and
    place points are shifted by a random image-wide offset (as a streak shifts both)."""
    cubes = np.c_[rng.uniform(0.35, 0.65, n), rng.uniform(-0.25, 0.25, n),
                  rng.uniform(-np.pi / 4, np.pi / 4, n)]
    cyls = np.c_[rng.uniform(0.35, 0.65, n), rng.uniform(-0.25, 0.25, n)]
    shift = rng.normal(0, 0.01, (n, 2))
    yaw = cubes[:, 2] + rng.normal(0, 0.05, n)
    picks = np.c_[cubes[:, :2] + shift, np.full(n, Z_GRASP)]
    places = np.c_[cyls + shift, np.full(n, TABLE + 0.06)]
    poses = [{"red": {"cube": cubes[i].tolist(), "cylinder": cyls[i].tolist()}}
             for i in range(n)]
    return RuleColumns(
        fault_type=np.array(["motion_blur"] * n, dtype=object), failure=np.zeros(n, bool),
        waypoints_len=np.full(n, 100), target=np.array(["red"] * n, dtype=object),
        detections=None, target_blobs=None, true_poses=poses, pick_xyz=picks,
        place_xyz=places, grasp_yaw=yaw, cube_size=np.full(n, S),
        cylinder_radius=np.full(n, R), table_height=np.full(n, TABLE),
        grasp_depth=np.full(n, DEPTH))


def test_features_ignore_the_fault_and_read_the_plan() -> None:
    c = _scenes(40, np.random.default_rng(0))
    x = fo.features(c)
    assert x is not None and x.shape == (40, len(fo.FEATURES)) and np.all(np.isfinite(x))
    # Another fault, another label, other perception columns: the same geometry and plan.
    other = replace(c, fault_type=np.array(["gaussian_noise"] * 40, dtype=object),
                    failure=np.ones(40, bool), target_blobs=np.full(40, 5),
                    detections=[{"red": None}] * 40)
    np.testing.assert_array_equal(fo.features(other), x)
    # A different plan changes them (the test can fail).
    moved = replace(c, pick_xyz=c.pick_xyz + np.array([0.01, 0.0, 0.0]))
    assert not np.allclose(fo.features(moved)[:, :2], x[:, :2])
    # No plan: a NaN row, scored 1 by any model.
    none = replace(c, waypoints_len=np.r_[0, np.full(39, 100)])
    xn = fo.features(none)
    assert xn is not None and np.all(np.isnan(xn[0])) and np.all(np.isfinite(xn[1:]))


def _labels(c: RuleColumns, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Failure when the cube sits > 12 mm off the pads' centre (it turns in the hand), with
    5 % of labels flipped."""
    y = x[:, fo.FEATURES.index("pad_offset")] > 0.012
    return y ^ (rng.random(len(y)) < 0.05)


def test_fitted_model_beats_chance_on_held_out_rows(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    cal, test = _scenes(600, rng), _scenes(600, rng)
    x_cal, x_test = fo.features(cal), fo.features(test)
    assert x_cal is not None and x_test is not None
    y_cal, y_test = _labels(cal, x_cal, rng), _labels(test, x_test, rng)
    model, oof = fo.fit(x_cal, y_cal, "syn", "motion_blur", {"rows": 600})
    assert oof.shape == (600,) and 0 < model.threshold < 1
    pred = model.probability(x_test) >= model.threshold
    tp = np.sum(pred & y_test)
    f1 = 2 * tp / (2 * tp + np.sum(pred & ~y_test) + np.sum(~pred & y_test))
    p = y_test.mean()
    assert f1 > 0.8 and f1 > 2 * p / (1 + p) + 0.3, (f1, p)
    # Labels unrelated to the geometry: no better than the never-fires floor.
    shuffled = rng.permutation(y_cal)
    m2, _ = fo.fit(x_cal, shuffled, "noise", "motion_blur", {})
    pred2 = m2.probability(x_test) >= m2.threshold
    tp2 = np.sum(pred2 & y_test)
    f1_2 = 2 * tp2 / (2 * tp2 + np.sum(pred2 & ~y_test) + np.sum(~pred2 & y_test))
    assert f1_2 < f1 - 0.3
    # Stored as plain numbers, read back with the same scores.
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"models": [model.to_json()]}))
    back = fo.load_models(path)["syn"]["motion_blur"]
    np.testing.assert_allclose(back.probability(x_test), model.probability(x_test))
    assert back.probability(np.full((1, len(fo.FEATURES)), np.nan))[0] == 1.0


def test_models_file_refuses_other_features(tmp_path: Path) -> None:
    path = tmp_path / "m.json"
    d = {"name": "x", "fault": "blur", "features": ["pad_offset"], "mean": [0.0], "scale": [1.0],
         "coef": [1.0], "intercept": 0.0, "threshold": 0.5}
    path.write_text(json.dumps({"models": [d]}))
    with pytest.raises(DatasetError, match="refit"):
        fo.load_models(path)
    path.write_text("{}")
    with pytest.raises(DatasetError, match="not a fitted-oracle file"):
        fo.load_models(path)
    assert fo.load_models(tmp_path / "absent.json") == {}


def test_fit_needs_both_classes() -> None:
    from f2f.errors import InvalidParameterError

    x = np.random.default_rng(2).normal(size=(20, len(fo.FEATURES)))
    with pytest.raises(InvalidParameterError, match="calibration rows"):
        fo.fit(x, np.zeros(20, bool), "x", "blur", {})


def test_committed_model_is_valid() -> None:
    models = fo.load_models()
    assert set(models[fo.DEFAULT_NAME]) == {"motion_blur", "gaussian_noise"}
    for m in models[fo.DEFAULT_NAME].values():
        lo, hi = m.provenance["sample_seeds"]
        assert fo.CALIBRATION_SEEDS[0] <= lo <= hi <= fo.CALIBRATION_SEEDS[1]
        assert 0 < m.threshold < 1 and len(m.coef) == len(fo.FEATURES)
        # the sections' values it was fitted under, as the calibration files stored them
        assert fo._fingerprint(m.provenance["physics_config"]) == m.provenance["physics"]


def test_score_uses_each_fault_types_model() -> None:
    rng = np.random.default_rng(3)
    c = _scenes(200, rng)
    x = fo.features(c)
    assert x is not None
    model, _ = fo.fit(x, _labels(c, x, rng), "syn", "motion_blur", {})
    kinds = np.array(["motion_blur", "blur"] * 100, dtype=object)
    s = fo.score(replace(c, fault_type=kinds), {"motion_blur": model})
    assert s is not None and np.all(np.isnan(s[1::2])) and np.all(np.isfinite(s[::2]))
    np.testing.assert_allclose(s[::2], model.probability(x[::2]) - model.threshold)


def test_physics_note_names_only_the_values_that_differ(tmp_path: Path) -> None:
    """A field added to the config since the fit (here scene.light_scale, absent from the
    committed model's stored sections) changes every file's fingerprint but not what the
    model was fitted under: no note at its default, a note naming it otherwise."""
    import h5py

    from datagen import layout as L

    model = fo.load_models()[fo.DEFAULT_NAME]["motion_blur"]
    fitted = model.provenance["physics_config"]
    assert "light_scale" not in fitted["scene"]

    def file(name: str, **scene: object) -> Path:
        p = tmp_path / name
        cfg = {**fitted, "scene": {**fitted["scene"], **scene}, "camera": {"width": 640}}
        with h5py.File(p, "w") as f:
            f.attrs[L.ATTR_CONFIG] = json.dumps({"panda": cfg})
        return p

    same = file("same.h5")
    assert fo.physics_fingerprint(same) != model.provenance["physics"]  # the field's default
    assert fo.physics_note([model], [same]) == ""
    assert fo.physics_note([model], [file("default.h5", light_scale=1.0)]) == ""
    # the planner's wall-clock safety net (1 s when the model was fitted, 60 s since issue
    # 12) changes no row: no note
    assert fitted["planner"]["solve_time"] == 1.0
    fast = tmp_path / "safety_net.h5"
    with h5py.File(fast, "w") as f:
        f.attrs[L.ATTR_CONFIG] = json.dumps({"panda": {
            **fitted, "planner": {**fitted["planner"], "solve_time": 60.0}}})
    assert fo.physics_note([model], [fast]) == ""
    dim = file("dim.h5", light_scale=0.55, cube_size=0.05)
    note = fo.physics_note([model], [same, dim])
    assert note.endswith("differs: scene.cube_size, scene.light_scale)"), note
    assert model.provenance["physics"] in note and fo.physics_fingerprint(dim) in note
    # a model stored without its values: compared by fingerprint, as before
    bare = replace(model, provenance={k: v for k, v in model.provenance.items()
                                      if k != "physics_config"})
    assert "values not stored" in fo.physics_note([bare], [same])
