"""Forest dataset jobs for ``f2f generate --scene forest``: which rows, in which columns.

Presets:

* ``introspection`` -- one recorded flight per sample (:mod:`datagen.forest_frames`): every
  frame's thumbnail and ground-truth failure labels; the introspection network's data;
* ``failures`` -- one failure per sample, triggered by the introspection model
  (``--introspection MODEL``), with all four maneuvers replayed from the saved state
  (:mod:`datagen.forest_failures`);
* ``failures_gt`` -- the same, triggered by the ground-truth label (no model needed).

Sample ``i`` of a job seeded ``S`` has seed ``SeedSequence([S, i]).generate_state(1)[0]``
(the Panda datasets' rule): its forest, situation, start and flight derive from it, so
different job seeds give disjoint forests. ``--set`` overrides apply to
:class:`ForestDataConfig` (``sim.<...>`` the simulator, ``frames.<...>``,
``failures.<...>`` the collectors).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from datagen.errors import DatasetError
from datagen.forest_failures import (
    Detector,
    FailuresConfig,
    collect_failure,
    failure_columns,
)
from datagen.forest_frames import LABELS, FramesConfig, fly_frames, frames_columns
from datagen.schema import Column
from f2f.errors import InvalidNameError, InvalidParameterError
from sim.config import apply_overrides, to_dict
from sim.forest.config import SimConfig

PRESETS = {
    "introspection": "recorded flights: every frame with its failure labels (introspection data)",
    "failures": "failures triggered by the introspection model, four maneuvers replayed each",
    "failures_gt": "failures triggered by the ground-truth label, four maneuvers replayed each",
}


@dataclass(frozen=True)
class ForestDataConfig:
    sim: SimConfig = field(default_factory=SimConfig)
    frames: FramesConfig = field(default_factory=FramesConfig)
    failures: FailuresConfig = field(default_factory=FailuresConfig)


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class ForestJobSpec:
    """What determines every forest sample's bytes (not the worker count or backend)."""

    preset: str
    n: int
    seed: int
    config: ForestDataConfig = field(default_factory=ForestDataConfig)
    compression: str = "lzf"
    introspection: str = ""  # model file (preset "failures")
    introspection_sha256: str = ""
    # Builds the detector in each worker (a picklable callable from the command layer:
    # datagen does not import learn). Not part of the job identity; the model's hash is.
    detector: Callable[[], Detector] | None = field(default=None, compare=False, repr=False)
    detector_dims: tuple[int, int] = (1, 1)  # (feature_dim, response_dim)
    scene: str = "forest"

    def key(self) -> dict[str, Any]:
        from datagen.schema import SCHEMA_VERSION

        return {"schema_version": SCHEMA_VERSION, "scene": self.scene, "preset": self.preset,
                "n": self.n, "seed": self.seed, "compression": self.compression,
                "introspection_sha256": self.introspection_sha256,
                "labels": list(LABELS), "forest": to_dict(self.config)}

    def columns(self) -> tuple[Column, ...]:
        cfg = self.config
        if self.preset == "introspection":
            return frames_columns(cfg.frames, cfg.sim.camera.fps)
        return failure_columns(cfg.failures, cfg.sim, *self.detector_dims)

    def config_json(self) -> dict[str, Any]:
        return {"job": {k: v for k, v in self.key().items() if k != "forest"},
                "forest": to_dict(self.config)}

    def mjcf(self) -> str:
        import assets
        from sim.forest import constants as C

        text = Path(assets.path(*C.QUAD_XML)).read_text()
        return ("<!-- static MJCF of the quadrotor; sim.forest.forest.build_forest adds each "
                "sample's forest from its seed and the config attribute -->\n" + text)

    def new_maker(self) -> ForestMaker:
        return ForestMaker(self)


class ForestMaker:
    """Produces the rows of one forest job in a worker (one detector per process)."""

    def __init__(self, spec: ForestJobSpec) -> None:
        self.spec = spec
        self.det: Detector | None = None
        if spec.preset == "failures":
            if spec.detector is None:
                raise InvalidParameterError("preset 'failures' needs --introspection MODEL "
                                            "(or use preset 'failures_gt')")
            self.det = spec.detector()

    def make(self, i: int) -> dict[str, Any]:
        from datagen.sample import sample_seed

        s = self.spec
        seed = sample_seed(s.seed, i)
        if s.preset == "introspection":
            return fly_frames(seed, i, s.config.frames, s.config.sim)
        return collect_failure(seed, i, s.config.failures, s.config.sim, self.det)


def make_forest_spec(*, preset: str, n: int, seed: int, overrides: tuple[str, ...] = (),
                     compression: str = "lzf", introspection: str = "",
                     detector: Callable[[], Detector] | None = None) -> ForestJobSpec:
    """Validate a forest job's options (the fix named in every error)."""
    if preset not in PRESETS:
        raise InvalidNameError(f"unknown forest preset {preset!r}; available: {sorted(PRESETS)}")
    if n < 1:
        raise InvalidParameterError(f"--n must be at least 1, got {n}")
    if seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {seed}")
    cfg = apply_overrides(ForestDataConfig(), overrides)
    cfg.sim.validate()
    sha, dims = "", (1, 1)
    if preset == "failures":
        if not introspection:
            raise InvalidParameterError("preset 'failures' needs --introspection MODEL.pt (a "
                                        "trained introspection model), or use 'failures_gt'")
        if not Path(introspection).is_file():
            raise DatasetError(f"no introspection model at {introspection!r}; train one first")
        sha = file_sha256(introspection)
        if detector is not None:
            d = detector()
            dims = (int(d.feature_dim), int(d.response_dim))
    return ForestJobSpec(preset, n, seed, cfg, compression, introspection, sha, detector, dims)


def json_key(spec: ForestJobSpec) -> str:
    return json.dumps(spec.key(), sort_keys=True)
