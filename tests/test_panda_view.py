"""`f2f view --scene panda` writes a readable picture and a video."""

from __future__ import annotations

from pathlib import Path

import cv2
import imageio.v2 as imageio
import pytest

from bench.cli import main


def test_view_png(tmp_path: Path) -> None:
    out = tmp_path / "panda.png"
    assert main(["view", "--scene", "panda", "--seed", "0", "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape == (480, 1280, 3)
    assert img.std() > 20  # not blank


@pytest.mark.slow
def test_view_mp4(tmp_path: Path) -> None:
    out = tmp_path / "panda.mp4"
    assert main(["view", "--scene", "panda", "--seed", "1", "--out", str(out), "--fps", "10"]) == 0
    reader = imageio.get_reader(str(out))
    try:
        assert reader.count_frames() > 20  # type: ignore[attr-defined]
        assert reader.get_data(0).shape[:2] == (480, 640)
    finally:
        reader.close()


def test_view_rejects_unknown_scene_and_suffix(tmp_path: Path) -> None:
    assert main(["view", "--scene", "nope", "--out", str(tmp_path / "x.png")]) == 2
    assert main(["view", "--out", str(tmp_path / "x.gif")]) == 2


def test_view_reproduces_a_dataset_failure(tmp_path: Path, caplog: pytest.LogCaptureFixture
                                           ) -> None:
    """Sample 0 of `f2f generate --profile naive_rgb --preset blur --seed 11` (K 67): the
    cube's blob is gone, the cylinder's stands in, the gripper hits the cylinder."""
    import logging

    from datagen.sample import draw_fault, sample_seed

    seed = sample_seed(11, 0)
    k = draw_fault("blur", seed).params["k"]
    out = tmp_path / "blur.png"
    with caplog.at_level(logging.INFO, logger="bench.commands.view"):
        assert main(["view", "--profile", "naive_rgb", "--seed", str(seed), "--blur", str(k),
                     "--out", str(out)]) == 0
    assert "collision" in caplog.text
    assert main(["view", "--profile", "nope", "--out", str(out)]) == 2
