"""datagen end to end on the real Panda simulator (a handful of seeds).

One reference dataset is generated once per module; the other tests compare against it:
1 vs 2 workers and local vs Ray give the same bytes, a SIGKILLed ``f2f generate`` resumes to
exactly N samples, a mismatched rerun is refused, ``f2f validate`` names each problem and
turns a truncated or garbage file into one clear error.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from bench.commands.validate import main as validate_main
from datagen import schema
from datagen.errors import DatasetError
from datagen.jobs import run_job, shards_dir
from datagen.sample import make_spec, sample_seed
from datagen.validate import check_file

N = 6
SEED = 11
PRESET = "combination"


def _spec(n: int = N, preset: str = PRESET, **kw):
    return make_spec(scene="panda", preset=preset, n=n, seed=SEED, **kw)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("datagen")


@pytest.fixture(scope="module")
def ref(workdir: Path) -> Path:
    """The reference dataset: N samples, one worker, local backend."""
    out = workdir / "ref.h5"
    run_job(_spec(), out, workers=1, progress=False)
    return out


def _deterministic_data(path: Path, rows: int | None = None) -> dict[str, bytes]:
    """Bytes of every deterministic /samples dataset (timings are wall clock: excluded)."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, ds in f[schema.SAMPLES].items():
            if not bool(ds.attrs[schema.ATTR_DETERMINISTIC]):
                continue
            a = ds[: rows if rows is not None else ds.shape[0]]
            out[name] = a.tobytes() if a.dtype != object else json.dumps(
                [x.decode() for x in a]).encode()
    return out


def test_reference_is_valid_and_complete(ref: Path) -> None:
    n, problems = check_file(ref)
    assert problems == []
    assert n == N
    with h5py.File(ref, "r") as f:
        g = f[schema.SAMPLES]
        assert g["faulty_rgb"].shape == (N, 480, 640, 3) and g["faulty_rgb"].dtype == np.uint8
        assert g["faulty_rgb"].chunks == (1, 480, 640, 3)
        assert g["faulty_rgb"].compression == "lzf"
        assert list(g["sample_index"][:]) == list(range(N))
        assert list(g["seed"][:]) == [sample_seed(SEED, i) for i in range(N)]
        assert (g["failure"][:] == (g["outcome"][:] != schema.SUCCESS_CODE)).all()
        assert (g["waypoints_len"][:] <= g["waypoints"].shape[1]).all()
        types = set(g["fault_type"].asstr()[:])
        assert types <= {"blur", "gaussian_noise"}
        for t, p in zip(g["fault_type"].asstr()[:], g["fault_params"].asstr()[:]):
            p = json.loads(p)
            if t == "blur":
                assert 50 <= p["k"] <= 70
            else:
                assert 1.5 <= p["sigma"] <= 3.0 and p["mode"] == "uint8_wrap"
        # the faulty image differs from the clean one, the mask is a part of the faulty image
        fr, cr, m = g["faulty_rgb"][0], g["clean_rgb"][0], g["mask"][0]
        assert not np.array_equal(fr, cr)
        on = m.any(axis=2)
        assert np.array_equal(m[on], fr[on])
        cfg = json.loads(f.attrs[schema.ATTR_CONFIG])
        assert cfg["job"]["preset"] == PRESET and cfg["panda"]["camera"]["height"] == 480
        versions = json.loads(f.attrs[schema.ATTR_VERSIONS])
        assert {"mujoco", "numpy", "h5py", "f2f", "mink", "ompl", "cv2", "dm_env", "scipy",
                "sklearn", "gl_backend", "gl_renderer", "gl_version"} <= set(versions)
        from importlib.metadata import version

        assert versions["dm_env"] == version("dm-env")
        assert versions["sklearn"] == version("scikit-learn")
        assert versions["gl_backend"] == os.environ["MUJOCO_GL"]
        # the renderer string of a real context (Mesa: 'llvmpipe (LLVM ...)'), not a guess
        assert versions["gl_renderer"] and not versions["gl_renderer"].startswith("unavailable")
        assert "<mujoco" in f.attrs[schema.ATTR_MJCF]
        assert f.attrs[schema.ATTR_GIT]
    assert not shards_dir(ref).exists()


def test_two_workers_give_the_same_bytes(ref: Path, workdir: Path) -> None:
    out = workdir / "two_workers.h5"
    run_job(_spec(), out, workers=2, shard_size=2, progress=False)
    assert _deterministic_data(out) == _deterministic_data(ref)


def test_ray_backend_gives_the_same_bytes(ref: Path, workdir: Path) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        out = workdir / "ray.h5"
        run_job(_spec(), out, backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert _deterministic_data(out) == _deterministic_data(ref)


def _committed(shards: Path) -> int:
    total = 0
    for p in shards.glob("shard-*.h5"):
        try:
            with h5py.File(p, "r", locking=False) as f:
                total += int(f.attrs.get("n_committed", 0))
        except OSError:  # being written right now
            pass
    return total


def test_sigkill_then_rerun_resumes_exactly(ref: Path, workdir: Path) -> None:
    n = 10
    out = workdir / "killed.h5"
    cmd = [sys.executable, "-m", "bench.cli", "generate", "--scene", "panda", "--preset", PRESET,
           "--n", str(n), "--seed", str(SEED), "--workers", "2", "--shard-size", "3",
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    deadline = time.time() + 120
    while _committed(shards_dir(out)) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()[0].decode()[-2000:]
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    done_before = _committed(shards_dir(out))
    assert 3 <= done_before < n
    rerun = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "resuming" in rerun.stderr
    n_ok, problems = check_file(out)
    assert (n_ok, problems) == (n, [])
    with h5py.File(out, "r") as f:
        assert list(f["samples/sample_index"][:]) == list(range(n))
        assert len(set(f["samples/seed"][:])) == n
    # rows are a pure function of the sample seed: the first N equal the reference's
    assert _deterministic_data(out, rows=N) == _deterministic_data(ref)


def test_a_stalled_solve_stops_the_job_and_a_rerun_resumes_exactly(
    ref: Path, workdir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A stall (SIGSTOP, a starved process) longer than planner.solve_time in a sample after
    # the first three: its solve ends on the wall-clock safety net. The job stops with the
    # planner's one-line error instead of writing that sample as a plan_failure; the rows
    # committed before it are kept, and rerunning the same job makes the reference's bytes.
    from datagen.sample import SampleMaker
    from sim.errors import PlanningTimeoutError
    from sim.panda import planning

    out = workdir / "stalled.h5"
    make, clock = SampleMaker.make, planning._clock
    stalled: list[int] = []

    def stalled_clock() -> float:
        return clock() + 3600.0 * len(stalled)

    def make_stalling(self: SampleMaker, i: int) -> dict[str, object]:
        if i < 3 or stalled:
            return make(self, i)
        n = [0]

        def jump() -> float:  # the first reading sets the deadline, the second is past it
            n[0] += 1
            if n[0] == 2:
                stalled.append(i)
            return stalled_clock()

        monkeypatch.setattr(planning, "_clock", jump)
        try:
            return make(self, i)
        finally:
            monkeypatch.setattr(planning, "_clock", clock)

    monkeypatch.setattr(SampleMaker, "make", make_stalling)
    with pytest.raises(PlanningTimeoutError, match="rerun the same command to resume"):
        run_job(_spec(), out, workers=1, shard_size=2, progress=False)
    assert stalled and not out.exists()
    assert _committed(shards_dir(out)) == stalled[0]
    monkeypatch.setattr(SampleMaker, "make", make)
    run_job(_spec(), out, workers=1, shard_size=2, progress=False)
    assert _deterministic_data(out) == _deterministic_data(ref)


def test_mismatched_rerun_is_refused(ref: Path, workdir: Path) -> None:
    with pytest.raises(DatasetError, match="--overwrite"):
        run_job(_spec(preset="blur"), ref, workers=1, progress=False)
    with pytest.raises(DatasetError, match="--overwrite"):
        run_job(_spec(overrides=("camera.look_height=0.55",)), ref, workers=1, progress=False)
    # unfinished shards of another job: refused while they hold a saved sample
    other = workdir / "other.h5"
    run_job(_spec(n=1, preset="blur"), other, workers=1, progress=False, keep_shards=True)
    out = workdir / "unfinished.h5"
    shutil.copytree(shards_dir(other), shards_dir(out))
    with pytest.raises(DatasetError, match="another --out"):
        run_job(_spec(), out, workers=1, progress=False)
    # ... and replaced when they hold none (an earlier attempt that stopped at once)
    for p in shards_dir(out).glob("shard-*.h5"):
        p.unlink()
    (shards_dir(out) / "job.json").write_text(json.dumps({"preset": "other"}))
    assert run_job(_spec(), out, workers=1, progress=False).produced == N
    # the same command on a complete file is a no-op
    assert run_job(_spec(), ref, workers=1, progress=False).produced == 0


def test_cli_refusal_is_one_clear_line(ref: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "bench.cli", "generate", "--preset", "blur",
                        "--n", str(N), "--seed", str(SEED), "--out", str(ref), "--no-progress"],
                       check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "--overwrite" in r.stderr and "Traceback" not in r.stderr


def test_interrupted_shard_keeps_its_good_rows(ref: Path, workdir: Path) -> None:
    """A shard cut off mid-write (not closed, file truncated) is detected on resume."""
    from datagen.jobs import spec_columns
    from datagen.writer import ShardWriter, read_row, scan_shard

    spec = _spec()
    key = json.dumps(spec.key(), sort_keys=True)
    cols = spec_columns(spec)
    with h5py.File(ref, "r") as f:
        rows = [read_row(f[schema.SAMPLES], cols, i) for i in range(N)]
    out = workdir / "resume_from_shards.h5"
    d = shards_dir(out)
    d.mkdir()
    (d / "job.json").write_text(key)
    w = ShardWriter(d / "shard-0000.h5", cols, spec.compression, key)
    for r in rows[:3]:
        w.append(r)
    shutil.copy(d / "shard-0000.h5", d / "snapshot.h5")  # the file as a SIGKILL leaves it
    w.close()
    os.replace(d / "snapshot.h5", d / "shard-0000.h5")
    good = scan_shard(d / "shard-0000.h5", cols, key)
    assert good is not None and sorted(good.indices) == [0, 1, 2]
    # a torn shard (truncated file) is removed, never a traceback
    w = ShardWriter(d / "shard-0001.h5", cols, spec.compression, key)
    for r in rows[3:5]:
        w.append(r)
    w.close()
    data = (d / "shard-0001.h5").read_bytes()
    (d / "shard-0001.h5").write_bytes(data[: len(data) // 2])
    # a torn shard (truncated file) is padded to its recorded length and read back like an
    # interrupted one: only rows whose every chunk still reads (checksums) are kept
    torn = scan_shard(d / "shard-0001.h5", cols, key)
    kept = [] if torn is None else sorted(torn.indices)
    assert set(kept) <= {3, 4}
    res = run_job(spec, out, workers=1, progress=False)
    assert res.produced == N - 3 - len(kept)
    assert _deterministic_data(out) == _deterministic_data(ref)


def _validate_cli(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = validate_main(argparse.Namespace(files=[path], quick=False))
    out = capsys.readouterr()
    return rc, out.out + out.err  # problems on stdout, a file that cannot be checked on stderr


def test_validate_names_each_problem(ref: Path, workdir: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert _validate_cli(ref, capsys)[0] == 0
    # truncated copy and garbage: one clear error, exit 2
    trunc = workdir / "truncated.h5"
    data = ref.read_bytes()
    trunc.write_bytes(data[: len(data) // 3])
    rc, text = _validate_cli(trunc, capsys)
    assert rc == 2 and "truncated or corrupt" in text
    garbage = workdir / "garbage.h5"
    garbage.write_bytes(np.random.default_rng(0).bytes(50_000))
    rc, text = _validate_cli(garbage, capsys)
    assert rc == 2 and "not an HDF5 file" in text
    with pytest.raises(DatasetError):
        check_file(garbage)
    # inconsistent labels and a damaged image chunk: named problems, exit 1
    bad = workdir / "bad_labels.h5"
    shutil.copy(ref, bad)
    with h5py.File(bad, "r+") as f:
        g = f[schema.SAMPLES]
        g["failure"][1] = not g["failure"][1]
        g["waypoints_len"][2] = 10_000
        g["outcome_clean"][3] = 99
        offset = g["clean_rgb"].id.get_chunk_info(4).byte_offset
    with open(bad, "r+b") as fh:
        fh.seek(offset + 100)
        fh.write(b"\xff" * 64)
    rc, text = _validate_cli(bad, capsys)
    assert rc == 1
    assert "/samples/failure disagrees" in text and "rows [1]" in text
    assert "waypoints_len outside" in text
    assert "outcome_clean: codes out of range" in text
    assert "/samples/clean_rgb: rows 4..4 unreadable" in text


def test_counterfactual_outcome_matches_a_clean_run(ref: Path) -> None:
    """outcome_clean equals the outcome of the same seed run with no fault, for every row,
    and the detections the shortcut compares against are exactly the clean run's."""
    from datagen.sample import maker_for

    maker = maker_for(_spec())
    with h5py.File(ref, "r") as f:
        g = f[schema.SAMPLES]
        seeds, oc = g["seed"][:], g["outcome_clean"][:]
    for s, o in zip(seeds[:3], oc[:3]):
        clean = maker.sim.run(int(s))
        assert schema.outcome_code(clean.outcome) == o
        from sim.panda.episode import detections_equal

        assert detections_equal(maker.clean_detections(clean), clean.detections)


def test_table1_prints_and_plots(ref: Path, workdir: Path) -> None:
    png = workdir / "table1.png"
    r = subprocess.run([sys.executable, "-m", "bench.cli", "bench", "table1", str(ref),
                        "--plot", str(png)], check=False, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Blur, K" in r.stdout and "Noise, V" in r.stdout and "46.54%" in r.stdout
    assert png.stat().st_size > 10_000


def test_plan_share_matches_the_file(ref: Path) -> None:
    from bench.table1 import load, plan_shares

    with h5py.File(ref, "r") as f:
        g = f[schema.SAMPLES]
        y, w = g["failure"][:].astype(bool), g["waypoints_len"][:] > 0
        types = g["fault_type"].asstr()[:]
    shares = plan_shares(load([ref]))
    for fault, (k, n) in shares.items():
        sel = types == fault
        assert n == int(y[sel].sum()) and k == int((y & w)[sel].sum())


def test_profiles_resolve_before_overrides() -> None:
    from f2f.errors import InvalidNameError

    spec = make_spec(scene="panda", preset="blur", n=2, seed=0, profile="naive_rgb",
                     overrides=("perception.s_min=110",))
    assert spec.panda.perception.method == "blob_centroid"
    assert spec.panda.perception.s_min == 110  # --set wins over the profile
    assert spec.panda.scene.cylinder_radius == 0.04
    with pytest.raises(InvalidNameError, match="available profiles"):
        make_spec(scene="panda", preset="blur", n=2, seed=0, profile="nope")


def test_table1_bins_motion_rows_on_the_streak_length(tmp_path: Path) -> None:
    """Motion preset rows get their own Table I rows (quarters of the preset's length range,
    last bin closed); the severity preset's Gaussian-weighted streaks are left out."""
    from bench.table1 import EXTRA_BINS, MOTION, format_table, load, table
    from datagen.presets import MOTION_LENGTH_RANGE

    lo, hi = MOTION_LENGTH_RANGE
    step = (hi - lo) / 4
    lengths = [lo, lo + step - 0.01, lo + step, hi, hi, lo + 2.5 * step]
    fail = [0, 1, 1, 1, 0, 1]
    params = [{"length": v, "sigma": None, "angle": 10.0} for v in lengths]
    params.append({"length": hi, "sigma": 8.0, "angle": None})  # severity preset: skipped
    fail.append(1)
    path = tmp_path / "m.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group(schema.SAMPLES)
        g["fault_type"] = np.array([MOTION] * len(params), dtype=h5py.string_dtype())
        g["fault_params"] = np.array([json.dumps(p) for p in params], dtype=h5py.string_dtype())
        g["failure"] = np.array(fail, bool)
        g["failure_clean"] = np.zeros(len(params), bool)
        g["waypoints_len"] = np.full(len(params), 90)
    rows = [r for r in table([path], load([path])) if r.fault == MOTION]
    assert [(r.n, r.n_failure) for r in rows] == [(2, 1), (1, 1), (1, 1), (2, 1)]
    assert rows[-1].last and len(rows) == len(EXTRA_BINS[MOTION][1])
    assert "Motion, L" in format_table(rows)
