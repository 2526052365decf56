"""f2f train / evaluate / predict end to end on a tiny synthetic file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from bench.cli import main as f2f
from learn.checkpoint import load_checkpoint
from learn.synthetic import write_synthetic_dataset

COMMON = ["--epochs", "2", "--batch-size", "8", "--height", "48", "--width", "64",
          "--n-waypoints", "8", "--point-source", "xyz", "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("learn_cli")
    data = d / "tiny.h5"
    write_synthetic_dataset(data, n=40, seed=2, height=96, width=128)
    for model in ("mfp", "aead"):
        rc = f2f(["train", "--model", model, "--data", str(data), "--out", str(d / model),
                  *COMMON])
        assert rc == 0
    return {"data": data, "mfp": d / "mfp", "aead": d / "aead"}


def test_train_writes_checkpoint_csv_and_test_metrics(runs: dict[str, Path]) -> None:
    rows = list(csv.DictReader(open(runs["mfp"] / "metrics.csv")))
    assert [r["epoch"] for r in rows] == ["1", "2"] and "val_f1" in rows[0]
    res = json.loads((runs["mfp"] / "test_metrics.json").read_text())
    assert res["n_test"] == 8 and 0.0 <= res["f1"] <= 1.0 and res["selected_epoch"] in (1, 2)
    ck = load_checkpoint(runs["mfp"])
    split = ck.extra["split"]
    assert not set(split["test"]) & (set(split["train"]) | set(split["val"]))
    assert ck.train_config["data"]["height"] == 48
    ae = load_checkpoint(runs["aead"])
    assert ae.extra["threshold_rule"] == "two_sided" and float(ae.model.threshold) > 0


def test_evaluate_and_predict(runs: dict[str, Path], capsys: pytest.CaptureFixture[str]
                              ) -> None:
    out = runs["mfp"] / "e.json"
    assert f2f(["evaluate", "--checkpoint", str(runs["mfp"]), "--data", str(runs["data"]),
                "--json", str(out), "--timing-batches", "2"]) == 0
    res = json.loads(out.read_text())
    assert res["split"] == "test" and res["n"] == 8 and len(res["confusion_matrix"]) == 2
    assert res["inference"]["cpu"]["n_batches"] == 2 and "cpu_fast" in res["inference"]
    capsys.readouterr()
    assert f2f(["predict", "--aead", str(runs["aead"]), "--mfp", str(runs["mfp"]),
                "--data", str(runs["data"]), "--index", "0", "--json"]) == 0
    dec = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert dec["decision"] in ("proceed", "terminate")
    assert dec["mfp_run"] == dec["abnormal"]
    assert (dec["failure_probability"] is None) == (not dec["abnormal"])


def test_bad_model_field_is_an_error(runs: dict[str, Path]) -> None:
    rc = f2f(["train", "--model", "mfp", "--data", str(runs["data"]), "--out",
              str(runs["mfp"].parent / "bad"), *COMMON, "--set", "model.nope=1"])
    assert rc == 2


def test_train_and_evaluate_on_several_files(runs: dict[str, Path], tmp_path: Path) -> None:
    """The Combination: --data A B trains on both; evaluate on A B reuses the test split."""
    other = tmp_path / "other.h5"
    write_synthetic_dataset(other, n=30, seed=5, height=96, width=128)
    out = tmp_path / "comb"
    assert f2f(["train", "--model", "mfp", "--data", str(runs["data"]), str(other), "--out",
                str(out), *COMMON]) == 0
    res = json.loads((out / "test_metrics.json").read_text())
    assert res["n_test"] == 14  # 20% of 70
    assert f2f(["evaluate", "--checkpoint", str(out), "--data", str(runs["data"]), str(other),
                "--json", str(tmp_path / "e.json"), "--timing-batches", "0"]) == 0
    ev = json.loads((tmp_path / "e.json").read_text())
    assert ev["split"] == "test" and ev["trained_on_this_file"] and ev["n"] == 14
    assert ev["f1"] == pytest.approx(res["f1"])


def test_protocol_merge(runs: dict[str, Path], tmp_path: Path) -> None:
    import argparse

    from bench.commands import protocol as command
    from learn import protocol

    p = argparse.ArgumentParser()
    command.add_arguments(p)
    base = ["--data", str(runs["data"]), "--models", "mfp", "--epochs", "1", "--height", "48",
            "--width", "64", "--batch-size", "8", "--point-source", "xyz"]
    for s in ("0", "1"):
        assert command.main(p.parse_args(base + ["--seeds", s, "--out", str(tmp_path / s)])) == 0
    png = tmp_path / "f1.png"
    assert command.main(p.parse_args(["--merge", str(tmp_path / "0"), str(tmp_path / "1"),
                                       "--out", str(tmp_path / "m"), "--plot", str(png)])) == 0
    doc = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert doc["summary"]["tiny"]["mfp"]["n"] == 2 and doc["protocol"].endswith("seeds [0, 1]")
    assert 0.0 <= doc["summary"]["tiny"]["mfp"]["flagged:success"] <= 1.0
    assert "| tiny | mfp |" in (tmp_path / "m" / "summary.md").read_text().split("ground truth")[1]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert protocol._paper_key("blur_2000") == "blur" and protocol._paper_key("tiny") is None
    with pytest.raises(Exception, match="not found"):
        protocol.merge([str(tmp_path / "nope")], tmp_path / "x")
