"""`f2f train` refuses a dataset given twice and reports rows repeated across its inputs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from learn.dataset import check_distinct
from learn.synthetic import write_synthetic_dataset

F2F = Path(sys.executable).with_name("f2f")
TRAIN = ["train", "--model", "mfp", "--epochs", "1", "--batch-size", "8", "--height", "48",
         "--width", "64", "--n-waypoints", "8", "--point-source", "xyz", "--no-progress"]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inputs")
    a = d / "a.h5"
    write_synthetic_dataset(a, n=40, seed=2, height=96, width=128)
    copy = d / "copy_of_a.h5"
    shutil.copy(a, copy)
    # b: a's rows with 10 of them replaced, so 30 rows repeat rows of a
    b = d / "b.h5"
    shutil.copy(a, b)
    with h5py.File(b, "r+") as f:
        img = f["samples/faulty_rgb"]
        for r in range(10):
            img[r] = 255 - img[r]
    c = d / "c.h5"
    write_synthetic_dataset(c, n=30, seed=5, height=96, width=128)
    return {"a": a, "copy": copy, "b": b, "c": c, "dir": d}


def _train(*data: Path, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(F2F), *TRAIN, "--data", *map(str, data), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.parametrize("pair, message", [
    (("a", "a"), "--data lists {a} twice; give each dataset once"),
    (("a", "copy"), "--data {a} and {copy} have the same content (sha256 "),
])
def test_the_same_dataset_twice_is_an_error(files: dict[str, Path], pair: tuple[str, str],
                                            message: str) -> None:
    out = files["dir"] / f"run_{'_'.join(pair)}"
    r = _train(*(files[k] for k in pair), out=out)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message.format(**files) in lines[0], r.stderr
    assert not (out / "model.pt").exists()


def test_rows_repeated_across_files_are_reported(files: dict[str, Path],
                                                 caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level("WARNING"):
        assert check_distinct([str(files["a"]), str(files["b"]), str(files["c"])]) == {
            (str(files["a"]), str(files["b"])): 30}
    assert f"30 rows of {files['b']} repeat rows of {files['a']}" in caplog.text
    assert check_distinct([str(files["a"]), str(files["c"])]) == {}
    with h5py.File(files["a"], "r") as f:  # the fixture's rows are distinct images
        assert len({f["samples/faulty_rgb"][r].tobytes() for r in range(40)}) == 40
