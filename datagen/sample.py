"""One sample: draw the fault from the sample's seed, run the episode, get the counterfactual.

A sample row is a pure function of (preset, sample seed, config): the fault parameters come
from ``default_rng([sample_seed, 3])``; the simulator draws the layout from stream 0, hands
the fault ``default_rng([sample_seed, 1])`` and seeds OMPL from stream 2. One
:class:`SampleMaker` (one ``PandaSim``) lives in each worker process.

Counterfactual: everything after the image depends only on the detections, so when the
detections from the faulty image equal those from the clean image, the clean run's outcome
equals the faulty run's and is not simulated again (``clean_rerun`` False). Otherwise the
same seed is run with the clean image (``clean_rerun`` True). ``counterfactual="always"``
simulates every clean run (the check that the shortcut holds).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from datagen.presets import NO_FAULT, FaultDraw, get_preset
from datagen.schema import make_row
from f2f.errors import InvalidParameterError
from sim.config import apply_overrides, to_dict
from sim.panda.config import DEFAULT_PROFILE, PandaConfig, profile_overrides
from sim.panda.types import Detection, EpisodeResult
from sim.scenes import check_scene

Counterfactual = Literal["auto", "always"]
SEED_RULE = "sample_seed = numpy.random.SeedSequence([job_seed, i]).generate_state(1)[0]"
# Fault parameters: default_rng([sample_seed, 3]). Streams 0, 1, 2 of the sample seed are the
# simulator's (layout, the fault's own noise, OMPL seeds): a separate stream keeps the fault
# parameters independent of the planner's randomness.
FAULT_RNG_KEY = 3
MAX_SEED = 2**63 - 1  # job seeds are stored as an int64 attribute (SeedSequence takes any int)
MAX_SAMPLES = 10_000_000  # ~3 TB of samples; the plan and the merge hold per-sample state
MAX_WMAX = 10_000  # waypoint rows per sample (each costs 28 bytes in every row)


def sample_seed(job_seed: int, i: int) -> int:
    """The seed of sample ``i`` of a job seeded ``job_seed`` (a uint32, see :data:`SEED_RULE`)."""
    return int(np.random.SeedSequence([int(job_seed), int(i)]).generate_state(1)[0])


def draw_fault(preset: str, seed: int) -> FaultDraw:
    """The fault sample ``seed`` gets under ``preset`` (pure function of both)."""
    return get_preset(preset).draw(np.random.default_rng([seed, FAULT_RNG_KEY]))


@dataclass(frozen=True)
class JobSpec:
    """What determines every sample's bytes (not the worker count or backend)."""

    scene: str
    preset: str
    n: int
    seed: int
    panda: PandaConfig = field(default_factory=PandaConfig)
    wmax: int = 256  # waypoint rows stored per sample (zero padded; episodes plan 70-170)
    compression: str = "lzf"
    counterfactual: Counterfactual = "auto"

    def key(self) -> dict[str, Any]:
        """The job identity written into shards and the final file (compared on resume)."""
        from datagen.layout import SCHEMA_VERSION

        return {
            "schema_version": SCHEMA_VERSION, "scene": self.scene, "preset": self.preset,
            "n": self.n, "seed": self.seed, "wmax": self.wmax, "compression": self.compression,
            "counterfactual": self.counterfactual, "panda": to_dict(self.panda),
        }

    def finish_file(self, f: Any) -> None:
        """Complete the merged file (open for writing): the ``/mask`` split index sets."""
        from datagen.splits import write_masks

        write_masks(f)

    @property
    def height(self) -> int:
        return int(self.panda.camera.height)

    @property
    def width(self) -> int:
        return int(self.panda.camera.width)


def make_spec(
    *, scene: str, preset: str, n: int, seed: int, overrides: tuple[str, ...] = (),
    wmax: int = 256, compression: str = "lzf", counterfactual: Counterfactual = "auto",
    profile: str | None = DEFAULT_PROFILE, base: PandaConfig | None = None,
) -> JobSpec:
    """Validate the job's options and resolve its Panda config: ``base`` (default
    ``PandaConfig()``; ``f2f generate --config``), then the profile's overrides (none for
    None), then ``overrides`` (``--set``)."""
    check_scene(scene, ("panda",))  # the forest's jobs: datagen.forest_jobs
    get_preset(preset)
    if not 1 <= n <= MAX_SAMPLES:
        raise InvalidParameterError(
            f"--n must be in [1, {MAX_SAMPLES}], got {n} (a job plans and merges its rows in "
            "memory; split a larger dataset into jobs with different --seed)"
        )
    if not 0 <= seed <= MAX_SEED:
        raise InvalidParameterError(
            f"--seed must be an integer in [0, {MAX_SEED}] (the file stores it as int64), "
            f"got {seed}"
        )
    if not 1 <= wmax <= MAX_WMAX:
        raise InvalidParameterError(
            f"--wmax must be in [1, {MAX_WMAX}] waypoint rows (episodes plan 70-170), got {wmax}"
        )
    steps = (profile_overrides(profile) if profile is not None else ()) + tuple(overrides)
    cfg = apply_overrides(base if base is not None else PandaConfig(), steps)
    return JobSpec(scene, preset, n, seed, cfg, wmax, compression, counterfactual)


class SampleMaker:
    """Produces rows for one job; holds the process's simulator."""

    def __init__(self, spec: JobSpec):
        from sim.panda.episode import PandaSim

        self.spec = spec
        self.sim = PandaSim(spec.panda)

    def clean_detections(self, res: EpisodeResult) -> dict[str, Detection | None]:
        """Detections the clean image would give (same seed, same depth)."""
        from sim.panda.perception import detect

        cfg = self.spec.panda
        return detect(res.clean_rgb, res.depth, res.camera_K, res.camera_pose, cfg.perception,
                      cfg.scene).detections

    def episode(self, seed: int, draw: FaultDraw) -> EpisodeResult:
        transform: Callable[[np.ndarray, np.random.Generator], np.ndarray] | None = None
        if draw.fault != NO_FAULT:
            import faults

            transform = faults.make_transform(draw.fault, **draw.params)
        return self.sim.run(seed, image_transform=transform)

    def needs_clean_run(self, res: EpisodeResult) -> bool:
        """False when the clean run's outcome is known to equal the faulty run's."""
        if self.spec.counterfactual == "always":
            return True
        if np.array_equal(res.faulty_rgb, res.clean_rgb):
            return False
        from sim.panda.episode import detections_equal

        return not detections_equal(self.clean_detections(res), res.detections)

    def make(self, i: int) -> dict[str, Any]:
        """The row of sample ``i``."""
        t0 = time.perf_counter()
        seed = sample_seed(self.spec.seed, i)
        draw = draw_fault(self.spec.preset, seed)
        res = self.episode(seed, draw)
        outcome_clean, rerun = res.outcome, False
        if draw.fault != NO_FAULT and self.needs_clean_run(res):
            outcome_clean, rerun = self.sim.run(seed).outcome, True
        return make_row(
            res, outcome_clean=outcome_clean, clean_rerun=rerun, fault_type=draw.fault,
            fault_params=draw.params, severity=draw.severity, sample_index=i,
            wmax=self.spec.wmax, time_sample=time.perf_counter() - t0,
        )


_MAKERS: dict[str, SampleMaker] = {}


def maker_for(spec: JobSpec) -> SampleMaker:
    """The process-wide :class:`SampleMaker` of ``spec`` (one simulator per process); a
    scene's spec that builds its own (``new_maker()``, the forest's) gets that."""
    import json

    k = json.dumps(spec.key(), sort_keys=True)
    if k not in _MAKERS:
        _MAKERS.clear()
        own = getattr(spec, "new_maker", None)
        _MAKERS[k] = own() if own is not None else SampleMaker(spec)
    return _MAKERS[k]
