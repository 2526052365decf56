"""f2f bench paper1 end to end on two tiny synthetic files: the grid, the report, resume,
and the one protocol read back from every checkpoint."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from bench.paper1.pipeline import run
from bench.paper1.scales import SCALES, get_scale
from f2f.errors import InvalidNameError
from learn.checkpoint import load_checkpoint
from learn.synthetic import write_synthetic_dataset

SCALE = dataclasses.replace(
    get_scale("small"), name="test", n_per_fault=60, height=48, width=64, epochs=1,
    aead_epochs=1, folds=(0, 1), seeds=(0,), models=("mfp", "paad_frozen"),
    ablations=("mfp_rgb",), n_resamples=50)


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    d = tmp_path_factory.mktemp("paper1")
    files = {"blur": d / "blur.h5", "noise": d / "noise.h5"}
    write_synthetic_dataset(files["blur"], n=60, seed=1, height=96, width=128)
    write_synthetic_dataset(files["noise"], n=60, seed=2, height=96, width=128)
    out = d / "out"
    doc = run(SCALE, out, files=files, inference=False, progress=False, command="test")
    return out, doc


def test_report_tables_and_figures(bench_run: tuple[Path, dict[str, Any]]) -> None:
    out, doc = bench_run
    text = (out / "report.md").read_text()
    for heading in ("Table II: failure prediction", "Table III: ablation", "Significance-aware",
                    "Fig. 6", "Calibration", "Which failures", "AEAD", "What is and is not"):
        assert heading in text
    for fig in ("f1_ci.png", "fig6_confusion.png", "reliability.png", "aead_roc.png",
                "pairwise.png"):
        assert (out / fig).stat().st_size > 10_000
    saved = json.loads((out / "results.json").read_text())
    assert set(saved["datasets"]) == {"blur", "noise", "combination"}
    comb = saved["datasets"]["combination"]
    assert {"mfp", "paad_frozen", "paad_backbone", "mfp_rgb",
            "ref:empty_plan"} <= set(comb["models"])
    assert "mfp_rgb" not in saved["datasets"]["blur"]["models"]  # ablations: Combination only
    assert 2 * 120 // 5 <= comb["n_items"] <= 2 * 120 // 5 + 2  # two disjoint folds of 120
    f1 = comb["models"]["mfp"]["p0.5"]["f1"]
    assert f1["ci"][0] <= f1["mean"] <= f1["ci"][1]
    k = len(comb["models"])
    assert len(comb["pairs"]["p0.5"]) == k * (k - 1) // 2
    assert {r["name"] for r in comb["ranking"]["val"]} == set(comb["models"])
    assert saved["header"]["protocol"] == SCALE.protocol()
    assert saved["aead"]["blur"]["curves"][0]["fold"] == 0


def test_every_model_trained_under_one_protocol(bench_run: tuple[Path, dict[str, Any]]
                                                ) -> None:
    """Read the settings back from every checkpoint: only the model, the seed and the
    pretrained source may differ (and the AEAD's epochs and clean frames)."""
    out, _ = bench_run
    seen: dict[str, Any] = {}
    n = 0
    for ck_path in sorted((out / "runs").rglob("model.pt")):
        ck = load_checkpoint(ck_path.parent)
        cfg = dict(ck.train_config)
        fold = int(ck_path.parent.name.split("_")[0][1:])
        assert cfg["fold"] == fold and cfg["n_folds"] == SCALE.n_folds
        assert ck.model_config["height"] == SCALE.height
        if ck.name == "aead":
            assert cfg["epochs"] == SCALE.aead_epochs and cfg["data"]["with_clean"]
            continue
        if ck.name == "paad_frozen":
            assert cfg["init_from"].endswith(f"paad_backbone/f{fold}_s0")
            n_train = len(ck.extra["split"]["train"])
            assert ck.model_config["n_train_batches"] == -(-n_train // SCALE.batch_size)
        for k in ("model", "init_from"):
            cfg.pop(k)
        cfg.pop("fold")
        if seen:
            assert cfg == seen, ck_path
        seen = cfg
        n += 1
    assert n == 3 * 2 * 3 + 2  # 3 datasets x 2 folds x (mfp, paad_backbone, paad_frozen)
    assert seen["epochs"] == SCALE.epochs and seen["lr"] == SCALE.lr  # + 2 folds of rgb


def test_header_times_every_stage(bench_run: tuple[Path, dict[str, Any]]) -> None:
    out, doc = bench_run
    stages = json.loads((out / "results.json").read_text())["header"]["stages"]
    assert list(stages) == ["datasets", "training", "analysis", "report"]  # no inference
    assert all(v["wall_s"] >= 0 and v["cpu_s"] >= 0 for v in stages.values())
    assert "time per stage" in (out / "report.md").read_text()


def test_rerun_resumes_without_training(bench_run: tuple[Path, dict[str, Any]]) -> None:
    out, doc = bench_run
    files = {k: Path(v["path"]) for k, v in doc["header"]["datasets"].items()}
    again = run(SCALE, out, files=files, inference=False, progress=False)
    assert all(r["skipped"] for r in again["runs"])
    a = doc["datasets"]["noise"]["models"]["paad_frozen"]["val"]["f1"]["mean"]
    assert again["datasets"]["noise"]["models"]["paad_frozen"]["val"]["f1"]["mean"] == a


def test_rerun_on_other_data_trains_again(bench_run: tuple[Path, dict[str, Any]],
                                          tmp_path: Path) -> None:
    """A run directory trained on another file (an older dataset in the same --out) is not
    reused: is_done checks the recorded data argument as well as the configuration."""
    from bench.paper1.runner import is_done, plan

    out, doc = bench_run
    files = {k: Path(v["path"]) for k, v in doc["header"]["datasets"].items()}
    units = plan(SCALE, files, out / "runs", "cpu", 1)
    job = units[0][0]
    assert is_done(job)
    moved = {k: tmp_path / f"other_{v.name}" for k, v in files.items()}
    other = plan(SCALE, moved, out / "runs", "cpu", 1)[0][0]
    assert other.out == job.out and other.config == job.config
    assert not is_done(other)


def test_scales() -> None:
    assert set(SCALES) == {"small", "medium", "full"}
    full = get_scale("full")
    assert (full.height, full.width, full.epochs, full.lr) == (240, 320, 50, 5e-5)
    medium = get_scale("medium")
    assert medium.height >= 120 and medium.width >= 160 and len(medium.folds) >= 3
    assert set(medium.models) >= {"mfp", "fino", "paad", "paad_frozen", "cui"}
    assert len(medium.ablations) == 4 and medium.datasets == ("blur", "noise", "combination")
    with pytest.raises(InvalidNameError, match="available"):
        get_scale("huge")


def test_cli_accepts_an_existing_out_to_resume(tmp_path: Path) -> None:
    """``f2f bench paper1 --out DIR`` writes into an existing run directory (a rerun
    resumes), and still refuses a file there."""
    import argparse

    from bench import bench_paper1
    from bench.commands.bench import check_outputs
    from f2f.errors import InvalidParameterError

    parser = argparse.ArgumentParser()
    bench_paper1.add_arguments(parser)
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / "report.md").write_text("earlier run")
    check_outputs(parser.parse_args(["--out", str(out)]), dirs=bench_paper1.OUTPUT_DIRS)
    with pytest.raises(InvalidParameterError, match="existing file"):
        check_outputs(parser.parse_args(["--out", str(out / "report.md")]),
                      dirs=bench_paper1.OUTPUT_DIRS)


def test_partial_run_plans_only_its_datasets_and_folds(tmp_path: Path) -> None:
    from bench.paper1.runner import plan
    from bench.paper1.scales import restrict
    from f2f.errors import InvalidParameterError

    part = restrict(get_scale("medium"), ("blur",), (0,))
    assert part.datasets == ("blur",) and part.folds == (0,)
    assert "partial run" in part.protocol() and "partial" not in get_scale("medium").protocol()
    files = {"blur": tmp_path / "b.h5", "noise": tmp_path / "n.h5"}
    jobs = [j for u in plan(part, files, tmp_path, "cpu", 1) for j in u]
    assert {(j.dataset, j.fold) for j in jobs} == {("blur", 0)}
    assert {j.model for j in jobs} == {*part.models, "paad_backbone", "aead"}
    with pytest.raises(InvalidNameError, match="available"):
        restrict(part, ("snow",))
    with pytest.raises(InvalidParameterError, match="out of range"):
        restrict(part, folds=(5,))


def test_blur_dataset_from_the_motion_preset(tmp_path: Path) -> None:
    """``--blur-preset motion``: the benchmark's Blur file is generated from preset motion
    (the plan-bearing blur of the default pipeline), still keyed "blur", and the protocol
    line and report header say so."""
    import h5py

    from bench.paper1.datasets import ensure_datasets
    from bench.paper1.scales import restrict

    scale = restrict(get_scale("small"), blur_preset="motion")
    assert "preset motion" in scale.protocol() and "preset" not in get_scale("small").protocol()
    with pytest.raises(InvalidNameError, match="available"):
        restrict(get_scale("small"), blur_preset="snow")
    data = ensure_datasets(tmp_path, 2, (1301, 1302), workers=1, progress=False,
                           blur_preset=scale.blur_preset)
    assert set(data) == {"blur", "noise"}
    assert (data["blur"].preset, data["noise"].preset) == ("motion", "noise")
    with h5py.File(data["blur"].path, "r") as f:
        assert f.attrs["preset"] == "motion"
