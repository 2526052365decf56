"""A job's configuration as a document: what ``f2f generate --print-config`` prints, what
every dataset stores in its ``config`` attribute, and what ``f2f generate --config FILE``
reads back (a JSON or TOML file of that form, or an existing dataset's attribute).

The document is ``{"job": {...}, "panda": {...}}`` for the Panda scene and
``{"job": {...}, "forest": {...}}`` for the forest: ``job`` holds the options of
``f2f generate`` (scene, preset, n, seed, wmax, compression, counterfactual; the forest's
own), the other section the whole scene configuration (:func:`sim.config.to_dict`).
Every key is checked: an unknown one is an error naming the valid keys.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from datagen import layout
from datagen.errors import DatasetError
from f2f.errors import InvalidParameterError
from sim.config import from_dict, to_dict

__all__ = [
    "JOB_KEYS", "check_document", "config_document", "load_config", "scene_config",
]

# The job options a document may set, per scene (the stored documents also hold the
# schema version, and the forest's the introspection model's hash and detector sizes).
JOB_KEYS: dict[str, tuple[str, ...]] = {
    "panda": ("scene", "preset", "n", "seed", "wmax", "compression", "counterfactual",
              "schema_version"),
    "forest": ("scene", "preset", "n", "seed", "compression", "schema_version",
               "introspection_sha256", "detector_dims", "labels"),
}


def config_document(spec: Any) -> dict[str, Any]:
    """The configuration document of a job spec (stored as the file's ``config``)."""
    if hasattr(spec, "config_json"):  # a scene's spec with its own config (forest)
        return dict(spec.config_json())
    return {"job": {k: v for k, v in spec.key().items() if k != "panda"},
            "panda": to_dict(spec.panda)}


def _read(path: Path) -> Any:
    """The document in ``path``: a dataset's ``config`` attribute, TOML or JSON."""
    import h5py

    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as f:
                raw = f.attrs.get(layout.ATTR_CONFIG)
        except OSError as e:
            raise DatasetError(f"--config {path}: cannot be opened as HDF5 ({e}); the file is "
                               "corrupt: name another dataset or a TOML/JSON file") from None
        if raw is None:
            raise DatasetError(f"--config {path}: the file has no 'config' attribute; it is not "
                               "an f2f dataset")
        text = raw.decode() if isinstance(raw, bytes) else str(raw)
        try:
            return json.loads(text)
        except json.JSONDecodeError as e:
            raise DatasetError(f"--config {path}: its 'config' attribute is not JSON ({e}); "
                               "the file is damaged") from None
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise InvalidParameterError(f"--config {path}: cannot read it as text ({e}); give a "
                                    "TOML or JSON file or an f2f dataset") from None
    if path.suffix.lower() == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            import tomli as tomllib  # type: ignore[no-redef]
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise InvalidParameterError(f"--config {path}: not valid TOML ({e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InvalidParameterError(
            f"--config {path}: not valid JSON ({e}); name a .toml, .json or .h5 file"
        ) from None


def load_config(path: str | Path) -> dict[str, Any]:
    """The checked configuration document in ``path`` (see the module docstring).

    Raises:
        InvalidParameterError: not JSON/TOML, not an object, an unknown section or job key,
            a schema version this f2f does not write.
        DatasetError: an HDF5 file without a readable ``config`` attribute.
    """
    path = Path(path)
    return check_document(_read(path), f"--config {path}")


def check_document(doc: Any, where: str) -> dict[str, Any]:
    """``doc`` checked as a configuration document (``where`` names it in errors)."""
    path = where.removeprefix("--config ")
    if not isinstance(doc, dict):
        raise InvalidParameterError(f"--config {path}: expected a table/object with 'job' and "
                                    f"a scene section, got {type(doc).__name__}")
    job = doc.get("job", {})
    if not isinstance(job, dict):
        raise InvalidParameterError(f"--config {path}: 'job' must be a table of options")
    scene = str(job.get("scene", "forest" if "forest" in doc else "panda"))
    if scene not in JOB_KEYS:
        raise InvalidParameterError(f"--config {path}: unknown scene {scene!r}; valid: "
                                    f"{sorted(JOB_KEYS)}")
    unknown = sorted(set(doc) - {"job", scene})
    if unknown:
        raise InvalidParameterError(f"--config {path}: unknown config key(s) {unknown}; valid "
                                    f"top-level keys for scene {scene!r}: ['job', '{scene}']")
    unknown = sorted(set(job) - set(JOB_KEYS[scene]))
    if unknown:
        raise InvalidParameterError(f"--config {path}: unknown config key(s) job.{unknown}; "
                                    f"valid: {sorted(JOB_KEYS[scene])}")
    version = job.get("schema_version", layout.SCHEMA_VERSION)
    if version != layout.SCHEMA_VERSION:
        raise InvalidParameterError(f"--config {path}: schema_version {version!r}; this f2f "
                                    f"writes {layout.SCHEMA_VERSION}: drop the key or use the "
                                    "f2f that wrote it")
    section = doc.get(scene, {})
    if not isinstance(section, dict):
        raise InvalidParameterError(f"--config {path}: '{scene}' must be a table of fields")
    return {"job": {**job, "scene": scene}, scene: section}


def scene_config(doc: dict[str, Any], cls: type, where: str) -> Any:
    """The scene section of ``doc`` as an instance of ``cls`` (missing fields: defaults)."""
    scene = doc["job"]["scene"]
    try:
        return from_dict(cls, doc[scene])
    except InvalidParameterError as e:
        raise InvalidParameterError(f"--config {where}: {scene}: {e}") from None
