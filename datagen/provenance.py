"""What every dataset records about where it came from: package versions, the source
commit, the scene's MJCF and the whole configuration (the HDF5 file attributes)."""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

import h5py

from datagen import layout
from datagen.job_config import config_document
from datagen.sample import SEED_RULE, JobSpec
from sim.gl import renderer_info


def package_versions() -> dict[str, str]:
    """Versions of the packages a dataset depends on (without importing torch or ray)."""
    names = {
        "mujoco": "mujoco", "mink": "mink", "ompl": "ompl", "cv2": "opencv-python-headless",
        "numpy": "numpy", "h5py": "h5py", "torch": "torch", "f2f": "f2f", "ray": "ray",
        "dm_env": "dm-env", "scipy": "scipy", "sklearn": "scikit-learn",
    }
    out: dict[str, str] = {}
    for key, dist in names.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    if "cv2" not in out:
        try:
            import cv2

            out["cv2"] = str(cv2.__version__)
        except ImportError:
            pass
    out["hdf5"] = h5py.version.hdf5_version
    return out


# the source files a digest reads: code, models, meshes, textures
SOURCE_SUFFIXES = (".py", ".xml", ".png", ".obj", ".stl", ".json")


def source_digest(parts: tuple[str, ...], root: Path | None = None) -> str:
    """SHA-256 (hex) over the paths and bytes of the source files (``SOURCE_SUFFIXES``)
    under the folders ``parts`` of the repository ``root`` (default: this checkout), in
    sorted order: what a cache names or records so that a change of the code that made it
    shows."""
    root = root or Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for part in parts:
        where = root / part
        # a part is a folder (every source file under it) or one file
        files = [where] if where.is_file() else sorted(where.rglob("*"))
        for p in files:
            if p.is_file() and p.suffix in SOURCE_SUFFIXES:
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
    return h.hexdigest()


# What each forest artifact of ``f2f bench paper2`` is made by: the folders and files whose
# source its fingerprint (:func:`forest_fingerprint`) hashes. Every artifact flies the
# simulator (sim/forest, its MJCF, the camera faults of faults/, the situations drawn by
# datagen/forest_conditions.py) through datagen/forest_frames.py's flight and the layout's
# labels; the failure collector adds itself and the introspection detector it runs; the
# reactive controller (trained by DAgger flights) and the Fig. 8 flights add the learned
# parts they fly with (learn/forest: systems, introspection, policies, side features,
# reactive net, DAgger). Left out, as shared by every scene and recorded elsewhere: the
# config machinery (a changed default changes a dataset's job key), errors, GL and MuJoCo
# set-up (package versions and the renderer are file attributes), moving a model's bytes to a
# worker (f2f/shipped.py: the model's hash is in the job key), and bench/paper2's glue.
# tests/test_provenance_forest.py checks these cover every forest module each artifact's
# entry point imports.
_FOREST_FLIGHT = ("sim/forest", "assets/forest", "faults", "datagen/forest_conditions.py",
                  "datagen/forest_frames.py", "datagen/forest_layout.py")
FOREST_SOURCES: dict[str, tuple[str, ...]] = {
    "frames": _FOREST_FLIGHT,  # recorded flights (--preset introspection)
    "trajectory": _FOREST_FLIGHT,  # their trajectory labels, flown again
    "failures": (*_FOREST_FLIGHT, "datagen/forest_failures.py",
                 "learn/forest/introspection.py"),  # --preset failures / failures_gt
    # DAgger's controller and a Fig. 8 flight: the learned response's flight reads the
    # alarm's map features through datagen/forest_failures.py (alarm_map_features)
    "reactive": (*_FOREST_FLIGHT, "datagen/forest_failures.py", "learn/forest"),
    "flight": (*_FOREST_FLIGHT, "datagen/forest_failures.py", "learn/forest"),
}


@functools.cache
def forest_fingerprint(kind: str) -> str:
    """16 hex digits of :func:`source_digest` over ``FOREST_SOURCES[kind]`` (computed once
    per process): what a forest artifact records so that a later run can tell it was made by
    other code (:mod:`bench.paper2.pipeline` counts such *stale* artifacts)."""
    if kind not in FOREST_SOURCES:
        from f2f.errors import InvalidNameError

        raise InvalidNameError(f"unknown forest artifact {kind!r}; use one of "
                               f"{sorted(FOREST_SOURCES)}")
    return source_digest(FOREST_SOURCES[kind])[:16]


def git_commit() -> str:
    """The f2f source tree's commit (``+dirty`` when it has local changes), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=False).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty.strip() else "")


def scene_mjcf(spec: JobSpec) -> str:
    """The scene's MJCF.

    ``sim.panda.scene.scene_xml(cfg)`` (the compiled spec's XML) when the simulator provides
    it; otherwise the static MJCF of ``assets/panda`` that ``build_scene`` starts from (the
    objects it adds follow from the ``config`` attribute).
    """
    from sim.panda import scene

    to_xml = getattr(scene, "scene_xml", None)
    if to_xml is not None:
        return str(to_xml(spec.panda))
    from sim.panda import constants

    text = Path(constants.PANDA_XML).read_text()
    return (f"<!-- static MJCF {Path(constants.PANDA_XML).name}; sim.panda.scene.build_scene "
            "adds the cubes and cylinders from the config attribute -->\n" + text)


def file_attrs(spec: JobSpec, key_json: str) -> dict[str, Any]:
    config = config_document(spec)  # what f2f generate --print-config prints
    if hasattr(spec, "config_json"):  # a scene's spec with its own config and MJCF (forest)
        mjcf = getattr(spec, "mjcf")()  # noqa: B009
    else:
        mjcf = scene_mjcf(spec)
    return {
        layout.ATTR_SCHEMA: layout.SCHEMA_VERSION,
        layout.ATTR_N: spec.n,
        layout.ATTR_CONFIG: json.dumps(config, sort_keys=True),
        layout.ATTR_JOB_KEY: key_json,
        layout.ATTR_VERSIONS: json.dumps({**package_versions(), **renderer_info()},
                                         sort_keys=True),
        layout.ATTR_GIT: git_commit(),
        layout.ATTR_MJCF: mjcf,
        layout.ATTR_PRESET: spec.preset,
        layout.ATTR_SEED: spec.seed,
        layout.ATTR_SEED_RULE: SEED_RULE,
        layout.ATTR_CREATED: datetime.now(timezone.utc).isoformat(timespec="seconds"),
        **shard_attrs(spec),
    }


def shard_attrs(spec: JobSpec) -> dict[str, Any]:
    """What a shard (and the merged file) records of the code that made its rows: a scene's
    own source fingerprint (forest: ``ForestJobSpec.source_fingerprint``), where it has one."""
    fp = getattr(spec, "source_fingerprint", None)
    return {layout.ATTR_SOURCE: fp()} if fp is not None else {}


def recorded_source(path: Path) -> str | None:
    """The ``source_fingerprint`` attribute an HDF5 file (a dataset or a shard) recorded, as
    written (None: written before it was recorded)."""
    with h5py.File(path, "r") as f:
        fp = f.attrs.get(layout.ATTR_SOURCE)
    return None if fp is None else str(fp)


def merged_source(shards: list[str | None]) -> str:
    """A merged file's ``source_fingerprint`` from its shards' (None: a shard written before
    they were recorded, ``unknown``): theirs when they agree, else every one, sorted and
    comma-separated (a job resumed across a source change: never this checkout's alone)."""
    return ",".join(sorted({s or "unknown" for s in shards}))
