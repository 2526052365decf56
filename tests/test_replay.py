"""f2f replay: rows re-simulated from the stored seed and config are byte-identical to the
stored rows, and a changed byte is found and named (issue 18, part 4)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import h5py

from datagen import layout
from datagen.replay import replay_rows


def test_twenty_rows_of_a_fresh_dataset_replay_byte_identical(panda40: Path) -> None:
    rows, note = replay_rows(panda40, list(range(20)))
    assert note == ""
    assert [r.index for r in rows] == list(range(20))
    with h5py.File(panda40, "r") as f:
        seeds = f[layout.SAMPLES][layout.SEED][:20].tolist()
    assert [r.seed for r in rows] == seeds
    for r in rows:
        assert r.match, (r.index, r.diffs)
        assert {"faulty_rgb", "clean_rgb", "mask", "outcome", "waypoints"} <= set(r.compared)
        assert "timings" not in r.compared and "time_sample" not in r.compared


def test_a_changed_byte_is_found(panda40: Path, tmp_path: Path) -> None:
    bad = tmp_path / "tampered.h5"
    shutil.copy(panda40, bad)
    with h5py.File(bad, "r+") as f:
        g = f[layout.SAMPLES]
        img = g[layout.FAULTY_RGB][3]
        img[100, 200, 1] ^= 1
        g[layout.FAULTY_RGB][3] = img
        k = g[layout.CAMERA_K][5]
        k[0, 0] += 1.0
        g[layout.CAMERA_K][5] = k
    rows, _ = replay_rows(bad, [2, 3, 5])
    assert [r.match for r in rows] == [True, False, False]
    assert [(d.name, d.differing) for d in rows[1].diffs] == [(layout.FAULTY_RGB, 1)]
    assert [d.name for d in rows[2].diffs] == [layout.CAMERA_K]
    r = subprocess.run([sys.executable, "-m", "bench.cli", "replay", str(bad), "--index", "3"],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 1, r.stderr
    assert "DIFFER" in r.stdout and "faulty_rgb (1 of 921600 bytes)" in r.stdout
    ok = subprocess.run([sys.executable, "-m", "bench.cli", "replay", str(panda40), "--index",
                         "7"], capture_output=True, text=True, timeout=300, check=False)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.startswith("MATCH") and "byte-identical" in ok.stdout
