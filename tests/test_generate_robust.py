"""`f2f generate` under crashes, write failures, concurrent writers and bad arguments.

Every case runs the real console script in a real process: a resume after the merge was
lost (``--keep-shards`` then deleting OUT; a process the kernel kills inside the merge), a
file-size limit (``RLIMIT_FSIZE``, what ``ulimit -f`` sets) hit in a shard write and in the
merge, a second writer with ``--overwrite`` while a job runs (the job is SIGSTOPped while it
holds its lock, so nothing races), a shard held open by another process, a corrupt chunk in
a finished shard, and arguments refused before any work. One reference job (blur, 4 samples,
one shard per sample, ``--keep-shards``) is generated once; each test starts from a copy of
its shards and compares the bytes it ends with against the reference file.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

N = 4
SEED = 5
# The default planner config: a solve's outcome is decided by its validity-check budget
# alone, and the wall clock, which keeps running while a test holds a job SIGSTOPped, is a
# 60 s safety net that raises instead of ending a solve without a path. (With the old 1 s
# wall-clock bound a solve caught by the stop became a plan_failure and its row differed
# from the reference's: seen in CI on 2026-12-25, test_second_writer_is_refused_even_with_
# overwrite; the jobs here then set planner.solve_time=60, now the default.)
JOB = ["generate", "--preset", "blur", "--n", str(N), "--seed", str(SEED), "--no-progress"]
F2F = Path(sys.executable).with_name("f2f")
# The f2f entry point with the file-size signal at its default action: the kernel kills the
# process (like SIGKILL: no handler, no cleanup) the moment a write crosses RLIMIT_FSIZE.
# Python ignores SIGXFSZ at startup, which turns the same limit into an EFBIG write error.
KILLED_AT_LIMIT = (
    "import signal, sys\n"
    "signal.signal(signal.SIGXFSZ, signal.SIG_DFL)\n"
    "from importlib.metadata import entry_points\n"
    "main = entry_points(group='console_scripts')['f2f'].load()\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def f2f(*args: str, fsize: int | None = None, killed_at_limit: bool = False,
        timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run ``f2f ARGS`` (optionally under a file-size limit of ``fsize`` bytes)."""

    def limit() -> None:
        if fsize is not None:
            _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, hard))

    cmd = ([sys.executable, "-c", KILLED_AT_LIMIT, *args] if killed_at_limit
           else [str(F2F), *args])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limit, check=False)


def one_line_error(r: subprocess.CompletedProcess[str]) -> str:
    """The single stderr line of a refused command (exit code 2, no traceback)."""
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr[-3000:]
    return lines[0]


def error_line(r: subprocess.CompletedProcess[str]) -> str:
    """The single error line of a job that stopped (exit code 2, no traceback); the job's
    progress log (``resuming ...``) may come before it."""
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and errors[0].startswith("f2f generate: error: "), r.stderr[-3000:]
    return errors[0]


def data_bytes(path: Path, rows: int | None = None) -> dict[str, bytes]:
    """Bytes of every deterministic /samples dataset (the wall-clock columns excluded)."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, ds in f["samples"].items():
            if not bool(ds.attrs["deterministic"]):
                continue
            a = ds[: ds.shape[0] if rows is None else rows]
            out[name] = a.tobytes() if a.dtype != object else json.dumps(
                [x.decode() for x in a]).encode()
    return out


def shards(out: Path) -> Path:
    return out.with_name(out.name + ".shards")


def committed(directory: Path) -> int:
    total = 0
    for p in directory.glob("shard-*.h5"):
        try:
            with h5py.File(p, "r", locking=False) as f:
                total += int(f.attrs.get("n_committed", 0))
        except OSError:  # its metadata is being flushed right now
            pass
    return total


def wait_for(cond, what: str, proc: subprocess.Popen[bytes] | None = None,
             timeout: float = 180) -> None:
    """Poll ``cond()`` until it holds (bounded; fails early if ``proc`` exits)."""
    deadline = time.monotonic() + timeout
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process exited ({proc.returncode}) before {what}: "
                                 f"{proc.communicate()[1].decode()[-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def ref(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference job: N blur samples, one shard per sample, shards kept."""
    out = tmp_path_factory.mktemp("robust") / "ref.h5"
    r = f2f(*JOB, "--workers", "1", "--shard-size", "1", "--keep-shards", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(list(shards(out).glob("shard-*.h5"))) == N
    return out


def from_ref(ref: Path, out: Path) -> Path:
    """``out``'s shard directory as the reference job left it (all rows, no OUT)."""
    shutil.copytree(shards(ref), shards(out))
    return out


def assert_complete(out: Path, ref: Path) -> None:
    from datagen.validate import check_file

    assert check_file(out) == (N, [])
    assert data_bytes(out) == data_bytes(ref)
    assert not out.with_name(out.name + ".tmp").exists()
    assert not shards(out).exists()


# ---------------------------------------------------------------- 2. resume never gets stuck

def test_keep_shards_then_deleted_out_completes(ref: Path, tmp_path: Path) -> None:
    out = from_ref(ref, tmp_path / "k.h5")
    r = f2f(*JOB, "--out", str(out))  # default --workers: every core
    assert r.returncode == 0, r.stderr[-3000:]
    assert "4 of 4 samples already done" in r.stderr
    assert_complete(out, ref)


def test_killed_inside_the_merge_then_the_same_command_completes(ref: Path,
                                                                 tmp_path: Path) -> None:
    out = from_ref(ref, tmp_path / "m.h5")
    # Every shard is below the limit, the merged file is not: the kernel kills the job in
    # the middle of writing OUT.tmp.
    limit = ref.stat().st_size // 2
    assert max(p.stat().st_size for p in shards(out).glob("shard-*.h5")) < limit
    r = f2f(*JOB, "--workers", "1", "--out", str(out), fsize=limit, killed_at_limit=True)
    assert r.returncode == -signal.SIGXFSZ, (r.returncode, r.stderr[-3000:])
    assert out.with_name(out.name + ".tmp").exists() and not out.exists()
    r = f2f(*JOB, "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert_complete(out, ref)


# ---------------------------------------------------------------- 5. write failures end cleanly

def test_file_size_limit_in_the_merge_is_one_line_and_resumes(ref: Path,
                                                               tmp_path: Path) -> None:
    out = from_ref(ref, tmp_path / "w.h5")
    r = f2f(*JOB, "--workers", "1", "--out", str(out), fsize=ref.stat().st_size // 2)
    line = error_line(r)
    assert "File too large" in line and "rerun" in line and "resume" in line, line
    assert not out.exists() and not out.with_name(out.name + ".tmp").exists()
    assert committed(shards(out)) == N  # the saved rows survive
    r = f2f(*JOB, "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert_complete(out, ref)


def test_file_size_limit_in_a_shard_write_is_one_line_and_keeps_rows(ref: Path,
                                                                      tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    # One shard of 4 rows under a limit of about half the dataset: rows 0 and 1 fit.
    r = f2f(*JOB, "--workers", "1", "--shard-size", "4", "--out", str(out),
            fsize=ref.stat().st_size // 2)
    line = error_line(r)  # exit code 2: no segfault (-11), no traceback
    assert "File too large" in line and "rerun" in line and "resume" in line, line
    assert not out.exists() and not out.with_name(out.name + ".tmp").exists()
    r = f2f(*JOB, "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    done = [ln for ln in r.stderr.splitlines() if "samples already done" in ln]
    assert done and not done[0].split("resuming")[1].split(":")[1].strip().startswith("0 "), \
        r.stderr[-3000:]
    assert_complete(out, ref)


# ---------------------------------------------------------------- 3. --overwrite and the lock

def test_second_writer_is_refused_even_with_overwrite(ref: Path, tmp_path: Path) -> None:
    out = tmp_path / "o.h5"
    job = [*JOB[:4], "3", *JOB[5:], "--workers", "1", "--shard-size", "1", "--out", str(out)]
    a = subprocess.Popen([str(F2F), *job], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         start_new_session=True)
    try:
        wait_for(lambda: committed(shards(out)) >= 1, "job A's first row", a)
        os.killpg(a.pid, signal.SIGSTOP)  # A holds its lock, mid-job, for as long as we like
        before = sorted(p.name for p in shards(out).iterdir())
        plain = one_line_error(f2f(*job))
        assert "another f2f generate is writing" in plain
        assert one_line_error(f2f(*job, "--overwrite")) == plain
        other = [*job[:6], str(SEED + 1), *job[7:]]  # another job into the same OUT
        assert one_line_error(f2f(*other, "--overwrite")) == plain
        assert sorted(p.name for p in shards(out).iterdir()) == before
        assert not out.exists()
    finally:
        os.killpg(a.pid, signal.SIGCONT)
    _, err = a.communicate(timeout=300)
    assert a.returncode == 0, err.decode()[-3000:]
    from datagen.validate import check_file

    assert check_file(out) == (3, [])
    assert data_bytes(out) == data_bytes(ref, rows=3)  # row i does not depend on --n


def test_a_shard_open_in_another_process_is_never_deleted(ref: Path, tmp_path: Path) -> None:
    out = from_ref(ref, tmp_path / "h.h5")
    held = shards(out) / "shard-0001.h5"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, h5py; f = h5py.File(sys.argv[1], 'r+'); "
         "print('open', flush=True); sys.stdin.read()", str(held)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "open"
        line = one_line_error(f2f(*JOB, "--out", str(out)))
        assert "shard-0001.h5" in line and "open in another process" in line, line
        assert held.exists() and not out.exists()
    finally:
        holder.communicate("", timeout=60)
    r = f2f(*JOB, "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "4 of 4 samples already done" in r.stderr
    assert_complete(out, ref)


# ---------------------------------------------------------------- 4. merge verifies its copies

def test_corrupt_chunk_in_a_finished_shard_is_regenerated(ref: Path, tmp_path: Path) -> None:
    out = from_ref(ref, tmp_path / "c.h5")
    bad = shards(out) / "shard-0002.h5"
    with h5py.File(bad, "r") as f:
        assert bool(f.attrs["closed"])
        info = f["samples/faulty_rgb"].id.get_chunk_info(0)
    with open(bad, "r+b") as fh:  # flip one byte inside the image chunk of sample 2
        fh.seek(info.byte_offset + info.size // 2)
        b = fh.read(1)
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes([b[0] ^ 0xFF]))
    r = f2f(*JOB, "--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "shard-0002.h5 row 0 (sample 2)" in r.stderr and "regenerat" in r.stderr, \
        r.stderr[-3000:]
    assert_complete(out, ref)


# ---------------------------------------------------------------- 6. arguments checked first

BAD_ARGS = [
    (["--seed", "99999999999999999999999"], "--seed"),
    (["--seed", "-1"], "--seed"),
    (["--n", "1000000000000"], "--n"),
    (["--n", "0"], "--n"),
    (["--workers", "0"], "--workers"),
    (["--shard-size", "0"], "--shard-size"),
    (["--wmax", "0"], "--wmax"),
    (["--set", "camera.fovy=-5"], "camera.fovy=-5.0 is out of range; valid: (0, 180) deg"),
    (["--set", "camera.width=8"], "camera.width=8 is out of range; valid: [64, 4096] px"),
    (["--set", "perception.median_px=-3"], "perception.median_px=-3 is out of range"),
    (["--set", "scene.cube_size=-0.04"], "scene.cube_size=-0.04 is out of range"),
    (["--set", "camera=3"], "camera is a section (CameraConfig), not a value"),
]
BAD_OUT = [("", "--out is empty"), ("/", "is a directory"), ("{tmp}", "is a directory"),
           ("/proc/f2f.h5", "/proc"), ("{file}/x.h5", "not a directory")]


@pytest.mark.parametrize("args, expect", BAD_ARGS, ids=lambda a: " ".join(a)
                         if isinstance(a, list) else "")
def test_bad_arguments_are_refused_before_any_work(args: list[str], expect: str,
                                                   tmp_path: Path) -> None:
    out = tmp_path / "bad.h5"
    line = one_line_error(f2f(*JOB, "--workers", "1", "--out", str(out), *args))
    assert line.startswith("f2f generate: error: ") and expect in line, line
    assert list(tmp_path.iterdir()) == []  # nothing was created, so nothing blocks a rerun


@pytest.mark.parametrize("out, expect", BAD_OUT)
def test_bad_output_paths_are_refused_before_any_work(out: str, expect: str,
                                                      tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    out = out.format(tmp=tmp_path, file=tmp_path / "file")
    line = one_line_error(f2f(*JOB, "--workers", "1", "--out", out))
    assert line.startswith("f2f generate: error: --out") and expect in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_failed_first_attempt_does_not_block_the_corrected_command(ref: Path,
                                                                   tmp_path: Path) -> None:
    out = tmp_path / "f.h5"
    # A valid value the robot cannot reach: the job stops at its first sample.
    r = f2f(*JOB, "--workers", "1", "--out", str(out), "--set", "camera.look_height=1.4")
    assert "camera.look_height" in error_line(r)
    assert not shards(out).exists() or committed(shards(out)) == 0
    r = f2f(*JOB, "--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    assert_complete(out, ref)
