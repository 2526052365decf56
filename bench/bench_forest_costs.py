"""Where the CPU goes in the forest datasets, per stage: failure samples (the flight to the
alarm, the window labels, the four counterfactual replays), recorded flights and their
trajectory-label re-flights, as ``f2f bench paper2`` collects them.

Examples::

    python -m bench.bench_forest_costs                      # 2 failure samples, medium scale
    python -m bench.bench_forest_costs --failures 4 --seed 9100 --model MODEL.pt
    python -m bench.bench_forest_costs --failures 0 --flights 1 --flight-seconds 8
    python -m bench.bench_forest_costs --json costs.json

Each sample is made by the collector itself (``datagen.forest_failures.collect_failure``,
``datagen.forest_frames.fly_frames`` and ``trajectory_labels``) with the scale's simulator
overrides (``bench.paper2.data.failure_spec`` / ``frames_specs``: the paper's maneuvers,
probes every 4th frame). ``--model`` is an introspection model; without one, a freshly
initialised net of the scale's size whose constant score alarms on every frame (a sample
triggers as soon as it is eligible; its cost per frame is a trained model's). The stages
are timed in the process's CPU time (``time.process_time``: llvmpipe's render threads
included) by wrapping the functions that do them (exclusive time: a stage inside another
is not counted twice); nothing in the simulator changes. HDF5 writing is not here:
``f2f generate`` logs its share (0.2 % of a failure chunk's time).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from f2f import jsonio

# (stage, module, attribute path): the functions whose exclusive CPU time is the stage's
STAGES: tuple[tuple[str, str, str], ...] = (
    ("build forest + model", "sim.forest.flight", "build_forest"),
    ("renderer (GL context)", "sim.forest.camera", "make_renderer"),
    ("render colour", "mujoco", "Renderer.render#colour"),
    ("render depth", "mujoco", "Renderer.render#depth"),
    ("illumination", "sim.forest.imaging", "apply_illumination"),
    ("camera fault, sun", "sim.forest.imaging", "ImagePipeline.frame"),
    ("depth estimate (semidense / stereo)", "sim.forest.navigation", "Navigator.estimate"),
    ("depth from motion (probe pair)", "sim.forest.perception", "DepthFromMotion.pair"),
    ("map fusion", "sim.forest.navigation", "Navigator.integrate"),
    ("depth-quality label", "sim.forest.failure", "label"),
    ("plan (78 primitives)", "sim.forest.navigation", "Navigator.plan"),
    ("introspection net (push)", "learn.forest.introspection", "Introspector.push"),
    ("introspection net (response features)", "learn.forest.introspection",
     "IntrospectionDetector.response_features"),
    ("physics + controller", "sim.forest.quadrotor", "Quadrotor.step"),
    ("snapshot / restore", "sim.forest.snapshot", "restore"),
    ("thumbnails", "cv2", "resize"),
)
# the phases of a failure sample (inclusive)
PHASES: tuple[tuple[str, str, str], ...] = (
    ("window labels", "datagen.forest_failures", "_WindowLabels.label"),
    ("replays (4 maneuvers)", "datagen.forest_failures", "counterfactual_frames"),
)


class StageClock:
    """Exclusive CPU time per stage of wrapped functions (a stack of open stages)."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.inclusive: dict[str, float] = defaultdict(float)
        self._stack: list[list[float]] = []  # [start, child time]

    def wrap(self, stage: str, fn: Callable[..., Any], exclusive: bool = True
             ) -> Callable[..., Any]:
        clock = self

        @functools.wraps(fn)
        def timed(*a: Any, **k: Any) -> Any:
            t0 = time.process_time()
            clock._stack.append([t0, 0.0])
            try:
                return fn(*a, **k)
            finally:
                start, child = clock._stack.pop()
                dt = time.process_time() - start
                clock.calls[stage] += 1
                if exclusive:
                    clock.cpu[stage] += dt - child
                    if clock._stack:
                        clock._stack[-1][1] += dt
                else:  # a phase: inclusive, invisible to the stages
                    clock.inclusive[stage] += dt

        return timed


def _resolve(module: str, path: str) -> tuple[Any, str]:
    import importlib

    obj: Any = importlib.import_module(module)
    parts = path.split(".")
    for p in parts[:-1]:
        obj = getattr(obj, p)
    return obj, parts[-1]


@contextlib.contextmanager
def instrumented(clock: StageClock) -> Iterator[None]:
    """Every stage and phase wrapped for the duration (restored afterwards). A function
    bound by ``from ... import`` is wrapped where its caller looks it up (STAGES names
    that module)."""
    import sim  # noqa: F401  (chooses the GL backend before mujoco is imported)
    from sim._mujoco import mujoco

    saved: list[tuple[Any, str, Any]] = []

    def patch(owner: Any, name: str, new: Any) -> None:
        saved.append((owner, name, owner.__dict__[name]))
        setattr(owner, name, new)

    try:
        for stage, module, path in STAGES + PHASES:
            if path.startswith("Renderer.render#"):
                continue
            owner, name = _resolve(module, path)
            patch(owner, name, clock.wrap(stage, getattr(owner, name),
                                          exclusive=(stage, module, path) in STAGES))
        # the renderer's two passes, told apart by its mode
        render = mujoco.Renderer.render
        colour = clock.wrap("render colour", render)
        depth = clock.wrap("render depth", render)

        def split(self: Any, *a: Any, **k: Any) -> Any:
            return (depth if self._depth_rendering else colour)(self, *a, **k)

        patch(mujoco.Renderer, "render", split)
        yield
    finally:
        for owner, name, old in reversed(saved):
            setattr(owner, name, old)


def constant_alarm_model(path: Path, scale_name: str = "medium") -> Path:
    """A freshly initialised introspection net of the scale's size (torch seed 0) whose
    score is constant 0.5 at threshold 0.5: it alarms on every frame."""
    import numpy as np
    import torch

    from bench.paper2.scales import get_scale
    from learn.forest.introspection import (
        IntrospectionConfig,
        IntrospectionNet,
        Introspector,
        LinearScore,
    )

    sc = get_scale(scale_name)
    cfg = IntrospectionConfig(channels=sc.intro_channels, fc6=sc.intro_fc6, feat=sc.intro_feat,
                              labels=("depth",))
    torch.manual_seed(0)
    score = LinearScore(np.zeros(2 * cfg.feat), 0.0, 1.0, 0.0, threshold=0.5)
    return Introspector(IntrospectionNet(cfg), {"depth": score}, "depth", {}).save(path)


def _row(clock: StageClock, cpu: float, n: int) -> dict[str, Any]:
    staged = sum(clock.cpu.values())
    stages = {k: v / n for k, v in sorted(clock.cpu.items(), key=lambda kv: -kv[1])}
    stages["rest (loop, labels' glue, Python)"] = (cpu - staged) / n
    return {"n": n, "cpu_s_each": cpu / n, "stages_s_each": stages,
            "phases_s_each": {k: v / n for k, v in clock.inclusive.items()},
            "calls_each": {k: c / n for k, c in clock.calls.items()}}


def failures(n: int, seed: int, model: Path, scale_name: str, start: int = 0
             ) -> dict[str, Any]:
    """CPU per failure sample (medium scale's spec; samples ``start`` ... ``start + n - 1``
    of job seed ``seed``) and its split."""
    import torch

    from bench.paper2 import data as D
    from bench.paper2.scales import FAIL_TRAIN_SEED0, get_scale
    from datagen.forest_failures import collect_failure
    from datagen.sample import sample_seed

    torch.set_num_threads(1)
    sc = get_scale(scale_name)
    spec = D.failure_spec(sc, seed if seed >= 0 else FAIL_TRAIN_SEED0, model)
    det = spec.detector() if spec.detector is not None else None
    clock = StageClock()
    rows = []
    with instrumented(clock):
        c0 = time.process_time()
        for i in tqdm(range(start, start + n), desc="failure samples", unit="sample"):
            rows.append(collect_failure(sample_seed(spec.seed, i), i, spec.config.failures,
                                        spec.config.sim, det))
        cpu = time.process_time() - c0
    out = _row(clock, cpu, n)
    out["samples"] = [{"seed": int(r["seed"]), "family": str(r["family"]),
                       "alarm": bool(r["has_failure"]), "flight_s": float(r["flight_s"]),
                       "probes": r["maneuver_valid"].sum(1).tolist(),
                       "cpu_s": float(r["time_sample"])} for r in rows]
    return out


def flights(n: int, seed: int, seconds: float, scale_name: str, kind: str
            ) -> dict[str, Any]:
    """CPU per recorded flight of ``seconds``: ``kind`` "frames" the row alone,
    "trajectory" its trajectory-label re-flight, "both" the row with the label flown in the
    same flight (what the pipeline's recorded flights fly since 2026-12-25)."""
    import dataclasses

    from bench.paper2 import data as D
    from bench.paper2.scales import get_scale
    from datagen import forest_frames as FR
    from datagen.sample import sample_seed

    spec = D.frames_specs(get_scale(scale_name))["frames_train"]
    fc = dataclasses.replace(spec.config.frames, seconds=seconds)
    clock = StageClock()
    with instrumented(clock):
        c0 = time.process_time()
        for i in tqdm(range(n), desc=f"recorded flights ({kind})", unit="flight"):
            s = sample_seed(seed if seed >= 0 else spec.seed, i)
            if kind == "trajectory":
                FR.trajectory_labels(s, fc, spec.config.sim)
            elif kind == "both":
                FR.recorded_frames(s, i, fc, spec.config.sim, trajectory=True)
            else:
                FR.fly_frames(s, i, fc, spec.config.sim)
        cpu = time.process_time() - c0
    out = _row(clock, cpu, n)
    out["frames_each"] = fc.frames(spec.config.sim.camera.fps)
    return out


def table(results: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown: CPU s per unit by stage, one column per kind of unit."""
    kinds = list(results)
    stages: list[str] = []
    for r in results.values():
        stages += [s for s in r["stages_s_each"] if s not in stages]
    head = "| stage (CPU s each) | " + " | ".join(
        f"{k} (n={results[k]['n']})" for k in kinds) + " |"
    out = [head, "|---|" + "---|" * len(kinds)]
    for s in stages:
        cells = []
        for k in kinds:
            v = results[k]["stages_s_each"].get(s, 0.0)
            cells.append(f"{v:.2f} ({100 * v / results[k]['cpu_s_each']:.0f} %)")
        out.append(f"| {s} | " + " | ".join(cells) + " |")
    out.append("| **all** | " + " | ".join(f"**{results[k]['cpu_s_each']:.2f}**"
                                          for k in kinds) + " |")
    for k in kinds:
        for ph, v in results[k]["phases_s_each"].items():
            out.append(f"| {k}: phase {ph} (inclusive) | {v:.2f} s each |" + " |" *
                       (len(kinds) - 1))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--failures", type=int, default=2, help="failure samples (0: none)")
    p.add_argument("--flights", type=int, default=0,
                   help="recorded flights and their trajectory re-flights (0: none)")
    p.add_argument("--flight-seconds", type=float, default=20.0)
    p.add_argument("--seed", type=int, default=9100, help="job seed (-1: the scale's own)")
    p.add_argument("--start", type=int, default=0, help="first failure sample's index")
    p.add_argument("--scale", default="medium")
    p.add_argument("--model", default="", help="introspection model (default: a constant "
                   "alarm net of the scale's size, written to --workdir)")
    p.add_argument("--workdir", default="/tmp/f2f_bench_forest_costs")
    p.add_argument("--json", default="")
    args = p.parse_args(argv)
    res: dict[str, dict[str, Any]] = {}
    if args.failures > 0:
        model = Path(args.model) if args.model else constant_alarm_model(
            Path(args.workdir) / "constant_alarm.pt", args.scale)
        res["failure sample"] = failures(args.failures, args.seed, model, args.scale,
                                         args.start)
    if args.flights > 0:
        from datagen import forest_frames as FR

        kinds = {"recorded flight": "frames", "trajectory re-flight": "trajectory"}
        if hasattr(FR, "recorded_frames"):  # a checkout before 2026-12-25 has none
            kinds["recorded flight + trajectory label"] = "both"
        for name, kind in kinds.items():
            res[name] = flights(args.flights, args.seed, args.flight_seconds, args.scale,
                                kind)
    for line in table(res):
        print(line)  # noqa: T201 - a benchmark's report
    if args.json:
        Path(args.json).write_text(jsonio.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
