"""Every `f2f` subcommand over a table of plausible bad arguments: exit code 2, exactly one
line on stderr (`f2f <command>: error: ...`), no traceback, and nothing written.

The commands run in this process through the console script's entry point (a fresh
process per case would cost a torch import each); stderr is captured at the file
descriptor, so C-level output and the logging the CLI configures count too, and an
exception escaping the entry point fails the case as the traceback it would print.
`tests/test_generate_robust.py` runs `f2f generate`'s cases in real processes.
"""

from __future__ import annotations

import logging
import shutil
from importlib.metadata import entry_points
from pathlib import Path

import h5py
import pytest

from learn.synthetic import write_synthetic_dataset

MAIN = entry_points(group="console_scripts")["f2f"].load()
SMALL = ["--epochs", "1", "--batch-size", "8", "--height", "48", "--width", "64",
         "--n-waypoints", "8", "--point-source", "xyz", "--no-progress"]


def run(argv: list[str], capfd: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """(exit code, stderr) of ``f2f ARGV``, with logging set up as in a fresh process."""
    root = logging.getLogger()
    saved, level = root.handlers[:], root.level
    root.handlers = []  # the CLI's logging.basicConfig installs its stderr handler
    capfd.readouterr()
    try:
        try:
            rc = MAIN(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
    finally:
        for h in root.handlers:
            h.close()
        root.handlers, root.level = saved, level
    return rc, capfd.readouterr().err


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory, panda40: Path) -> dict[str, str]:
    """A synthetic dataset, a damaged copy, an MFP and an AEAD run, a plain file; a real
    Panda dataset, a copy with a damaged image chunk and a truncated copy; bad configs."""
    d = tmp_path_factory.mktemp("cli_errors")
    panda_bad = d / "panda_bad.h5"
    shutil.copy(panda40, panda_bad)
    with h5py.File(panda_bad, "r") as f:
        info = f["samples"]["faulty_rgb"].id.get_chunk_info(0)
    with open(panda_bad, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(b"\xde\xad\xbe\xef")
    (d / "truncated.h5").write_bytes(Path(panda40).read_bytes()[:4096])
    (d / "badkey.json").write_text('{"job": {"preset": "blur"}, "pandas": {}}')
    (d / "badjob.toml").write_text('[job]\npresett = "blur"\n')
    (d / "badfield.json").write_text('{"panda": {"camera": {"hieght": 3}}}')
    (d / "badvalue.json").write_text('{"job": {"n": 0}}')
    data = d / "tiny.h5"
    write_synthetic_dataset(data, n=40, seed=2, height=96, width=128)
    corrupt = d / "corrupt.h5"  # the same rows, faulty_rgb with checksums, every chunk damaged
    shutil.copy(data, corrupt)
    with h5py.File(corrupt, "r+") as f:
        g = f["samples"]
        img = g["faulty_rgb"][...]
        del g["faulty_rgb"]
        ds = g.create_dataset("faulty_rgb", data=img, chunks=(1, *img.shape[1:]),
                              compression="lzf", fletcher32=True)
        infos = [ds.id.get_chunk_info(i) for i in range(len(img))]
    with open(corrupt, "r+b") as fh:
        for info in infos:
            fh.seek(info.byte_offset + info.size // 2)
            fh.write(b"\xde\xad\xbe\xef")
    for model in ("mfp", "aead"):
        assert MAIN(["train", "--model", model, "--data", str(data), "--out",
                     str(d / model), *SMALL]) == 0
    (d / "file.txt").write_text("not a directory")
    return {"data": str(data), "corrupt": str(corrupt), "mfp": str(d / "mfp"),
            "aead": str(d / "aead"), "dir": str(d), "file": str(d / "file.txt"),
            "missing": str(d / "missing.h5"), "nodir": str(d / "no" / "such" / "dir"),
            "panda": str(panda40), "panda_bad": str(panda_bad),
            "truncated": str(d / "truncated.h5")}


TRAIN = ["train", "--model", "mfp", "--data", "{data}", "--out", "{dir}/t", *SMALL]
EVAL = ["evaluate", "--checkpoint", "{mfp}", "--data", "{data}", "--timing-batches", "0"]
PREDICT = ["predict", "--aead", "{aead}", "--mfp", "{mfp}", "--data", "{data}", "--index", "0"]
VIEW = ["view", "--scene", "panda", "--seed", "0", "--out", "{dir}/v.png"]
FLY = ["fly", "--seed", "0", "--distance", "5", "--max-frames", "2", "--no-video",
       "--out", "{dir}/fly"]
PROTOCOL = ["protocol", "--data", "{data}", "--models", "mfp", "--seeds", "0", "--epochs", "1",
            "--height", "48", "--width", "64", "--point-source", "xyz", "--out", "{dir}/p"]
GEN = ["generate", "--preset", "blur", "--n", "1", "--workers", "1", "--no-progress",
       "--out", "{dir}/g.h5"]

# A damaged file is found while the command works: its progress log may come first, and
# what it wrote so far (a run directory) stays.
WORK = True
# (argv, text the one error line must contain[, found during the work])
CASES: list[tuple[list[str], str] | tuple[list[str], str, bool]] = [
    # the top level and argparse's own errors, one line too
    (["nope"], "invalid choice: 'nope'"),
    ([*TRAIN, "--epochs", "abc"], "argument --epochs: invalid int value: 'abc'"),
    # view
    ([*VIEW[:-1], "{dir}"], "--out {dir} is a directory"),
    ([*VIEW[:-1], "/proc/v.png"], "under /proc"),
    ([*VIEW[:-1], "{dir}/v.txt"], "expected a file ending in .png or .mp4"),
    ([*VIEW, "--seed", "-1"], "--seed must be a non-negative integer, got -1"),
    ([*VIEW, "--blur", "-3"], "--blur and --noise are fault severities"),
    ([*VIEW, "--noise", "-1"], "--blur and --noise are fault severities"),
    ([*VIEW, "--profile", "nope"], "unknown profile 'nope'"),
    # generate (the full table is in test_generate_robust.py)
    ([*GEN, "--n", "0"], "--n must be in [1, 10000000]"),
    ([*GEN[:-1], ""], "--out is empty"),
    # generate --config / --print-config
    ([*GEN, "--config", "{missing}"], "--config {missing} does not exist"),
    (["generate", "--config", "{dir}/badkey.json", "--print-config"],
     "unknown config key(s) ['pandas']"),
    (["generate", "--config", "{dir}/badjob.toml", "--print-config"],
     "unknown config key(s) job.['presett']"),
    (["generate", "--config", "{dir}/badfield.json", "--print-config"],
     "unknown field(s) ['hieght']"),
    (["generate", "--config", "{dir}/badvalue.json", "--print-config"], "--n must be in"),
    (["generate", "--config", "{file}", "--print-config"], "not valid JSON"),
    (["generate", "--config", "{data}", "--print-config"], "has no 'config' attribute"),
    (["generate", "--config", "{truncated}", "--print-config"], "cannot be opened as HDF5"),
    (["generate", "--config", "{dir}", "--print-config"], "is a directory"),
    (["generate", "--scene", "forest", "--config", "{panda}", "--print-config"],
     "is a panda configuration"),
    (["generate", "--preset", "nope", "--print-config"], "unknown preset 'nope'"),
    # replay
    (["replay", "{missing}", "--index", "0"], "missing.h5 does not exist"),
    (["replay", "{dir}", "--index", "0"], "is a directory"),
    (["replay", "{panda}", "--index", "40"],
     "--index 40 is out of range: {panda} has 40 samples (0..39)"),
    (["replay", "{panda}", "--index", "-1"], "--index -1 is out of range"),
    (["replay", "{panda}", "--index", "1", "1"], "lists a row twice"),
    (["replay", "{panda}"], "the following arguments are required: --index"),
    (["replay", "{panda}", "--index", "x"], "invalid int value: 'x'"),
    (["replay", "{file}", "--index", "0"], "not an HDF5 file"),
    (["replay", "{truncated}", "--index", "0"], "cannot be opened as HDF5"),
    (["replay", "{data}", "--index", "0"], "has no 'config' attribute"),
    (["replay", "{panda_bad}", "--index", "0"], "row 0 of faulty_rgb is unreadable"),
    # export
    (["export", "hf", "{missing}", "--out", "{dir}/e"], "FILE {missing} does not exist"),
    (["export", "lerobot", "{missing}", "--out", "{dir}/e"], "FILE {missing} does not exist"),
    (["export", "hf", "{dir}", "--out", "{dir}/e"], "is a directory"),
    (["export", "hf", "{panda}", "--out", "{dir}"], "exists and is not empty"),
    (["export", "lerobot", "{panda}", "--out", "{dir}"], "exists and is not empty"),
    (["export", "hf", "{panda}", "--out", "{file}"], "is an existing file"),
    (["export", "hf", "{panda}", "--out", "/proc/e"], "under /proc"),
    (["export", "hf", "{file}", "--out", "{dir}/e"], "not an HDF5 file"),
    (["export", "lerobot", "{truncated}", "--out", "{dir}/e"], "cannot be opened as HDF5"),
    (["export", "hf", "{data}", "--out", "{dir}/e"], "has no 'config' attribute"),
    (["export", "lerobot", "{panda}", "--out", "{dir}/e", "--fps", "7"],
     "--fps 7: frames are taken at control ticks (100 Hz)"),
    (["export", "lerobot", "{panda}", "--out", "{dir}/e", "--fps", "0"], "--fps 0"),
    (["export", "lerobot", "{panda}", "--out", "{dir}/e", "--limit", "-1"],
     "--limit must be >= 0"),
    (["export", "hf", "{panda}", "--out", "{dir}/e", "--fps", "5"],
     "apply to f2f export lerobot only"),
    (["export", "nope", "{panda}", "--out", "{dir}/e"], "invalid choice: 'nope'"),
    (["export", "hf", "{panda}"], "the following arguments are required: --out"),
    (["export", "hf", "{panda_bad}", "--out", "{dir}/e"], "row 0 of faulty_rgb is unreadable",
     WORK),
    # validate
    (["validate", "{missing}"], "missing.h5"),
    (["validate", "{dir}"], "is a directory"),
    # train
    ([*TRAIN, "--batch-size", "0"], "batch_size=0 is out of range; valid: >= 1"),
    ([*TRAIN, "--epochs", "0"], "epochs=0 is out of range; valid: >= 1"),
    ([*TRAIN, "--lr", "-1"], "lr=-1.0 is out of range; valid: > 0"),
    ([*TRAIN, "--val-frac", "1.5"], "val_frac=1.5 is out of range"),
    ([*TRAIN, "--device", "gpu"], "device='gpu' is out of range; valid: auto, cpu, cuda"),
    ([*TRAIN, "--height", "0"], "DataConfig.height=0 is out of range; valid: >= 16 px"),
    ([*TRAIN, "--threads", "-2"], "threads=-2 is out of range"),
    ([*TRAIN[:4], "{missing}", *TRAIN[5:]], "missing.h5"),
    ([*TRAIN[:4], "{data}", "{data}", *TRAIN[5:]], "lists {data} twice"),
    ([*TRAIN[:6], "{file}", *TRAIN[7:]], "is an existing file"),
    ([*TRAIN[:6], "/proc/run", *TRAIN[7:]], "under /proc"),
    ([*TRAIN[:4], "{corrupt}", *TRAIN[5:]], "is unreadable", WORK),
    # evaluate
    ([*EVAL, "--json", "{nodir}/e.json"], "does not exist"),
    ([*EVAL, "--json", "{dir}"], "is a directory"),
    ([*EVAL, "--batch-size", "0"], "--batch-size must be at least 1"),
    ([*EVAL, "--device", "gpu"], "device='gpu' is out of range"),
    ([*EVAL[:2], "{dir}/none", *EVAL[3:]], "none"),
    ([*EVAL[:4], "{corrupt}", *EVAL[5:]], "is unreadable", WORK),
    # predict
    ([*PREDICT[:-1], "99"], "--index 99 is out of range: {data} has 40 samples (0..39)"),
    ([*PREDICT[:-1], "-1"], "--index -1 is out of range"),
    ([*PREDICT, "--threshold", "2"], "--threshold 2.0 is not a probability"),
    ([*PREDICT[:6], "{corrupt}", *PREDICT[7:]], "is unreadable", WORK),
    ([*PREDICT[:2], "{mfp}", *PREDICT[3:]], "not aead"),
    # fly
    ([*FLY, "--distance", "-5"], "--distance"),
    ([*FLY, "--condition", "fault:motion_blur@-1"], "severity 1..5"),
    ([*FLY, "--condition", "fault:motion_blur@x"], "severity 1..5"),
    ([*FLY, "--condition", "nope"], "unknown condition 'nope'"),
    ([*FLY, "--seed", "-1"], "--seed"),
    ([*FLY[:-1], "{file}"], "is an existing file"),
    ([*FLY, "--set", "flight.speed=-1"], "flight.speed=-1.0 is out of range; valid: > 0 m/s"),
    ([*FLY, "--workers", "0"], "--workers must be >= 1"),
    ([*FLY, "--workers", "2"], "give --seeds S1 S2"),
    ([*FLY, "--seeds", "1", "--ray-address", "auto"], "--ray-address is for --backend ray"),
    ([*FLY, "--seeds", "3", "3"], "--seeds must be distinct non-negative integers"),
    ([*FLY, "--policy", "random", "--no-labels"], "maneuvers trigger on the depth-quality label"),
    ([*FLY, "--seeds", "-2"], "--seeds must be distinct non-negative integers"),
    ([*FLY, "--depth", "mono"], "invalid choice: 'mono'"),
    ([*FLY, "--backend", "dask"], "invalid choice: 'dask'"),
    # protocol
    ([*PROTOCOL, "--plot", "{nodir}/p.png"], "does not exist; create it"),
    ([*PROTOCOL[:-2], "--out", "{file}"], "is an existing file"),
    ([*PROTOCOL[:2], "{missing}", *PROTOCOL[3:]], "missing.h5 does not exist"),
    ([*PROTOCOL, "--epochs", "0"], "epochs=0 is out of range; valid: >= 1"),
    ([*PROTOCOL, "--models", "nope"], "invalid choice: 'nope'"),
    (["protocol", "--out", "{dir}/p", "--merge", "{missing}"], "not a protocol output"),
    # response
    (["response", "--forests", "0", "--out", "{dir}/r.pkl"], "--forests must be >= 1"),
    (["response", "--seconds", "-1", "--out", "{dir}/r.pkl"], "--seconds > 0"),
    (["response", "--out", "{nodir}/r.pkl"], "does not exist; create it"),
    (["response", "--cases", "{dir}", "--out", "{dir}/r.pkl"], "is a directory"),
    # bench
    (["bench", "nope"], "unknown benchmark 'nope'"),
    (["bench", "table1", "{missing}"], "missing.h5"),
    (["bench", "table1", "{data}", "--plot", "{nodir}/t.png"], "does not exist; create it"),
    (["bench", "table1", "{data}", "--plot", "{dir}/t.txt"], "expected a file ending in .png"),
    (["bench", "gallery", "--severity", "-1", "--out", "{dir}/g.png"], "invalid choice: -1"),
    (["bench", "episode", "--json", "{nodir}/e.json"], "does not exist; create it"),
    (["bench", "paper2", "--scale", "huge", "--out", "{dir}/p2"], "invalid choice: 'huge'"),
    (["bench", "paper2", "--workers", "0", "--out", "{dir}/p2"], "--workers must be >= 1"),
    (["bench", "paper2", "--data-dir", "{file}", "--out", "{dir}/p2"], "is an existing file"),
    (["bench", "paper2", "--data-dir", "{file}/d", "--out", "{dir}/p2"], "is not a directory"),
    (["bench", "paper2", "--data-dir", "/proc/f2f", "--out", "{dir}/p2"], "a kernel interface"),
    (["bench", "paper2"], "the following arguments are required: --out"),
    (["bench", "paper2", "--out", "{file}"], "is an existing file; a run directory is needed"),
    (["bench", "forest", "--paired-label-table", "--conditions", "gain", "gain"],
     "--conditions must name distinct conditions"),
    (["bench", "forest", "--paired-label-table", "--seconds", "0"], "--seconds must be > 0"),
    (["generate", "--scene", "forest", "--preset", "introspection", "--n", "1", "--set",
      "frames.seconds=0", "--out", "{dir}/f.h5"], "frames.seconds=0.0 is out of range"),
    (["generate", "--scene", "forest", "--preset", "introspection", "--n", "1", "--set",
      "sim.failure.depth_label=false", "--out", "{dir}/f.h5"],
     "drop --set sim.failure.depth_label=false"),
    (["bench", "forest", "--seconds", "0"], "--seconds must be > 0"),
    (["bench", "forest", "--seconds", "0.01"], "less than one frame at 16 fps"),
    (["bench", "forest", "--seed", "-1"], "--seed must be a non-negative integer"),
    (["bench", "forest", "--label-table", "--seconds", "0"], "--seconds must be > 0"),
    (["bench", "forest", "--failure-table", "--skip", "-1"], "--skip >= 0"),
    (["bench", "forest", "--failure-table", "--seeds", "-1"], "--seeds must be distinct"),
    (["bench", "forest", "--failure-table", "--conditions", "good", "nope"],
     "unknown condition 'nope'"),
    (["bench", "forest", "--failure-table", "--conditions", "fault:nope"],
     "unknown camera fault 'nope'"),
    (["bench", "forest", "--compare", "mono"], "--compare takes distinct depth sources"),
    (["bench", "forest", "--failure-table", "--depth", "true"],
     "--depth is not used by --failure-table"),
    (["bench", "forest", "--no-labels"], "--no-labels is an option of --compare"),
    (["bench", "forest", "--picture", "{dir}/d.png"], "--picture is an option of --depth-table"),
    (["bench", "forest", "--label-table", "--depth", "true"], "with --depth true there is no"),
    (["bench", "forest", "--depth-table", "--picture", "{dir}/d.txt"],
     "expected a file ending in .png"),
    (["bench", "rules", "{missing}"], "missing.h5"),
    (["bench", "rules", "{data}", "--resamples", "0"], "--resamples must be >= 1"),
    (["bench", "rules", "{data}", "--json", "{nodir}/r.json"], "does not exist; create it"),
]


@pytest.mark.parametrize("case", CASES, ids=[" ".join(c[0][:1] + c[0][-2:]) for c in CASES])
def test_bad_argument_is_one_line_exit_2(case: tuple, env: dict[str, str],
                                        capfd: pytest.CaptureFixture[str]) -> None:
    argv = [a.format(**env) for a in case[0]]
    expect, work = case[1].format(**env), len(case) > 2 and case[2]
    before = sorted(p.name for p in Path(env["dir"]).iterdir())
    rc, err = run(argv, capfd)
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    if work:  # the progress log of the work done before the damage was found
        lines = [ln for ln in lines if not ln.startswith(("INFO ", "WARNING "))]
    assert rc == 2 and len(lines) == 1, (rc, err)
    assert lines[0].startswith("f2f"), lines[0]
    assert "error: " in lines[0] and expect in lines[0], lines[0]
    if not work:
        assert sorted(p.name for p in Path(env["dir"]).iterdir()) == before  # nothing written
