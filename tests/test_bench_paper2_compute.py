"""bench.paper2.compute and f2f.shipped: the benchmark's work on local processes or Ray, the
files it needs carried by value, the same results either way."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.paper2.compute import Compute, pool_map
from f2f.errors import InvalidParameterError
from f2f.shipped import ShippedFile, ShippedFileError


def test_a_shipped_file_is_written_once_under_its_hash_and_rewritten_when_damaged(
        tmp_path: Path) -> None:
    src = tmp_path / "model.pt"
    src.write_bytes(b"weights" * 100)
    f = ShippedFile.of(src)
    node = tmp_path / "node"
    p = f.local_path(node)
    assert p.read_bytes() == src.read_bytes() and p.name.endswith("-model.pt")
    mtime = p.stat().st_mtime_ns
    assert f.local_path(node) == p and p.stat().st_mtime_ns == mtime  # reused
    p.write_bytes(b"weights" * 99 + b"xxxxxxx")  # same size, other bytes
    assert f.local_path(node).read_bytes() == src.read_bytes()
    assert [q.name for q in node.iterdir()] == [p.name]  # no temporary left
    with pytest.raises(ShippedFileError, match="cannot read .*missing.pt.*check the path"):
        ShippedFile.of(tmp_path / "missing.pt")
    (tmp_path / "ro").write_text("a file where the directory should be")
    with pytest.raises(ShippedFileError, match="cannot write 'model.pt'"):
        f.local_path(tmp_path / "ro")


@pytest.mark.parametrize("bad", [dict(workers=0), dict(backend="slurm"),
                                 dict(ray_address="head:6379")])
def test_compute_options_are_checked_in_one_line(bad: dict[str, Any]) -> None:
    with pytest.raises(InvalidParameterError, match="--workers|--backend|--ray-address"):
        Compute(**bad)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, list[Any]]:
    """Two short recorded flights and their trajectory-label jobs."""
    import h5py

    from datagen import forest_layout as FL
    from datagen.forest_jobs import make_forest_spec
    from datagen.jobs import run_job
    from datagen.layout import SAMPLES

    d = tmp_path_factory.mktemp("rec")
    spec = make_forest_spec(preset="introspection", n=2, seed=5,
                            overrides=("frames.seconds=0.25", "sim.forest.length=30"))
    run_job(spec, d / "f.h5", workers=1, progress=False)  # type: ignore[arg-type]
    with h5py.File(d / "f.h5", "r") as f:
        g = f[SAMPLES]
        jobs = [(g[FL.IMAGES][i], int(g[FL.SEED][i]), spec, "") for i in range(2)]
    return spec, jobs


def _labels(jobs: list[Any], compute: Compute, d: Path) -> list[tuple[np.ndarray, str]]:
    from bench.paper2 import pipeline as P

    d.mkdir()
    jobs = [(*j[:3], str(d / f"{j[1]}.npy")) for j in jobs]
    seen: list[int] = []
    res = pool_map(P._traj_one, jobs, compute, False, "trajectory label",
                   lambda job, r: (seen.append(job[1]), P._save_labels(job, r)))
    assert sorted(seen) == sorted(j[1] for j in jobs)  # each saved in this process
    for j, (y, src) in zip(jobs, res):
        assert np.array_equal(np.load(j[3]), y)
        assert json.loads(Path(j[3][:-4] + ".source.json").read_text()) == {
            "source_fingerprint": src}
    return res


def test_trajectory_labels_on_ray_are_the_local_pools(recorded: tuple[Any, list[Any]],
                                                      tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    _, jobs = recorded
    local = _labels(jobs, Compute(), tmp_path / "local")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        remote = _labels(jobs, Compute(backend="ray"), tmp_path / "ray")
    finally:
        ray.shutdown()
    assert len(local) == 2 and all(y.size for y, _ in local)
    for (a, sa), (b, sb) in zip(local, remote):
        assert np.array_equal(a, b) and sa == sb


def test_a_flight_reads_its_models_from_shipped_bytes_and_the_driver_writes_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The flight job holds the models' bytes, not paths the worker may not see; its
    result is written where the job names, by the process that gathers the results."""
    from bench.paper2 import pipeline as P
    from bench.paper2.scales import FIG8_SEED, get_scale
    from learn.forest import systems

    scale = get_scale("small")
    models = []
    for name in ("m.pt", "p.pkl", "r.pt"):
        (tmp_path / name).write_bytes(name.encode() * 3)
        models.append(ShippedFile.of(tmp_path / name))
        (tmp_path / name).unlink()  # gone from the driver's disk: the job carries it
    got: list[list[str]] = []

    class Result:
        def as_dict(self) -> dict[str, Any]:
            return {"system": "deliberative", "distance": 1.5}

    monkeypatch.setattr(P, "_parts", lambda sc, *paths: got.append(
        [Path(p).read_bytes().decode() if p else "" for p in paths]))
    monkeypatch.setattr(systems, "fly_system", lambda *a: Result())
    seed = P.situations(FIG8_SEED, 1, scale)[0][0]
    out = tmp_path / "flights" / "f.json"
    out.parent.mkdir()
    job = (scale, "deliberative", 0, seed, (*models, None), str(out))
    res = pool_map(P._fly_one, [job], Compute(), False, "flights", P._save_flight)
    assert got == [["m.ptm.ptm.pt", "p.pklp.pklp.pkl", "r.ptr.ptr.pt", ""]]
    assert json.loads(out.read_text()) == res[0] and res[0]["distance"] == 1.5
    assert res[0]["source_fingerprint"]
