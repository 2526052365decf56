"""The benchmark's scales: what is flown, collected and trained, and how long it takes.

- ``small``: a smoke run, <= 15 min on 2 CPU cores: every step of the pipeline on a few
  forests with short maneuvers; its numbers say nothing about the methods.
- ``full``: the issue's protocol: 1,200 failure samples for >= 1,000 counterfactual
  failures (training and held-out forests disjoint), the paper's maneuvers (1 s hover, 5 s,
  1 s hover; recovery judged every 4th frame), Fig. 8 on 24 held-out forests of 150 m;
  resumable, every dataset reused by its job key. Cost, from CPU time measured per unit on
  this 2-core machine (docs/paper2.md, 2026-12-24): ~48,000 CPU-s (~6.7 h on 2 quiet
  cores) if the trained introspection model alarms in half the samples, ~38,000 at 90 %;
  half of it the failures (an alarmed sample ~9 s, a sample without an alarm 31 s: it flies
  all of ``fail_max_seconds``), half Fig. 8's flights (~21,000 s). The 1,200 samples give
  >= 1,000 failures only if >= 83 % alarm; measured 2026-12-24 on the first 250 samples:
  98 % alarm.
- ``medium``: ``full``'s data (the same recorded flights, introspection net, maneuvers and
  failure chunks, so its files are ``full``'s first 14 + 7 chunks and a later ``full`` run
  reuses them), 1,050 failure samples (>= 1,000 failures at >= 96 % alarms), with a smaller
  DAgger and Fig. 8 (Fig. 8's four systems on 6 held-out forests x 60 m, and hover-and-wait
  and the learned response triggered by the trajectory-label score, docs/paper2.md). Measured
  2026-12-24 (second session): ~13 CPU-s per failure sample with its four replays, so its
  1,050 samples need ~14,000 CPU-s (~2 h of 2 quiet cores) and Fig. 8 ~2,000 more;
  ``--no-generate`` reports on the chunks complete so far. Since 2026-12-25 (the same
  bytes: the probes' unread depth render left out, the recorded flights' trajectory labels
  flown with them): ~15,500 CPU-s in all (docs/paper2.md, "Where the CPU goes").

Job seeds (never tuned on): introspection frames 1601 (training) / 1602 (held out);
failures ``1610 + j`` (training chunk j) / ``1660 + j`` (held-out chunk j); DAgger's forests
1701; Fig. 8's held-out forests 1702. Different job seeds give disjoint forests
(``datagen.sample.sample_seed``); the pipeline checks it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from f2f.errors import InvalidNameError
from learn.forest.systems import BASE_SYSTEMS, FIG8, TRIGGERED

FRAMES_SEEDS = (1601, 1602)
FAIL_TRAIN_SEED0 = 1610
FAIL_TEST_SEED0 = 1660
DAGGER_SEED = 1701
FIG8_SEED = 1702


@dataclasses.dataclass(frozen=True)
class Scale:
    """Everything that sets the benchmark's numbers (written into the report's header)."""

    name: str
    sim: tuple[str, ...]  # --set overrides of the simulator, every flight and dataset
    frames_train: int  # recorded flights (introspection training, training forests)
    frames_test: int  # recorded flights on held-out forests (introspection evaluation)
    frames_seconds: float  # simulated seconds per recorded flight
    intro_channels: tuple[int, int, int, int]
    intro_fc6: int
    intro_feat: int
    intro_epochs: int
    chunk: int  # failure samples per file (files are the unit of resumption)
    train_chunks: int  # failure files on training forests
    test_chunks: int  # ... on held-out forests
    fail_max_seconds: float  # flight before giving up on a failure [s]
    dagger_forests: int  # forests per DAgger iteration
    dagger_seconds: float  # simulated seconds per DAgger flight
    dagger_iterations: int
    reactive_epochs: int
    fig8_forests: int  # held-out forests every system flies
    route: float  # [m] along +x
    max_seconds: float  # simulated cap per Fig. 8 flight [s]
    systems: tuple[str, ...] = BASE_SYSTEMS
    # flown beside ``systems``: the responding systems triggered by another score than the
    # introspection model's own label (learn.forest.systems.TRIGGERED); not part of a
    # flight's tag (which systems are flown changes no flight), so adding them re-flies none
    trigger_systems: tuple[str, ...] = ()
    # where low light and low texture hold (datagen.forest_conditions.draw's extent):
    # "flight" everywhere, "stands" in discs of the forest; part of every dataset key, the
    # reactive controller's key and every flight's tag (when not "flight")
    situations: str = "flight"
    bandit_reps: int = 20
    n_resamples: int = 2000
    c_grid: tuple[float, ...] = (0.001, 0.01, 0.1, 1.0)

    def describe(self) -> str:
        return (f"{self.frames_train}+{self.frames_test} recorded flights of "
                f"{self.frames_seconds:g} s; introspection net {list(self.intro_channels)}, "
                f"fc6 {self.intro_fc6}, fc7 {self.intro_feat}, {self.intro_epochs} epochs; "
                f"failures {self.train_chunks}x{self.chunk} training + "
                f"{self.test_chunks}x{self.chunk} held-out samples; DAgger "
                f"{self.dagger_iterations} iterations x {self.dagger_forests} forests x "
                f"{self.dagger_seconds:g} s, {self.reactive_epochs} epochs; Fig. 8: "
                f"{self.fig8_forests} held-out forests x {self.route:g} m (cap "
                f"{self.max_seconds:g} s); sim {list(self.sim)}"
                + ("" if self.situations == "flight" else f"; situations {self.situations}"))

    def overrides(self, section: str) -> tuple[str, ...]:
        """The dataset overrides of ``section`` ("frames", "failures") that say where the
        situations hold (none for the default, so its job keys are unchanged)."""
        return () if self.situations == "flight" else (f"{section}.situations={self.situations}",)

    def frames_overrides(self) -> tuple[str, ...]:
        """Every ``--set`` of the recorded-flight datasets (``bench.paper2.data`` makes
        them with these; the report prints them)."""
        return (*self.sim, f"frames.seconds={self.frames_seconds}", *self.overrides("frames"))

    def failures_overrides(self) -> tuple[str, ...]:
        """Every ``--set`` of the failure chunks."""
        return (*self.sim, f"failures.max_seconds={self.fail_max_seconds}",
                *self.overrides("failures"))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scale:
        """The scale a report's ``scale_config`` (``dataclasses.asdict``, JSON lists) was."""
        kw: dict[str, Any] = {f.name: tuple(d[f.name]) if isinstance(d[f.name], list)
                              else d[f.name] for f in dataclasses.fields(cls) if f.name in d}
        return cls(**kw)


SHORT_MANEUVERS = ("sim.maneuver.hover_before=0.25", "sim.maneuver.duration=1.5",
                   "sim.maneuver.hover_after=0.25", "sim.maneuver.probe_every=4")

SCALES: dict[str, Scale] = {
    "small": Scale(
        "small", sim=SHORT_MANEUVERS, frames_train=6, frames_test=3, frames_seconds=8.0,
        intro_channels=(8, 16, 32, 32), intro_fc6=64, intro_feat=32, intro_epochs=3,
        chunk=12, train_chunks=2, test_chunks=1, fail_max_seconds=12.0,
        dagger_forests=2, dagger_seconds=8.0, dagger_iterations=2, reactive_epochs=3,
        fig8_forests=3, route=24.0, max_seconds=40.0,
        systems=("reactive", "deliberative", "introspection_hover", "learned_response"),
        bandit_reps=5, n_resamples=500, c_grid=(0.01, 0.1)),
    "full": Scale(
        "full", sim=("sim.maneuver.probe_every=4",), frames_train=32, frames_test=12,
        frames_seconds=20.0, intro_channels=(24, 48, 96, 96), intro_fc6=256, intro_feat=128,
        intro_epochs=8, chunk=50, train_chunks=16, test_chunks=8, fail_max_seconds=40.0,
        dagger_forests=6, dagger_seconds=30.0, dagger_iterations=4, reactive_epochs=6,
        fig8_forests=24, route=150.0, max_seconds=400.0),
}
SCALES["medium"] = dataclasses.replace(
    SCALES["full"], name="medium", train_chunks=14, test_chunks=7, dagger_forests=4,
    dagger_seconds=20.0, dagger_iterations=3, fig8_forests=6, route=60.0, max_seconds=200.0,
    systems=FIG8, trigger_systems=tuple(TRIGGERED))


def get_scale(name: str) -> Scale:
    if name not in SCALES:
        raise InvalidNameError(f"unknown scale {name!r}; available: {list(SCALES)}")
    return SCALES[name]
