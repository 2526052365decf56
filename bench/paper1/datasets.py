"""The benchmark's Blur and Noise files, generated once and reused by config hash.

A file's name carries a hash of everything that sets its bytes: the generation job's key
(preset, n, job seed, the whole resolved Panda config, schema version) and a digest of the
simulator's source (``sim/``, ``assets/``, ``faults/``, ``datagen/``), so a rerun reuses a
file only when both are unchanged, and a new pipeline gets new files instead of stale ones.
``f2f generate``'s own resume logic (``datagen.jobs.run_job``) finishes a file a killed run
left half done.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from datagen import provenance
from datagen.jobs import run_job
from datagen.sample import JobSpec, make_spec
from learn.dataset import file_sha256

log = logging.getLogger(__name__)

UPSTREAM = ("sim", "assets", "faults", "datagen")  # packages whose code sets dataset bytes
PRESETS = ("blur", "noise")


def source_digest(root: Path | None = None) -> str:
    """SHA-256 over the paths and bytes of the simulator's source files (``UPSTREAM``)."""
    return provenance.source_digest(UPSTREAM, root)


def config_hash(spec: JobSpec, digest: str) -> str:
    """The 12-hex-digit name key of a job (its key JSON and the source digest)."""
    key = json.dumps(spec.key(), sort_keys=True)
    return hashlib.sha256((key + digest).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class BenchData:
    """One generated file of the benchmark."""

    preset: str
    path: Path
    config_hash: str
    sha256: str
    reused: bool
    seconds: float


def ensure_datasets(data_dir: Path, n: int, seeds: tuple[int, int], profile: str = "",
                    workers: int = 1, progress: bool = True, blur_preset: str = "blur"
                    ) -> dict[str, BenchData]:
    """The Blur and Noise files of ``n`` samples each (job seeds ``seeds``; the Blur file
    from preset ``blur_preset``), keyed "blur" and "noise", generated into ``data_dir``
    unless a file of the same config hash is there."""
    import time

    digest = source_digest()
    out: dict[str, BenchData] = {}
    data_dir.mkdir(parents=True, exist_ok=True)
    for key, preset, seed in zip(PRESETS, (blur_preset, PRESETS[1]), seeds):
        kw = {"profile": profile} if profile else {}
        spec = make_spec(scene="panda", preset=preset, n=n, seed=seed, **kw)  # type: ignore[arg-type]
        h = config_hash(spec, digest)
        path = data_dir / f"{preset}_n{n}_s{seed}_{h}.h5"
        reused = path.is_file()
        t0 = time.perf_counter()
        if reused:
            log.info("%s: reusing %s (config hash %s)", preset, path, h)
        else:
            log.info("%s: generating %d samples into %s", preset, n, path)
            run_job(spec, path, workers=workers, progress=progress)
        out[key] = BenchData(preset, path, h, file_sha256(path), reused,
                                time.perf_counter() - t0)
    return out
