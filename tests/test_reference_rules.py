"""Reference rules (bench.reference_rules, f2f bench rules): the oracle's margins on known
geometry, the blob count from masks, and the command on real and synthetic files."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from bench import bench_rules
from bench.reference_rules import (
    MARGINS,
    NO_PLAN_MARGIN,
    RuleColumns,
    _blobs_from_masks,
    blob_count,
    load,
    missing,
    oracle,
    oracle_margins,
)
from datagen import layout as L

S, R, TABLE, DEPTH = 0.04, 0.05, 0.4, 0.018
CUBE = (0.45, 0.10, 0.2)  # x, y, yaw
CYL = (0.55, -0.10)
Z_GRASP = TABLE + S - DEPTH


def _cols(picks: list, places: list, yaws: list, wlen: list | None = None) -> RuleColumns:
    n = len(picks)
    poses = {"red": {"cube": list(CUBE), "cylinder": list(CYL)},
             "blue": {"cube": [0.60, 0.15, 0.0], "cylinder": [0.40, -0.15]}}
    return RuleColumns(
        fault_type=np.array(["blur"] * n, dtype=object), failure=np.zeros(n, bool),
        waypoints_len=np.array(wlen or [100] * n), target=np.array(["red"] * n, dtype=object),
        detections=[{"red": None}] * n, target_blobs=np.array([2] * n),
        true_poses=[poses] * n, pick_xyz=np.asarray(picks, float),
        place_xyz=np.asarray(places, float), grasp_yaw=np.asarray(yaws, float),
        cube_size=np.full(n, S), cylinder_radius=np.full(n, R), table_height=np.full(n, TABLE),
        grasp_depth=np.full(n, DEPTH))


def test_oracle_margins_follow_the_geometry() -> None:
    good_pick = [CUBE[0], CUBE[1], Z_GRASP]
    good_place = [CYL[0], CYL[1], TABLE + 0.06]
    yaw = CUBE[2]
    b = np.array([-np.sin(yaw), np.cos(yaw)])
    a = np.array([np.cos(yaw), np.sin(yaw)])
    off_b = [CUBE[0] - 0.04 * b[0], CUBE[1] - 0.04 * b[1], Z_GRASP]  # pads miss the cube
    off_a = [CUBE[0] - 0.035 * a[0], CUBE[1] - 0.035 * a[1], Z_GRASP]  # a finger on the cube
    low = [CUBE[0], CUBE[1], TABLE + 0.005]  # fingertips in the table
    rim = [CYL[0] + 0.04, CYL[1], TABLE + 0.06]  # cube over the rim
    on_blue = [0.40, -0.15, TABLE + 0.06]  # the place point on another cylinder
    c = _cols([good_pick, off_b, off_a, low, good_pick, good_pick, good_pick],
              [good_place, good_place, good_place, good_place, rim, on_blue, good_place],
              [yaw, yaw, yaw, yaw, yaw, yaw, yaw + np.pi / 4],
              wlen=[100, 100, 100, 100, 100, 100, 0])
    m = oracle_margins(c)
    assert m is not None and set(m) == set(MARGINS)
    assert all(m[k][0] < 0 for k in MARGINS), {k: m[k][0] for k in MARGINS}
    assert m["grasp_width"][1] > 0 and m["grasp_closing"][1] < 0
    assert m["grasp_closing"][2] > 0 and m["grasp_width"][2] < 0
    assert m["grasp_height"][3] > 0
    assert m["place_rim"][4] > 0 and m["obstacle"][4] < 0
    assert m["obstacle"][5] > 0
    assert all(m[k][6] == NO_PLAN_MARGIN for k in MARGINS)
    score = oracle(c)
    assert score is not None and score[0] < 0 and np.all(score[1:] > 0)


def test_rules_skip_what_the_data_lacks() -> None:
    c = _cols([[0.4, 0, 0.4]], [[0.5, 0, 0.4]], [0.0])
    c.true_poses = None
    assert oracle(c) is None and oracle_margins(c) is None
    c.detections = None
    assert missing(c) is None
    c.target_blobs = np.array([1])
    blobs = blob_count(c)
    assert blobs is not None and blobs[0] == 1.0


def test_blob_count_from_masks_matches_components(tmp_path: Path) -> None:
    mask = np.zeros((3, 40, 60, 3), np.uint8)
    mask[0, 5:15, 5:15] = 200  # one blob
    mask[1, 5:15, 5:15] = 200
    mask[1, 20:30, 30:45] = 90  # two
    mask[2, 1:3, 1:3] = 200  # below min_px: none
    with h5py.File(tmp_path / "m.h5", "w") as f:
        f.create_dataset("mask", data=mask)
        got = _blobs_from_masks(f, min_px=30, connectivity=8)  # type: ignore[arg-type]
    assert got.tolist() == [1, 2, 0]


@pytest.fixture(scope="module")
def panda_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six real Panda samples at 96x128 (blur preset), generated in-process."""
    from datagen.jobs import run_job
    from datagen.sample import make_spec

    out = tmp_path_factory.mktemp("rules") / "blur.h5"
    spec = make_spec(scene="panda", preset="blur", n=6, seed=5,
                     overrides=("camera.height=96", "camera.width=128"))
    run_job(spec, out, workers=1, progress=False)
    return out


def test_columns_recorded_and_rules_run(panda_file: Path, tmp_path: Path) -> None:
    with h5py.File(panda_file, "r") as f:
        g = f[L.SAMPLES]
        poses = [json.loads(s) for s in g[L.TRUE_POSES].asstr()[:]]
        blobs = g[L.TARGET_BLOBS][:]
        yaw = g[L.GRASP_YAW][:]
        wlen = g[L.WAYPOINTS_LEN][:]
        on = np.asarray(g[L.MASK][:]).max(axis=3) > 0
    assert set(poses[0]) == {"red", "green", "blue", "yellow"}
    assert len(poses[0]["red"]["cube"]) == 3 and len(poses[0]["red"]["cylinder"]) == 2
    assert np.all(np.isfinite(yaw) == (wlen > 0))
    c = load([panda_file])
    assert c.target_blobs is not None and c.target_blobs.tolist() == blobs.tolist()
    assert np.all(blobs <= on.reshape(len(on), -1).sum(axis=1))
    res = bench_rules.evaluate([panda_file], resamples=50)
    r = res["blur"]
    assert r["n"] == 6
    for name in ("severity", "blob_count", "pick_place_px", "missing", "oracle"):
        assert name in r and 0.0 <= r[name]["f1"] <= 1.0, name
        assert r[name]["lo"] <= r[name]["f1"] + 1e-9 or r["failures"] == 0
    text = bench_rules.format_results(res)
    assert "oracle" in text and "blur" in text


def test_command_on_a_synthetic_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    from bench.cli import main
    from learn.synthetic import write_synthetic_dataset

    data = tmp_path / "syn.h5"
    write_synthetic_dataset(data, n=30, seed=3, height=48, width=64)
    out = tmp_path / "r.json"
    assert main(["bench", "rules", str(data), "--resamples", "20", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert "empty_plan" in res["all"] and "oracle" not in res["all"]  # no true poses there
    assert "target blob count" in capsys.readouterr().out


def test_physical_steps_from_ground_truth(tmp_path: Path) -> None:
    path = tmp_path / "phys.h5"
    names = ["success", "inaccurate_place", "place_failure", "grasp_failure", "collision",
             "plan_failure"]
    with h5py.File(path, "w") as f:
        f.attrs[L.ATTR_CONFIG] = json.dumps({"panda": {"scene": {"cylinder_radius": R,
                                                                 "cube_size": S}}})
        g = f.create_group(L.SAMPLES)
        ds = g.create_dataset(L.OUTCOME, data=np.array([2, 2, 0, 4], np.int8))
        ds.attrs[L.ATTR_NAMES] = names
        g[L.OFFSET_XY] = np.array([0.06, 0.30, 0.0, 0.0], np.float32)  # beside / far away
        g[L.HAND_ROTATION_DEG] = np.array([40.0, 0.0, 3.0, 0.0], np.float32)
        g.create_dataset(L.CONTACT_PAIRS, data=np.array(
            ["[]", "[]", "[]", '["left_finger_pad|table_top"]'], dtype=h5py.string_dtype()))
    steps = bench_rules.physical_steps([path])
    assert steps["turned_in_hand"].tolist() == [True, False, False, False]
    assert steps["fell_off_rim"].tolist() == [True, False, False, False]
    assert steps["finger_hit_table"].tolist() == [False, False, False, True]


def test_rules_report_the_fitted_oracle_at_its_own_threshold(panda_file: Path,
                                                             tmp_path: Path) -> None:
    from bench.fitted_oracle import FEATURES, load_models
    from f2f.errors import InvalidParameterError

    k = len(FEATURES)
    model = {"name": "t", "fault": "blur", "features": list(FEATURES), "mean": [0.0] * k,
             "scale": [0.01] * k, "coef": [1.0] + [0.0] * (k - 1), "intercept": -1.0,
             "threshold": 0.5, "provenance": {}}
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"models": [model]}))
    assert set(load_models(path)["t"]) == {"blur"}
    res = bench_rules.evaluate([panda_file], resamples=20, fitted="t", fitted_file=path)
    r = res["blur"]["fitted_oracle"]
    assert r["threshold"] == 0.0 and 0.0 <= r["f1"] <= 1.0 and "f1_best_in_sample" in r
    assert "calibration threshold" in bench_rules.format_results(res)
    none = bench_rules.evaluate([panda_file], resamples=20, fitted="none", fitted_file=path)
    assert "fitted_oracle" not in none["blur"]
    with pytest.raises(InvalidParameterError, match="'t'"):
        bench_rules.evaluate([panda_file], resamples=20, fitted="u", fitted_file=path)


def test_fitting_refuses_rows_outside_the_calibration_seeds(
        panda_file: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    from importlib.metadata import entry_points

    main = entry_points(group="console_scripts")["f2f"].load()
    out = tmp_path / "m.json"
    capfd.readouterr()
    try:
        rc = main(["bench", "fit_oracle", str(panda_file), "--out", str(out)])
    except SystemExit as e:
        rc = e.code
    assert rc == 2  # hashed job seeds
    err = capfd.readouterr().err
    assert "0-99999" in err and "\n" not in err.strip() and not out.exists()
    assert "Traceback" not in err
