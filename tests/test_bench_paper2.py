"""f2f bench paper2: the Fig. 8 systems in the simulator (tiny forests), DAgger's data, the
censored distance per intervention, the chunk plan, and the report and figures from a
document built on synthetic failures and flights."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.paper2 import data as D
from bench.paper2.compute import Compute
from bench.paper2.scales import FAIL_TEST_SEED0, SCALES, SHORT_MANEUVERS, Scale, get_scale
from f2f.errors import InvalidNameError, InvalidParameterError
from learn.forest.systems import (
    FIG8,
    SYSTEMS,
    Components,
    ReactivePlanner,
    dagger_reactive,
    distance_per_intervention,
    fly_system,
)

TINY = dataclasses.replace(
    get_scale("small"), name="tiny",
    sim=(*SHORT_MANEUVERS, "sim.forest.length=30", "sim.forest.width=16"),
    intro_channels=(8, 8, 8, 8), intro_fc6=16, intro_feat=8, reactive_epochs=1,
    fig8_forests=2, route=3.0, max_seconds=6.0, n_resamples=200)


class _AlwaysAlarm:
    """A detector that alarms on every frame, with the IntrospectionDetector interface."""

    def __init__(self, intro: Any) -> None:
        self.intro = intro
        self.feature_dim, self.response_dim = 2, 3

    def reset(self) -> None:
        pass

    def push(self, image: np.ndarray) -> float:
        return 1.0

    def alarm(self, score: float) -> bool:
        return True

    def response_features(self, th: np.ndarray) -> np.ndarray:
        return np.ones((len(th), 3), np.float32)


class _NeverAlarm(_AlwaysAlarm):
    """The same interface, never alarming."""

    def push(self, image: np.ndarray) -> float:
        return 0.0

    def alarm(self, score: float) -> bool:
        return False


@pytest.fixture(scope="module")
def parts() -> Components:
    import torch

    from bench.paper2.pipeline import reactive_config
    from learn.forest.introspection import IntrospectionConfig
    from learn.forest.reactive import ReactiveNet

    torch.manual_seed(0)
    intro = type("I", (), {"cfg": IntrospectionConfig()})()
    # the model's own trigger alarms on every frame, the trajectory trigger never
    return Components(detector=_AlwaysAlarm(intro),
                      choose_learned=lambda x, th, mp: np.full(len(x), 2),
                      reactive=ReactiveNet(reactive_config(TINY)).eval(),
                      triggers={"trajectory": _NeverAlarm(intro)})


@pytest.fixture(scope="module")
def forest() -> tuple[int, Any]:
    from bench.paper2.pipeline import situations

    return situations(99, 1, TINY, mixture="good")[0]


def test_every_system_flies_the_same_forest(parts: Components, forest: tuple[int, Any]) -> None:
    seed, sit = forest
    out = {s: fly_system(s, sit, seed, TINY.route, TINY.max_seconds, parts) for s in SYSTEMS}
    for name, r in out.items():
        assert r.system == name and r.seed == seed and r.family == sit.family
        assert r.frames > 0 and r.sim_s <= TINY.max_seconds + 8.0
        assert r.interventions == r.crashes + r.too_close + r.failed_recoveries
    # The deliberative planner never responds; the responding systems do at every alarm.
    assert out["deliberative"].maneuvers == 0 == out["reactive"].maneuvers
    assert out["introspection_hover"].alarms >= 1
    assert {m for m, _ in out["introspection_hover"].responses} == {"hover"}
    assert {m for m, _ in out["learned_response"].responses} == {"rotate_right"}
    assert out["learned_response"].maneuvers == len(out["learned_response"].responses)
    # a system with its own trigger source responds to that detector, not the model's
    for name in ("introspection_hover_trajectory", "learned_response_trajectory"):
        assert out[name].alarms == 0 == out[name].maneuvers, name
    with pytest.raises(InvalidParameterError, match="'trajectory' trigger's detector"):
        fly_system("learned_response_trajectory", sit, seed, 1.0, 1.0,
                   dataclasses.replace(parts, triggers={}))
    again = fly_system("deliberative", sit, seed, TINY.route, TINY.max_seconds, parts)
    assert again.distance == out["deliberative"].distance  # the same forest, bit for bit
    with pytest.raises(InvalidNameError, match="unknown system"):
        fly_system("nope", sit, seed, 1.0, 1.0, parts)
    with pytest.raises(InvalidParameterError, match="detector"):
        fly_system("learned_response", sit, seed, 1.0, 1.0, Components())


def test_reactive_planner_flies_the_nearest_primitive() -> None:
    from sim.forest.config import PlannerConfig
    from sim.forest.planner import PrimitivePlanner

    inner = PrimitivePlanner(PlannerConfig())
    rp = ReactivePlanner(inner)
    rp.command = math.radians(30.0)
    p = rp.plan(np.zeros((0, 3)), np.zeros(3), 0.0, 0.0, 1.5)
    assert abs(inner.prims.turn[p.choice] - rp.command) <= np.diff(inner.prims.turn).max()
    rp.expert, rp.use_expert = True, True
    e = rp.plan(np.zeros((0, 3)), np.zeros(3), 0.0, 0.0, 1.5)
    assert abs(rp.expert_turn) < 0.05 and e.choice == inner.plan(
        np.zeros((0, 3)), np.zeros(3), 0.0, 0.0, 1.5).choice  # free space: straight on


def test_the_reactive_system_flies_its_command_and_the_expert_its_plan(
        forest: tuple[int, Any]) -> None:
    # The wrapper must replace the planner the flight plans with (the navigator's): a
    # heading command of 40 deg flies the nearest primitive, and with the expert on, the
    # flight flies the expert's choice and records its heading change.
    from datagen.forest_frames import make_flight
    from learn.forest.systems import reactive_flight

    seed, sit = forest
    fl = make_flight(sit, seed, 10.0)
    try:
        fl.place(fl.clear_spot(0.0, 0.0), 0.0)
        wrap = reactive_flight(fl)
        assert fl.nav.planner is wrap
        step = np.diff(wrap.prims.turn).max()
        wrap.command = math.radians(40.0)
        for _ in range(3):
            prim, _ = fl.fly_frame(fl.observe())
            assert abs(wrap.prims.turn[prim] - wrap.command) <= step
        wrap.expert, wrap.use_expert = True, True
        prim, _ = fl.fly_frame(fl.observe())
        assert wrap.expert_turn == wrap.prims.turn[prim]
        assert abs(wrap.prims.turn[prim] - wrap.command) > step  # not the command
    finally:
        fl.close()


def test_dagger_collects_expert_labels_and_refits(forest: tuple[int, Any]) -> None:
    from bench.paper2.pipeline import reactive_config

    res = dagger_reactive([forest], seconds=0.5, iterations=2, cfg=reactive_config(TINY))
    assert res.sizes == [8, 16] and len(res.turn) == 16
    assert np.abs(res.turn).max() <= math.pi / 2 + 1e-9
    assert res.frames.images.shape == (16, 60, 80, 3)
    assert [h["beta"] for h in res.history] == [1.0, 0.5]


def test_distance_per_intervention_is_censored_aware() -> None:
    rng = np.random.default_rng(0)
    r = distance_per_intervention([100.0, 50.0, 30.0], [1, 0, 2], rng, reps=500)
    assert r["mean"] == pytest.approx(60.0) and r["interventions"] == 3
    assert r["lo"] <= 60.0 <= r["hi"] and not r["lower_bound"]
    none = distance_per_intervention([10.0, 20.0], [0, 0], rng, reps=100)
    assert none["lower_bound"] and none["mean"] == 30.0 and math.isinf(none["hi"])
    with pytest.raises(InvalidParameterError):
        distance_per_intervention([1.0], [1, 2], rng)


def test_chunks_interleave_training_and_held_out() -> None:
    full = SCALES["full"]
    order = D.chunk_order(full)
    assert len(order) == full.train_chunks + full.test_chunks
    assert order[0] == ("failures_test", FAIL_TEST_SEED0)
    first = [r for r, _ in order[:6]]
    assert first.count("failures_test") == 2 and first.count("failures_train") == 4
    assert len({s for _, s in order}) == len(order)
    specs = D.frames_specs(full)
    a, b = (D.file_for(Path("/d"), s) for s in specs.values())
    assert a != b and "s1601" in a.name and "s1602" in b.name
    with pytest.raises(InvalidNameError, match="unknown scale"):
        get_scale("huge")
    med = SCALES["medium"]  # full's data: its files are full's first chunks
    assert D.frames_specs(med) == specs
    assert D.chunk_order(med) == [c for c in order if c in D.chunk_order(med)]
    assert len(D.chunk_order(med)) * med.chunk >= 1050


def test_stands_situations_name_their_own_datasets_and_flights() -> None:
    from bench.paper2.pipeline import resolved_sim

    full = SCALES["full"]
    stands = dataclasses.replace(full, situations="stands")
    assert full.overrides("frames") == ()  # the default's job keys are unchanged
    frames, frames_s = D.frames_specs(full), D.frames_specs(stands)
    for role in frames:
        assert frames_s[role].config.frames.situations == "stands"
        assert frames[role].config.frames.situations == "flight"
        assert D.file_for(Path("/d"), frames[role]) != D.file_for(Path("/d"), frames_s[role])
    assert resolved_sim(full) != resolved_sim(stands)
    assert '"situations": "stands"' in resolved_sim(stands)
    assert "situations stands" in stands.describe()



def test_a_damaged_or_foreign_file_under_a_jobs_name_is_refused_and_kept(
        tmp_path: Path) -> None:
    import h5py

    from datagen.errors import DatasetError
    from datagen.forest_jobs import json_key
    from datagen.layout import ATTR_JOB_KEY

    spec = D.frames_specs(TINY)["frames_train"]
    path = D.file_for(tmp_path, spec)
    with h5py.File(path, "w") as f:
        f.attrs[ATTR_JOB_KEY] = json_key(spec)
        f["x"] = np.arange(4096.0)
    done = D.ensure("frames_train", spec, tmp_path, 1, False, generate=False)
    assert done is not None and done.reused and done.path == path
    size = path.stat().st_size
    with open(path, "r+b") as f:  # a copy cut short
        f.truncate(size // 2)
    with pytest.raises(DatasetError, match="not a readable HDF5 file.*move or delete it"):
        D.ensure("frames_train", spec, tmp_path, 1, False)
    assert path.stat().st_size == size // 2  # left as it was
    with h5py.File(path, "w") as f:
        f.attrs[ATTR_JOB_KEY] = json_key(D.frames_specs(TINY)["frames_test"])
    with pytest.raises(DatasetError, match="another job's data"):
        D.ensure("frames_train", spec, tmp_path, 1, False, generate=False)
    assert path.is_file()


def test_a_half_written_flight_is_refused_before_any_flight(tmp_path: Path) -> None:
    """The caches are written whole (no ``.tmp`` left), and one damaged by other means
    stops the run in one line naming it, before anything flies."""
    from bench.paper2.pipeline import flight_tag, flights_step, situations
    from datagen.errors import DatasetError

    D.write_json(tmp_path / "a.json", {"x": 1.5})
    assert D.read_json(tmp_path / "a.json") == {"x": 1.5}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    model, policy, reactive = (tmp_path / n for n in ("m.pt", "p.pkl", "r.pt"))
    for p in (model, policy, reactive):
        p.write_bytes(p.name.encode())
    seed = situations(1702, 1, TINY)[0][0]
    system = TINY.systems[0]
    flight = (tmp_path / "flights" /
              f"{system}_{seed}_{flight_tag(system, TINY, model, policy, reactive)}.json")
    flight.parent.mkdir()
    flight.write_text('{"system": "reactive", "dist')  # a run killed mid-write, before
    with pytest.raises(DatasetError, match=f"{flight.name} is damaged.*move or delete it"):
        flights_step(TINY, tmp_path, model, policy, reactive, Compute(), False)
    assert flight.read_text() == '{"system": "reactive", "dist'  # left as it was


def test_a_damaged_reactive_controller_is_refused_in_one_line(tmp_path: Path) -> None:
    import torch

    from bench.paper2.pipeline import (
        load_reactive,
        reactive_config,
        reactive_path,
        reactive_step,
    )
    from datagen.errors import DatasetError
    from learn.forest.reactive import ReactiveNet

    net = ReactiveNet(reactive_config(TINY))
    good = tmp_path / "good.pt"
    torch.save({"state_dict": net.state_dict(), "info": {"x": 1}}, good)
    back = load_reactive(TINY, good)
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(),
                                                  back.state_dict().values()))
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[:2000])  # a copy cut short
    with pytest.raises(DatasetError, match="cut.pt is not a readable reactive controller"):
        load_reactive(TINY, cut)
    # where reactive_step looks for it: refused before DAgger flies anything
    cached = reactive_path(TINY, tmp_path)
    cached.write_bytes(b"not a checkpoint")
    with pytest.raises(DatasetError, match="move or delete it and rerun"):
        reactive_step(TINY, tmp_path)
    assert cached.read_bytes() == b"not a checkpoint"


def test_a_damaged_trajectory_label_file_is_refused_in_one_line(tmp_path: Path) -> None:
    from bench.paper2.pipeline import _load_labels
    from datagen.errors import DatasetError

    good = tmp_path / "7.npy"
    np.save(good, np.arange(100, dtype=np.float32))
    assert np.array_equal(_load_labels(good), np.arange(100))
    cut = tmp_path / "8.npy"
    cut.write_bytes(good.read_bytes()[:300])
    with pytest.raises(DatasetError, match="8.npy is not a readable label file.*flies that"):
        _load_labels(cut)


def test_no_generate_without_both_kinds_of_chunk_stops_before_the_re_flights(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--no-generate on a collection with only a training chunk: refused right after the
    model is known, before the trajectory step (which would re-fly every recorded flight)."""
    import h5py

    from bench.paper2 import pipeline
    from datagen.errors import DatasetError
    from datagen.forest_jobs import json_key
    from datagen.layout import ATTR_JOB_KEY
    from learn.forest.introspection import (
        IntrospectionConfig,
        IntrospectionNet,
        Introspector,
        LinearScore,
    )

    cfg = IntrospectionConfig(channels=TINY.intro_channels, fc6=TINY.intro_fc6,
                              feat=TINY.intro_feat)
    score = LinearScore(np.zeros(cfg.feat), 0.0, 1.0, 0.0)
    model = Introspector(IntrospectionNet(cfg), {"depth": score}, "depth", {}).save(
        tmp_path / "intro.pt")
    role, seed = next(c for c in D.chunk_order(TINY) if c[0] == "failures_train")
    spec = D.failure_spec(TINY, seed, model)
    with h5py.File(D.file_for(tmp_path, spec), "w") as f:  # one complete training chunk
        f.attrs[ATTR_JOB_KEY] = json_key(spec)
    monkeypatch.setattr(pipeline, "introspection_step", lambda *a: ({}, model, {}))

    def re_fly(*a: Any) -> None:
        raise AssertionError("the trajectory step ran")

    monkeypatch.setattr(pipeline, "trajectory_step", re_fly)
    with pytest.raises(DatasetError, match="1 training and 0 held-out failure files"):
        pipeline.run(TINY, tmp_path / "out", data_dir=tmp_path, progress=False,
                     generate=False)
    # the chunk recorded no source: --refuse-stale stops there, before anything is made
    with pytest.raises(DatasetError, match="1 of 1 failure chunks were made by other source"):
        pipeline.run(TINY, tmp_path / "out", data_dir=tmp_path, progress=False,
                     generate=False, refuse_stale=True)
    # nor does a reactive controller that recorded none: refused before the introspection
    import torch

    torch.save({"state_dict": {}, "info": {}}, pipeline.reactive_path(TINY, tmp_path))
    monkeypatch.setattr(pipeline, "introspection_step", re_fly)
    with pytest.raises(DatasetError, match="1 of 1 reactive controllers were made by other "
                       "source.*train it again with --refly-stale"):
        pipeline.run(TINY, tmp_path / "out", data_dir=tmp_path, progress=False,
                     generate=False, refuse_stale=True)

def _synthetic_doc(tmp_path: Path) -> dict[str, Any]:
    """A results document from the real analysis code on synthetic failures and flights."""
    from bench.paper2.pipeline import fig8_summary
    from learn.forest.data import FailureSet
    from learn.forest.response_eval import compare
    from tests.test_learn_forest import synthetic_failures

    rng = np.random.default_rng(3)
    train, frames, _ = synthetic_failures(120, rng, frames_per=2)
    test, _, _ = synthetic_failures(80, rng, frames_per=1)
    test = FailureSet(test.x, test.recovered, test.group + 1000, test.condition, test.executed)
    f7, _ = compare(train, frames, test, seed=0, bandit_reps=2, grid=(0.1,))
    f7["counts"] = {"train": {"samples": 130, "failures": 120, "maneuver_frames": 960,
                              "kept_frames": 96},
                    "test": {"samples": 85, "failures": 80, "maneuver_frames": 640,
                             "kept_frames": 64}}
    f7["random_regret_per_step"] = 0.3
    f7["forests"] = {"train": [0], "test": [1000]}
    flights = []
    for i, s in enumerate((11, 12, 13)):
        for k, name in enumerate(FIG8):
            flights.append({
                "system": name, "seed": s, "family": "good", "distance": 20.0 * (k + 1) + i,
                "progress": 20.0, "interventions": 3 - k if k < 3 else i % 2,
                "crashes": 3 - k if k < 3 else i % 2, "too_close": 0, "failed_recoveries": 0,
                "alarms": 2 * (k >= 2), "maneuvers": 2 * (k >= 2), "recovered": k >= 3,
                "sim_s": 20.0, "frames": 320, "failed_frames": 30, "completed": True,
                "wall_s": 1.0, "responses": []})
    intro_eval = {"depth": {
        "overall": {"n": 100, "n_positive": 40, "precision": 0.8, "recall": 0.7,
                    "roc_auc": 0.9, "pr_auc": 0.85, "threshold": 0.4},
        "per_condition": {"good": {"n": 100, "failure_rate": 0.4, "precision": 0.8,
                                   "recall": 0.7, "roc_auc": 0.9}},
        "lead": {"onsets": 5, "detected": 4, "before_onset": 2, "median_frames": 1.0,
                 "median_s": 1 / 16, "leads": [1, 2, 0, -1, -17]}}}
    return {
        "header": {"scale": "tiny", "describe": TINY.describe(),
                   "scale_config": dataclasses.asdict(TINY), "command": "test",
                   "commit": "x", "started_utc": "now", "data_dir": str(tmp_path),
                   "workers": 1, "nice": 0, "load_average_start": [1, 1, 1], "cpu_count": 2,
                   "files": [], "wall_s": 60.0, "cpu_s": 60.0, "steps_s": {"all": 60.0},
                   "load_average_end": [1, 1, 1]},
        "introspection": {"fit": {"train_frames": 80, "train_forests": 2,
                                  "calibration_frames": 20, "calibration_forests": 1},
                          "eval": intro_eval, "model_sha256": "abc"},
        "fig7": f7, "dagger": {"history": [{"iteration": 0, "beta": 1.0, "frames": 8,
                                            "interventions": 0, "distance": 3.0}],
                               "seconds": 5.0, "forests": [7]},
        "flights": flights, "fig8": fig8_summary(flights, TINY), "disjoint": {"x": 0},
    }


def test_the_reports_generate_commands_parse_and_name_the_pipelines_overrides() -> None:
    """The report's dataset commands run as printed: one --set per override (two values
    after one --set were refused as 'unrecognized arguments'), the pipeline's own."""
    import argparse
    import re

    from bench.commands import generate
    from bench.paper2 import report

    med = SCALES["medium"]
    doc = {"header": {"command": "x", "scale_config": dataclasses.asdict(med)}}
    parser = argparse.ArgumentParser()
    generate.add_arguments(parser)

    def parsed(text: str) -> list[argparse.Namespace]:  # the printed commands, as run
        cmds = re.findall(r"`f2f generate ([^`]*)`", text)
        assert len(cmds) == 2
        return [parser.parse_args(c.replace("MODEL", "m.pt").replace("--seed S", "--seed 1610")
                                  .split()) for c in cmds]

    frames, fails = parsed("\n".join(report.commands(doc)))
    # the overrides bench/paper2/data.py gives its jobs
    assert frames.overrides == [*med.sim, f"frames.seconds={med.frames_seconds}"]
    assert fails.overrides == [*med.sim, f"failures.max_seconds={med.fail_max_seconds}"]
    assert frames.seed == 1601 and frames.n == med.frames_train and fails.n == med.chunk
    # on stands the datasets are other jobs: the commands say so (they had printed the
    # default's, which make other files than the report's)
    st = dataclasses.replace(med, situations="stands")
    text = "\n".join(report.commands(
        {"header": {"command": "x", "scale_config": dataclasses.asdict(st)}}))
    frames, fails = parsed(text)
    assert frames.overrides == list(st.frames_overrides())
    assert fails.overrides == list(st.failures_overrides())
    assert "frames.situations=stands" in frames.overrides
    assert "failures.situations=stands" in fails.overrides
    assert "low light and low texture in stands" in text
    assert Scale.from_dict(dataclasses.asdict(st)) == st

def test_report_and_figures_from_the_analysis(tmp_path: Path) -> None:
    from bench.paper2 import figures, report

    doc = _synthetic_doc(tmp_path)
    s8 = doc["fig8"]["systems"]
    assert s8["reactive"]["mean"] == pytest.approx((20 + 21 + 22) / 9)
    assert s8["learned_response"]["interventions"] == 1
    assert "learned_response/reactive" in doc["fig8"]["paired"]
    assert doc["fig8"]["flight_recovery"]["learned_response"]["mean"] == pytest.approx(0.5)
    figures.all_figures(doc, tmp_path)
    for name in figures.FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000
    text = report.render(doc)
    for heading in ("Introspection on held-out forests", "Fig. 7(a)", "Fig. 7(b)", "Fig. 8",
                    "Contextual bandits", "DAgger", "The issue's checks", "Commands and seeds"):
        assert heading in text, heading
    assert "learned-random" in text and "69.0 %" in text  # the paper's hand-flown rate
    assert ">= 1,000 counterfactual failures on disjoint training / held-out forests: does " \
           "not hold (200" in text
    assert "trajectory label: not measured in this run" in text
    # with the trajectory label measured: its rows, and the check reads the fc7 SVM's
    traj = {"depth": doc["introspection"]["eval"]["depth"]}
    svm = {**traj["depth"], "overall": {**traj["depth"]["overall"], "roc_auc": 0.7}}
    doc["introspection"]["trajectory"] = {"trigger": {**traj["depth"], "failure_rate": 0.05},
                                          "svm": svm, "train_failure_rate": 0.04,
                                          "flown_again": {"flights": 3}}
    text = report.render(doc)
    assert "| trajectory (failure score) |" in text and "| trajectory (fc7 SVM) |" in text
    assert "fires on 5.0 % of held-out and 4.0 % of training frames" in text
    assert "for the trajectory label: does not hold (row 'trajectory (fc7 SVM)': ROC-AUC " \
           "0.700" in text
    joint = {**traj["depth"], "overall": {**traj["depth"]["overall"], "roc_auc": 0.86}}
    doc["introspection"]["trajectory"]["joint"] = {"eval": {"depth": traj["depth"],
                                                            "trajectory": joint}}
    text = report.render(doc)
    assert "| trajectory (net trained on both labels) |" in text
    assert "for the trajectory label: holds (row 'trajectory (net trained on both labels)': " \
           "ROC-AUC 0.860" in text
    # the declared smoothed row, when measured, is the one the check reads
    sm = {**traj["depth"], "overall": {**traj["depth"]["overall"], "roc_auc": 0.8},
          "window": 16, "selection": {"1": 0.7, "16": 0.75}}
    doc["introspection"]["trajectory"]["smoothed"] = sm
    text = report.render(doc)
    assert "| trajectory (fc7 SVM, causal mean of 16 frames) |" in text
    assert "for the trajectory label: does not hold (row 'trajectory (fc7 SVM, causal mean of " \
           "16 frames)': ROC-AUC 0.800" in text
    assert "calibration ROC-AUC per window: 1: 0.700, 16: 0.750" in text
    assert "all four systems on the same held-out forests with CIs: holds" in text



def test_results_json_is_strict_json_and_renders_again(tmp_path: Path) -> None:
    """A condition without labelled frames (NaN failure rate), no detected onset (NaN median
    lead) and a Fig. 8 interval open upwards (inf) are written as null, which strict parsers
    read; the report and the figures render again from that file (``render``)."""
    import json

    from bench.paper2 import pipeline, report

    doc = _synthetic_doc(tmp_path)
    ev = doc["introspection"]["eval"]["depth"]
    ev["per_condition"]["dark"] = {"n": 0, "failure_rate": math.nan, "precision": 0.0,
                                   "recall": 0.0, "roc_auc": math.nan}
    ev["lead"].update(median_frames=math.nan, median_s=math.nan)
    assert math.isinf(doc["fig8"]["systems"]["learned_response"]["hi"])
    first = report.render(doc)
    D.write_json(tmp_path / "results.json", doc, indent=1, default=float)

    def refuse(name: str) -> Any:
        raise ValueError(f"not JSON: {name}")

    saved = json.loads((tmp_path / "results.json").read_text(), parse_constant=refuse)
    assert saved["introspection"]["eval"]["depth"]["per_condition"]["dark"][
        "failure_rate"] is None
    assert saved["fig8"]["systems"]["learned_response"]["hi"] is None
    again = pipeline.render(tmp_path)
    assert again["introspection"]["eval"]["depth"]["lead"]["median_frames"] is None
    text = (tmp_path / "report.md").read_text()
    assert text == first  # the same report from the document and from its file
    assert "| depth | dark | 0 | - % |" in text and "| - (-) |" in text
    assert (tmp_path / "fig8.png").stat().st_size > 10_000

def test_trigger_systems_add_rows_and_leave_the_four_untouched(tmp_path: Path) -> None:
    from bench.paper2 import figures, report
    from bench.paper2.pipeline import fig8_summary
    from learn.forest.systems import TRIGGERED

    doc = _synthetic_doc(tmp_path)
    extra = [{**r, "system": f"{r['system']}_trajectory", "distance": r["distance"] + 5.0,
              "alarms": 1, "interventions": 1, "crashes": 1}
             for r in doc["flights"] if r["system"] in ("introspection_hover", "learned_response")]
    both = fig8_summary(doc["flights"] + extra, TINY)
    # the four systems' numbers and their pairs are the same draws as without the new ones
    for name, r in doc["fig8"]["systems"].items():
        assert both["systems"][name] == r, name
    for k, v in doc["fig8"]["paired"].items():
        assert both["paired"][k] == v, k
    assert sorted(k for k in both["paired"] if k not in doc["fig8"]["paired"]) == [
        "introspection_hover_trajectory/deliberative",
        "introspection_hover_trajectory/introspection_hover",
        "learned_response_trajectory/deliberative",
        "learned_response_trajectory/learned_response"]
    lr = both["systems"]["learned_response_trajectory"]
    assert lr["alarms_per_km"] == pytest.approx(1000 * 3 / lr["distance"])
    doc["flights"] += extra
    doc["fig8"] = both
    doc["introspection"]["fit"]["thresholds"] = {"depth": 0.2}
    doc["introspection"]["trajectory"] = {
        "svm": {"score": {"threshold": 0.366}}, "trigger_file": "/d/trajectory_trigger_x.json"}
    text = report.fig8(doc)
    joined = "\n".join(text)
    for name in TRIGGERED:
        assert f"| {report.LABELS[name]} | 3 |" in joined
    assert "threshold 0.366 the best F1 on the calibration forests" in joined
    assert "threshold depth 0.200" in joined and "`trajectory_trigger_x.json`" in joined
    assert "| learned response, trajectory-label trigger / deliberative [14] |" in joined
    figures.all_figures(doc, tmp_path)
    assert (tmp_path / "fig8.png").stat().st_size > 10_000


def test_a_flight_is_named_by_the_models_its_system_flies_with(tmp_path: Path) -> None:
    from bench.paper2.pipeline import flight_tag

    scale = get_scale("small")
    files = {n: tmp_path / f"{n}.bin" for n in ("model", "policy", "reactive", "policy2")}
    for i, f in enumerate(files.values()):
        f.write_bytes(bytes([i]) * 8)

    def tags(policy: str, model: str = "model") -> dict[str, str]:
        return {s: flight_tag(s, scale, files[model], files[policy], files["reactive"])
                for s in ("reactive", "deliberative", "introspection_hover",
                          "learned_response", "random_response")}

    a, b = tags("policy"), tags("policy2")
    # a new policy re-flies the learned response, nothing else
    assert [s for s in a if a[s] != b[s]] == ["learned_response"]
    # a new introspection model re-flies every responding system
    c = tags("policy", model="policy2")
    assert sorted(s for s in a if a[s] != c[s]) == ["introspection_hover", "learned_response",
                                                   "random_response"]
    assert len(set(a.values())) == 4  # hover and random share the model only
    assert flight_tag("deliberative", get_scale("medium"), files["model"], files["policy"],
                      files["reactive"]) != a["deliberative"]  # the scale is in every tag


def test_a_changed_simulator_default_renames_flights_and_the_reactive_controller(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The deliberative planner flies no model and the reactive controller's key held only
    the scale's --set overrides, so a changed simulator default (the 48 m forest) reused
    flights flown under the old one; the resolved configuration is in both names now."""
    from bench.paper2 import pipeline

    scale = get_scale("small")
    files = [tmp_path / f"{n}.bin" for n in ("model", "policy", "reactive")]
    for i, f in enumerate(files):
        f.write_bytes(bytes([i]) * 8)
    before = ({s: pipeline.flight_tag(s, scale, *files)
               for s in ("deliberative", "reactive", "learned_response")},
              pipeline.reactive_path(scale, tmp_path))
    assert before == ({s: pipeline.flight_tag(s, scale, *files) for s in before[0]},
                      pipeline.reactive_path(scale, tmp_path))  # deterministic
    base = pipeline.base_config(scale)
    old = dataclasses.replace(base, forest=dataclasses.replace(base.forest, width=24.0))
    monkeypatch.setattr(pipeline, "base_config", lambda sc: old)
    after = ({s: pipeline.flight_tag(s, scale, *files) for s in before[0]},
             pipeline.reactive_path(scale, tmp_path))
    assert all(after[0][s] != before[0][s] for s in before[0])
    assert after[1] != before[1]


def test_fig8_failed_frame_rate_is_not_measured_without_the_label() -> None:
    """With the depth-quality label off (a scale's --set) the flights' failed-frame rate is
    None, not the 0 that every unlabelled frame would add up to."""
    from bench.paper2.pipeline import fig8_summary

    row = {"system": "deliberative", "seed": 11, "family": "good", "distance": 20.0,
           "progress": 20.0, "interventions": 1, "crashes": 1, "too_close": 0,
           "failed_recoveries": 0, "alarms": 0, "maneuvers": 0, "recovered": 0,
           "sim_s": 20.0, "frames": 320, "failed_frames": 30, "completed": True,
           "wall_s": 1.0, "responses": []}
    on = fig8_summary([row], TINY)["systems"]["deliberative"]
    assert on["failed_frame_rate"] == 30 / 320
    off = dataclasses.replace(TINY, sim=(*TINY.sim, "sim.failure.depth_label=false"))
    assert fig8_summary([row], off)["systems"]["deliberative"]["failed_frame_rate"] is None


def test_a_trigger_file_re_flies_only_the_systems_it_triggers(tmp_path: Path) -> None:
    from bench.paper2.pipeline import flight_tag, load_trigger, trajectory_trigger
    from datagen.errors import DatasetError
    from learn.forest.introspection import LinearScore
    from learn.forest.systems import TRIGGERED

    medium = get_scale("medium")
    assert set(medium.trigger_systems) == set(TRIGGERED) and medium.systems == FIG8
    files = {n: tmp_path / f"{n}.bin" for n in ("model", "policy", "reactive", "policy2")}
    for i, f in enumerate(files.values()):
        f.write_bytes(bytes([i]) * 8)
    score = LinearScore(np.ones(4), 0.5, 1.0, 0.0, 0.3)
    t1 = trajectory_trigger(score.to_dict(), "key", tmp_path)
    t2 = trajectory_trigger({**score.to_dict(), "threshold": 0.4}, "key2", tmp_path)
    assert load_trigger(t1).threshold == 0.3 and load_trigger(t2).threshold == 0.4
    assert trajectory_trigger({}, "key", tmp_path) == t1 and load_trigger(t1).threshold == 0.3

    def tags(trigger: Path, policy: str = "policy",
             scale: Any = medium) -> dict[str, str]:
        return {s: flight_tag(s, scale, files["model"], files[policy], files["reactive"],
                              trigger if s in TRIGGERED else None)
                for s in (*FIG8, *TRIGGERED)}

    a = tags(t1)
    # a new trigger re-flies the two systems it triggers and nothing else
    assert sorted(s for s, t in tags(t2).items() if t != a[s]) == sorted(TRIGGERED)
    # a new policy re-flies both learned responses
    assert sorted(s for s, t in tags(t1, "policy2").items() if t != a[s]) == [
        "learned_response", "learned_response_trajectory"]
    # which systems a scale flies beside its own is not in any tag: the medium flights
    # flown before the trigger systems existed keep their names
    assert tags(t1, scale=dataclasses.replace(medium, trigger_systems=())) == a
    assert len(set(a.values())) == len(a)  # the trigger source tells the flights apart
    with pytest.raises(InvalidParameterError, match="needs its 'trajectory' trigger file"):
        flight_tag("learned_response_trajectory", medium, files["model"], files["policy"],
                   files["reactive"])
    t1.write_text('{"label": "trajectory"}')
    with pytest.raises(DatasetError, match="not a trigger file"):
        load_trigger(t1)


def test_flights_flown_under_an_older_simulator_are_counted_and_re_flown_on_request(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A cached Fig. 8 flight is reused by its models' tag whatever source flew it; each
    flight flown records its source fingerprint, the report counts the cached ones flown by
    other or unrecorded source, and --refly-stale flies those (and only those) again, the
    old files kept under flights/stale/. A synthetic cache: no flight is flown
    (``pool_map`` stands in)."""
    from bench.paper2 import pipeline as P
    from bench.paper2 import report
    from bench.paper2.scales import FIG8_SEED
    from datagen.errors import DatasetError

    fp = P.fingerprint("flight")
    assert len(fp) == 16 and P.fingerprint("flight") is fp  # once per process
    model, policy, reactive = (tmp_path / n for n in ("m.pt", "p.pkl", "r.pt"))
    for p in (model, policy, reactive):
        p.write_bytes(p.name.encode())
    seeds = [s for s, _ in P.situations(FIG8_SEED, TINY.fig8_forests, TINY)]
    (tmp_path / "flights").mkdir()
    # this checkout's, another's, the older simulator-only field, none recorded (old caches)
    marks: list[dict[str, Any]] = [{"source_fingerprint": fp}, {"source_fingerprint": "0" * 16},
                                   {"sim_fingerprint": fp}, {}]
    stale, names = set(), {}
    for i, system in enumerate(TINY.systems):
        tag = P.flight_tag(system, TINY, model, policy, reactive)
        for j, s in enumerate(seeds):
            mark = marks[(i + j) % len(marks)]
            rec: dict[str, Any] = {"system": system, "seed": s, "distance": 1.0, **mark}
            if mark.get("source_fingerprint") != fp:
                stale.add((system, s))
                names[(system, s)] = (f"{system}_{s}_{tag}", rec)
            D.write_json(tmp_path / "flights" / f"{system}_{s}_{tag}.json", rec)
    flown: list[tuple[str, int]] = []

    def fly(fn: Any, jobs: list[Any], *args: Any) -> list[dict[str, Any]]:
        flown.extend((j[1], j[3]) for j in jobs)
        return [{"system": j[1], "seed": j[3], "distance": 2.0, "source_fingerprint": fp}
                for j in jobs]

    monkeypatch.setattr(P, "pool_map", fly)
    reused = P.flights_step(TINY, tmp_path, model, policy, reactive, Compute(), False)
    assert flown == [] and len(reused) == len(TINY.systems) * len(seeds)
    sim = P.simulator_summary(reused)
    n_unknown = sum(not {"source_fingerprint", "sim_fingerprint"} & r.keys() for r in reused)
    assert 0 < n_unknown < len(stale)
    assert sim == {"fingerprint": fp, "flights": len(reused), "older": len(stale) - n_unknown,
                   "unknown": n_unknown}
    with pytest.raises(DatasetError, match=f"{len(stale)} of {len(reused)} reused Fig. 8 "
                       "flights were made by other source.*--refuse-stale"):
        P.flights_step(TINY, tmp_path, model, policy, reactive, Compute(), False, refuse_stale=True)
    assert flown == []
    doc = {"header": {"command": "f2f bench paper2 --scale small --no-generate"},
           "fig8": {"simulator": sim}}
    note = "\n".join(report.simulator_note(doc))
    assert f"Flown under an older simulator: {len(stale)} of {len(reused)} flights" in note
    assert "`f2f bench paper2 --scale small --no-generate --refly-stale`" in note
    assert report.simulator_note({"fig8": {}}) == []  # a results.json from before
    again = P.flights_step(TINY, tmp_path, model, policy, reactive, Compute(), False,
                           refly_stale=True)
    assert set(flown) == stale and len(flown) == len(stale)
    assert P.simulator_summary(again)["older"] == P.simulator_summary(again)["unknown"] == 0
    # no flight lost: each stale one is kept under flights/stale/, named by its source
    kept = sorted((tmp_path / "flights" / "stale").iterdir())
    assert len(kept) == len(stale)
    for name, rec in names.values():
        src = P.flight_source(rec)
        tag = "unknown" if src is None else src.replace(":", "-")
        assert D.read_json(tmp_path / "flights" / "stale" / f"{name}.{tag}.json") == rec
    doc["fig8"]["simulator"] = P.simulator_summary(again)
    assert "Every one of the" in "\n".join(report.simulator_note(doc))
    assert report.simulator_note(doc, short=True) == []

    # a flight flown records the fingerprint in its cached file
    import learn.forest.systems as systems

    class Flight:
        def as_dict(self) -> dict[str, Any]:
            return {"system": "deliberative", "distance": 3.0}

    monkeypatch.setattr(systems, "fly_system", lambda *a: Flight())
    monkeypatch.setattr(P, "_parts", lambda *a: None)
    out = tmp_path / "one.json"
    job = (TINY, "deliberative", 0, seeds[0], (None, None, None, None), str(out))
    P._save_flight(job, P._fly_one(job))
    assert D.read_json(out) == {"system": "deliberative", "distance": 3.0,
                                "source_fingerprint": fp}


def test_stale_datasets_and_label_files_are_counted_and_refused_on_request(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Datasets record their source as a file attribute, trajectory labels in a sidecar
    JSON written before the label file; a cache made by other source, or one that recorded
    none, counts as stale: reused with a warning, refused with --refuse-stale (a one-line
    error naming it). Synthetic files: nothing is flown."""
    import h5py

    from bench.paper2 import pipeline as P
    from datagen.errors import DatasetError
    from datagen.layout import ATTR_SOURCE

    fp = P.fingerprint("failures")
    made = {"now.h5": fp, "other.h5": "f" * 16, "before.h5": None}
    for name, mark in made.items():
        with h5py.File(tmp_path / name, "w") as f:
            if mark is not None:
                f.attrs[ATTR_SOURCE] = mark
    items = [(n, D.h5_source(tmp_path / n)) for n in made]
    assert items == list(made.items())
    c = P.check_sources("failures", items, False, "failure chunks")
    assert c == {"fingerprint": fp, "n": 3, "current": 1, "older": 1, "unknown": 1,
                 "stale": ["before.h5", "other.h5"]}
    with pytest.raises(DatasetError, match=r"^2 of 3 failure chunks were made by other source"
                       r".*before.h5, other.h5; rerun without --refuse-stale"):
        P.check_sources("failures", items, True, "failure chunks")
    assert P.check_sources("failures", items[:1], True, "failure chunks")["current"] == 1

    # a trajectory label flown now: its sidecar names this checkout's source
    import datagen.forest_frames as forest_frames

    monkeypatch.setattr(forest_frames, "trajectory_labels",
                        lambda seed, fc, sim, images: np.full(len(images), float(seed)))
    spec = D.frames_specs(TINY)["frames_test"]
    out = tmp_path / "traj" / "11.npy"
    out.parent.mkdir()
    job = (np.zeros((3, 4, 4, 3), np.uint8), 11, spec, str(out))
    P._save_labels(job, P._traj_one(job))
    assert np.array_equal(np.load(out), [11.0, 11.0, 11.0])
    assert P.sidecar_source(out) == P.fingerprint("trajectory")
    # the trajectory labels of recorded flights generated now go where trajectory_step
    # reads them: the folder of the file's ident (its key and this checkout's source)
    f = D.DataFile("frames_test", spec.preset, spec.seed, spec.n, D.file_for(tmp_path, spec),
                   D.key_hash(spec), False, 0.0, spec.source_fingerprint())
    assert P.trajectory_dir(tmp_path, spec) == tmp_path / f"trajectory_{f.ident}"
    np.save(tmp_path / "traj" / "12.npy", np.zeros(3))  # cached before sidecars existed
    labels = [(p.name, P.sidecar_source(p)) for p in sorted((tmp_path / "traj").glob("*.npy"))]
    assert P.source_count("trajectory", labels)["stale"] == ["12.npy"]


def test_a_stale_reactive_controller_is_kept_aside_and_trained_again_on_request(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    import learn.forest.systems as systems
    from bench.paper2 import pipeline as P
    from learn.forest.reactive import ReactiveNet

    net = ReactiveNet(P.reactive_config(TINY))
    path = P.reactive_path(TINY, tmp_path)
    torch.save({"state_dict": net.state_dict(), "info": {"history": "old"}}, path)
    old = path.read_bytes()

    class Res:
        history, sizes = ["new"], [1]

        def __init__(self) -> None:
            self.net = net

    trained: list[int] = []
    monkeypatch.setattr(systems, "dagger_reactive",
                        lambda *a: trained.append(1) or Res())  # type: ignore[func-returns-value]
    assert P.reactive_step(TINY, tmp_path) == (path, {"history": "old"})  # reused as it is
    assert trained == []
    again, info = P.reactive_step(TINY, tmp_path, refly_stale=True)
    assert again == path and trained == [1] and info["history"] == ["new"]
    assert info["source_fingerprint"] == P.fingerprint("reactive")
    kept = tmp_path / "stale" / f"{path.stem}.unknown.pt"
    assert kept.read_bytes() == old  # the old controller is not lost
    assert P.reactive_step(TINY, tmp_path, refly_stale=True)[1] == info  # now current
    assert trained == [1]


def test_the_flight_parts_load_the_introspection_model_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Both detectors of a worker (the model's own trigger and the trajectory-label trigger)
    share one loaded model."""
    import pickle

    from bench.paper2 import pipeline as P
    from learn.forest import introspection as I

    cfg = I.IntrospectionConfig(channels=TINY.intro_channels, fc6=TINY.intro_fc6,
                                feat=TINY.intro_feat)
    w = np.random.default_rng(1).normal(size=(2, 2 * cfg.feat))  # scores that vary by frame
    model = I.Introspector(I.IntrospectionNet(cfg), {"depth": I.LinearScore(
        w[0], 0.0, 1.0, 0.0)}, "depth", {}).save(tmp_path / "m.pt")
    trig = P.trajectory_trigger(I.LinearScore(w[1], 0.0, 1.0, 0.0, 0.4).to_dict(), "k",
                                tmp_path)
    (tmp_path / "p.pkl").write_bytes(pickle.dumps({"policy": 1}))
    loads: list[str] = []
    real = I.Introspector.load

    def counted(path: Any) -> Any:
        loads.append(str(path))
        return real(path)

    monkeypatch.setattr(I.Introspector, "load", staticmethod(counted))
    monkeypatch.setattr(P, "load_reactive", lambda *a: None)
    monkeypatch.setattr(P, "_PARTS", {})
    parts = P._parts(TINY, str(model), str(tmp_path / "p.pkl"), "r.pt", str(trig))
    assert loads == [str(model)]
    assert parts.detector.intro is parts.triggers["trajectory"].intro
    assert parts.triggers["trajectory"].score.threshold == 0.4
    assert P._parts(TINY, str(model), str(tmp_path / "p.pkl"), "r.pt", str(trig)) is parts
    assert loads == [str(model)]
    # flights that take turns with the two detectors score every frame as with two models
    # (each flight resets its detector first)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (24, 60, 80, 3), dtype=np.uint8)
    two = (real(model), real(model))

    def scores(dets: tuple[Any, Any]) -> list[float]:
        out = []
        for det, seg in ((dets[0], frames[:8]), (dets[1], frames[8:16]), (dets[0], frames[16:]),
                         (dets[1], frames[:8])):
            det.reset()
            out += [float(det.push(f)) for f in seg]
        return out

    separate = (I.IntrospectionDetector(two[0]),
                I.LabelDetector(two[1], parts.triggers["trajectory"].score, "trajectory"))
    shared = scores((parts.detector, parts.triggers["trajectory"]))
    assert shared == scores(separate) and len(set(shared)) > len(shared) // 2


def test_the_report_names_stale_caches_of_every_kind() -> None:
    from bench.paper2 import pipeline as P
    from bench.paper2 import report

    def count(kind: str, n: int, older: int = 0, unknown: int = 0) -> dict[str, Any]:
        names = [(f"{kind}{i}", None if i < unknown else "0" * 16 if i < unknown + older
                  else P.fingerprint(kind)) for i in range(n)]
        return P.source_count(kind, names)

    doc: dict[str, Any] = {"header": {"command": "f2f bench paper2 --scale medium"},
                           "sources": {"frames": count("frames", 2),
                                       "failures": count("failures", 21, older=3),
                                       "trajectory": count("trajectory", 44, unknown=44),
                                       "reactive": count("reactive", 1),
                                       "flight": count("flight", 36, older=1, unknown=2)}}
    text = "\n".join(report.sources_note(doc))
    assert ("**Stale caches: 3 of 21 failure chunks, 44 of 44 trajectory-label files, 3 of 36 "
            "Fig. 8 flights were made by other source") in text
    assert "`f2f bench paper2 --scale medium --refly-stale`" in text
    assert "| failure chunks | 18 | 3 | 0 |" in text
    doc["sources"] = {k: count(k, 2) for k in P.SOURCE_KINDS}
    assert "Every cache was made by this checkout's source." in report.sources_note(doc)
    assert report.sources_note({"header": {}}) == []  # a results.json from before


def test_caches_made_from_a_dataset_follow_the_source_it_records(tmp_path: Path) -> None:
    """The introspection model, its evaluation, the trajectory labels and the joint net are
    named from the recorded flights' file: by its name and, where recorded, the source that
    made it, so a file made again by other source under the same name gets new ones (and
    so new failure chunks, keyed by the model's hash); a file from before keeps its caches'
    names."""
    import h5py

    from datagen.forest_jobs import json_key
    from datagen.layout import ATTR_JOB_KEY, ATTR_SOURCE

    sc = get_scale("medium")
    old = D.DataFile("frames_train", "introspection", 1601, 32,
                     tmp_path / "forest_introspection_n32_s1601_8079416476aa.h5",
                     "8079416476aa", True, 0.0)
    assert old.source is None and old.ident == old.key_hash
    assert D.introspector_path(sc, old, tmp_path).name == "introspection_5438afe15e7f.pt"
    a, b = (dataclasses.replace(old, source=c * 16) for c in "ab")
    assert len({old.ident, a.ident, b.ident}) == 3
    assert len({D.introspector_path(sc, f, tmp_path) for f in (old, a, b)}) == 3
    # ensure() reads the attribute of the file it reuses
    spec = D.frames_specs(TINY)["frames_train"]
    with h5py.File(D.file_for(tmp_path, spec), "w") as f:
        f.attrs[ATTR_JOB_KEY] = json_key(spec)
        f.attrs[ATTR_SOURCE] = "c" * 16
    got = D.ensure("frames_train", spec, tmp_path, 1, False, generate=False)
    assert got is not None and got.reused and got.source == "c" * 16
    assert got.as_dict()["source"] == "c" * 16  # results.json's header.files
