"""The source fingerprints of the forest artifacts (datagen.provenance.FOREST_SOURCES): what
each covers, that it changes with the bytes it hashes, and that forest files record theirs
(and Panda files gain no attribute)."""

from __future__ import annotations

import ast
import hashlib
from pathlib import Path

import pytest

from datagen import provenance
from datagen.provenance import FOREST_SOURCES, forest_fingerprint, source_digest

ROOT = Path(provenance.__file__).resolve().parents[1]
PACKAGES = {"sim", "datagen", "learn", "faults", "f2f", "bench", "assets"}
# What each artifact's code is entered by (the functions that make it)
ENTRIES = {
    "frames": ("datagen.forest_frames",),  # fly_frames
    "trajectory": ("datagen.forest_frames",),  # trajectory_labels
    "failures": ("datagen.forest_failures", "learn.forest.introspection"),  # + its detector
    "reactive": ("learn.forest.systems", "learn.forest.reactive", "learn.forest.dagger"),
    "flight": ("learn.forest.systems", "learn.forest.introspection", "learn.forest.policies",
               "learn.forest.side", "learn.forest.reactive"),
}
# Shared by every scene, not fingerprinted (FOREST_SOURCES' comment says why)
GENERIC = {"assets", "sim", "sim._mujoco", "sim.config", "sim.errors", "sim.gl",
           "sim.panda.constants", "sim.panda.types", "datagen.errors", "datagen.layout",
           "f2f.errors", "f2f.shipped", "learn.errors", "learn.metrics"}


def _file(module: str) -> Path | None:
    p = ROOT / Path(*module.split("."))
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


def _imports(module: str) -> set[str]:
    """The repository modules ``module`` imports anywhere (also inside functions): the
    module named, not the packages above it (their ``__init__`` re-exports)."""
    path = _file(module)
    assert path is not None, module
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            subs = {f"{node.module}.{a.name}" for a in node.names
                    if _file(f"{node.module}.{a.name}")}
            out |= subs or {node.module}
    return {m for m in out if m.split(".")[0] in PACKAGES and _file(m)}


def _closure(entries: tuple[str, ...]) -> set[str]:
    seen: set[str] = set()
    todo = list(entries)
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += sorted(_imports(m) - seen)
    return seen


@pytest.mark.parametrize("kind", sorted(ENTRIES))
def test_each_fingerprint_covers_every_forest_module_its_artifact_runs(kind: str) -> None:
    """A forest module that an artifact's code imports (directly or not) is in its
    fingerprint, or is one of the shared GENERIC ones: adding an import of another module
    fails here until FOREST_SOURCES (and docs/paper2.md) say whether it counts."""
    parts = FOREST_SOURCES[kind]
    missing = []
    for m in sorted(_closure(ENTRIES[kind])):
        path = _file(m)
        assert path is not None
        rel = path.relative_to(ROOT).as_posix()
        if m not in GENERIC and not any(rel == p or rel.startswith(p + "/") for p in parts):
            missing.append(rel)
    assert missing == []
    # the simulator's MJCF is hashed with the code (not a module)
    assert "assets/forest" in parts and "sim/forest" in parts


def test_a_part_is_a_folder_or_a_file_and_the_digest_follows_its_bytes(tmp_path: Path) -> None:
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "a.py").write_text("x = 1\n")
    (tmp_path / "pkg" / "sub" / "m.xml").write_text("<mujoco/>")
    (tmp_path / "pkg" / "notes.txt").write_text("not source")
    (tmp_path / "one.py").write_text("y = 2\n")
    folder = source_digest(("pkg",), tmp_path)
    # a folder hashes each source file's path and bytes in sorted order (paper1's digest
    # of folders keeps its value)
    h = hashlib.sha256()
    for rel in ("pkg/a.py", "pkg/sub/m.xml"):
        h.update(rel.encode())
        h.update((tmp_path / rel).read_bytes())
    assert folder == h.hexdigest()
    both = source_digest(("pkg", "one.py"), tmp_path)
    assert both != folder  # a file part counts (it used to hash nothing)
    (tmp_path / "pkg" / "notes.txt").write_text("changed")  # not a source suffix
    assert source_digest(("pkg", "one.py"), tmp_path) == both
    (tmp_path / "one.py").write_text("y = 3\n")
    assert source_digest(("pkg", "one.py"), tmp_path) != both


def test_forest_fingerprints_by_kind() -> None:
    from f2f.errors import InvalidNameError

    fps = {k: forest_fingerprint(k) for k in FOREST_SOURCES}
    assert all(len(v) == 16 and int(v, 16) >= 0 for v in fps.values())
    assert fps["frames"] == fps["trajectory"]  # the same flight code
    assert len({fps["frames"], fps["failures"], fps["flight"]}) == 3
    assert forest_fingerprint("flight") is fps["flight"]  # once per process
    with pytest.raises(InvalidNameError, match="use one of"):
        forest_fingerprint("nope")


def test_forest_files_record_their_source_and_panda_files_are_unchanged() -> None:
    from datagen.forest_jobs import make_forest_spec
    from datagen.layout import ATTR_SOURCE
    from datagen.sample import make_spec

    frames = make_forest_spec(preset="introspection", n=1, seed=0)
    gt = make_forest_spec(preset="failures_gt", n=1, seed=0)
    assert provenance.file_attrs(frames, "k")[ATTR_SOURCE] == forest_fingerprint("frames")
    assert provenance.file_attrs(gt, "k")[ATTR_SOURCE] == forest_fingerprint("failures")
    panda = make_spec(scene="panda", preset="blur", n=1, seed=0)
    assert ATTR_SOURCE not in provenance.file_attrs(panda, "k")
