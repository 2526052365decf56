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

import numpy as np

from datagen import forest_layout as FL
from datagen.errors import DatasetError
from datagen.forest_failures import Detector, collect_failure
from datagen.forest_frames import fly_frames, recorded_frames, save_trajectory_labels
from datagen.forest_layout import (
    LABELS,
    RECOVERY_LABEL,
    FailuresConfig,
    FramesConfig,
    failure_columns,
    frames_columns,
)
from datagen.layout import Column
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
    # Preset "introspection": a folder where each recorded flight's trajectory labels are
    # also written (``<seed>.npy`` and its sidecar, datagen.forest_frames.
    # save_trajectory_labels), flown in the same flight with the label on (it only
    # measures: the rows are the same), so that bench.paper2 need not fly it again. Not
    # part of the job identity: the rows do not depend on it.
    trajectory_dir: str = field(default="", compare=False)

    def key(self) -> dict[str, Any]:
        from datagen.schema import SCHEMA_VERSION

        return {"schema_version": SCHEMA_VERSION, "scene": self.scene, "preset": self.preset,
                "n": self.n, "seed": self.seed, "compression": self.compression,
                "introspection_sha256": self.introspection_sha256,
                "detector_dims": list(self.detector_dims),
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

    def source_fingerprint(self) -> str:
        """The fingerprint of the source that makes this job's samples (the file attribute
        ``source_fingerprint``; not part of the key, so a source change keeps a file's name:
        :mod:`bench.paper2.pipeline` counts such a file as stale)."""
        from datagen.provenance import forest_fingerprint

        return forest_fingerprint("frames" if self.preset == "introspection" else "failures")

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
            if not s.trajectory_dir:
                return fly_frames(seed, i, s.config.frames, s.config.sim)
            row, traj = recorded_frames(seed, i, s.config.frames, s.config.sim,
                                        trajectory=True)
            assert traj is not None
            from datagen.provenance import forest_fingerprint

            save_trajectory_labels(Path(s.trajectory_dir) / f"{seed}.npy", traj,
                                   forest_fingerprint("trajectory"))
            return row
        return collect_failure(seed, i, s.config.failures, s.config.sim, self.det)


def make_forest_spec(*, preset: str, n: int, seed: int, overrides: tuple[str, ...] = (),
                     compression: str = "lzf", introspection: str = "",
                     detector: Callable[[], Detector] | None = None,
                     base: ForestDataConfig | None = None) -> ForestJobSpec:
    """Validate a forest job's options (the fix named in every error); ``overrides`` apply
    to ``base`` (default ``ForestDataConfig()``; ``f2f generate --config``)."""
    if preset not in PRESETS:
        raise InvalidNameError(f"unknown forest preset {preset!r}; available: {sorted(PRESETS)}")
    if n < 1:
        raise InvalidParameterError(f"--n must be at least 1, got {n}")
    if seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {seed}")
    cfg = apply_overrides(base if base is not None else ForestDataConfig(), overrides)
    cfg.sim.validate()
    if not cfg.sim.failure.depth_label:  # its column would read 0, "ok", on every frame
        raise InvalidParameterError(
            "the forest datasets store the depth-quality label: drop --set "
            "sim.failure.depth_label=false")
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


def columns_from_config(config: dict[str, Any]) -> tuple[Column, ...]:
    """The columns of a forest file from its ``config`` attribute (``f2f validate``)."""
    from sim.config import from_dict

    job = config["job"]
    cfg = from_dict(ForestDataConfig, config["forest"])
    dims = tuple(int(d) for d in job.get("detector_dims", (1, 1)))
    spec = ForestJobSpec(str(job["preset"]), int(job["n"]), int(job["seed"]), cfg,
                         detector_dims=(dims[0], dims[1]))
    return spec.columns()


def check_rows(d: dict[str, np.ndarray], n: int, problems: list[str]) -> None:
    """Label consistency of a forest file's small columns ``d`` (name -> array)."""

    def bad_rows(mask: Any) -> str:
        rows = np.flatnonzero(mask)
        return f"rows {rows[:5].tolist()}{' ...' if len(rows) > 5 else ''}"

    for name in (FL.LABELS_COL, FL.TRIGGER_LABELS, FL.MANEUVER_LABELS):
        if name in d:
            bad = ~np.isin(d[name], (0, 1)).reshape(n, -1).all(axis=1)
            if bad.any():
                problems.append(f"/samples/{name}: labels other than 0/1 at {bad_rows(bad)}")
    if FL.MANEUVER_VALID in d and FL.MANEUVER_KEPT in d:
        bad = (d[FL.MANEUVER_KEPT] & ~d[FL.MANEUVER_VALID]).reshape(n, -1).any(axis=1)
        if bad.any():
            problems.append(f"/samples/{FL.MANEUVER_KEPT} marks unrecorded probes at "
                            f"{bad_rows(bad)}")
    if all(k in d for k in (FL.RECOVERED, FL.RECOVERY_PROBE, FL.MANEUVER_LABELS,
                            FL.HAS_FAILURE)):
        # A recovered maneuver's recovering probe is labelled ok on the recovery label.
        rec, rp, lab = d[FL.RECOVERED], d[FL.RECOVERY_PROBE], d[FL.MANEUVER_LABELS]
        i, a = np.nonzero(rec)
        j = np.maximum(rp[i, a], 0)
        bad = np.zeros(n, bool)
        bad[i[(rp[i, a] < 0) | (lab[i, a, j, RECOVERY_LABEL] != 0)]] = True
        bad |= rec.any(axis=1) & ~d[FL.HAS_FAILURE]
        if bad.any():
            problems.append(f"/samples/{FL.RECOVERED} disagrees with the probe labels at "
                            f"{bad_rows(bad)}")
