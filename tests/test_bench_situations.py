"""f2f bench situations: the paired summary, its resume and its outputs (no flight flown:
every sample is already in the run directory)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from bench import bench_situations as BS


def _args(out: Path, **kw: object) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    BS.add_arguments(p)
    a = p.parse_args(["--out", str(out), "--n", "4", "--good", "2", "--no-progress"])
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def _row(seed: int, mixture: str, extent: str, family: str, rec: list[bool],
         has: bool = True) -> dict[str, object]:
    return {"seed": seed, "mixture": mixture, "extent": extent, "max_seconds": 40.0,
            "family": family, "has_failure": has, "recovered": rec,
            "crashed": [False] * 4, "alarm_s": 4.0 if has else None,
            "in_stand": (seed % 2 == 0) if extent == "stands" else None,
            "stand_ahead": False if extent == "stands" else None, "cpu_s": 1.0}


def _rows() -> list[dict[str, object]]:
    rows = []
    for s in range(900000, 900004):
        rows.append(_row(s, "local", "flight", "low_light", [False] * 4))
        rows.append(_row(s, "local", "stands", "low_light", [s % 2 == 0, False, True, True]))
    rows += [_row(s, "good", "flight", "good", [True] * 4) for s in (900000, 900001)]
    return rows


def test_summary_pairs_the_same_seeds() -> None:
    summ = BS.summarize(_rows())
    cells = {(c["family"], c["extent"]): c for c in summ["cells"]}
    assert cells[("low_light", "flight")]["oracle"]["mean"] == 0.0
    assert cells[("low_light", "stands")]["oracle"]["mean"] == 1.0
    assert cells[("low_light", "stands")]["random"]["mean"] == pytest.approx(0.625)
    assert cells[("low_light", "stands")]["in_stand"]["mean"] == 0.5
    assert cells[("good", "flight")]["failures"] == 2
    (p,) = summ["paired"]
    assert p["seeds"] == 4 and p["oracle"]["mean"] == 1.0
    assert p["random"]["mean"] == pytest.approx(0.625)


def test_a_complete_run_directory_is_reported_without_flying(tmp_path: Path) -> None:
    lines = [json.dumps(r) for r in _rows()]
    # a foreign sample (other max_seconds) is kept, not read; a line cut by a kill skipped
    lines.append(json.dumps({**_rows()[0], "max_seconds": 12.0}))
    (tmp_path / "samples.jsonl").write_text("\n".join(lines) + '\n{"seed": 9')
    args = _args(tmp_path)
    assert [j for j in BS.jobs_of(args) if j not in BS.read_samples(
        tmp_path / "samples.jsonl")] == []
    assert BS.main(args) == 0
    report = (tmp_path / "report.md").read_text()
    assert "| low_light | stands | 4 / 4 | 100 % [100, 100]" in report
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["paired"][0]["family"] == "low_light"
    assert (tmp_path / "recovery.png").stat().st_size > 10_000


def test_bad_options_are_named(tmp_path: Path) -> None:
    from f2f.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="--n must be at least 1"):
        BS.main(_args(tmp_path, n=0))
    with pytest.raises(InvalidParameterError, match="--max-seconds"):
        BS.main(_args(tmp_path, max_seconds=0.0))
