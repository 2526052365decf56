"""f2f.paths: the checks every command makes of the files it will write or read."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from f2f.errors import InvalidParameterError
from f2f.paths import input_file, output_dir, output_file


@pytest.mark.parametrize("value, message", [
    ("", "--out is empty; name a file"),
    ("/", "--out / is a directory; name a file inside it"),
    ("/proc/x.h5", "--out /proc/x.h5 is under /proc, a kernel interface, not storage"),
    ("/sys/x.h5", "under /sys"),
    ("{file}/x.h5", "{file} is not a directory"),
    ("{tmp}", "--out {tmp} is a directory"),
])
def test_output_file_refusals(value: str, message: str, tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    names = {"tmp": tmp_path, "file": tmp_path / "f"}
    with pytest.raises(InvalidParameterError, match=re.escape(message.format(**names))):
        output_file(value.format(**names), "--out")


def test_output_file_accepts_new_and_existing_files(tmp_path: Path) -> None:
    assert output_file(tmp_path / "a.h5") == tmp_path / "a.h5"
    (tmp_path / "a.h5").write_text("old")
    assert output_file(str(tmp_path / "a.h5")) == tmp_path / "a.h5"
    assert output_file(tmp_path / "new" / "dirs" / "a.h5") == tmp_path / "new/dirs/a.h5"
    assert not (tmp_path / "new").exists()  # a check creates nothing
    with pytest.raises(InvalidParameterError, match="does not exist; create it"):
        output_file(tmp_path / "new" / "a.json", "--json", parent_must_exist=True)
    with pytest.raises(InvalidParameterError, match="expected a file ending in .png or .mp4"):
        output_file(tmp_path / "a.gif", suffixes=(".png", ".mp4"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h5"]  # no probe file left


def test_output_dir_and_input_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    assert output_dir(tmp_path / "run") == tmp_path / "run"
    assert output_dir(tmp_path) == tmp_path
    with pytest.raises(InvalidParameterError, match="is an existing file"):
        output_dir(tmp_path / "f")
    with pytest.raises(InvalidParameterError, match="under /proc"):
        output_dir("/proc/run")
    assert input_file(tmp_path / "f", "--data") == tmp_path / "f"
    with pytest.raises(InvalidParameterError, match="--data .* does not exist"):
        input_file(tmp_path / "g", "--data")
    with pytest.raises(InvalidParameterError, match="is a directory"):
        input_file(tmp_path, "--data")
