"""The layers stay layered: ``faults`` and ``sim`` are leaves, importing them is cheap, and
every top-level package resolves inside this project (not a user's package of that name)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("f2f", "sim", "assets", "faults", "datagen", "learn", "bench")
# What each layer may import of the others (the root error kernel f2f is open to all).
ALLOWED = {
    "f2f": set(),
    "faults": {"f2f"},
    "sim": {"f2f", "assets"},
}


def _imports(path: Path) -> set[str]:
    """Top-level package names imported anywhere in ``path`` (functions included)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_layer_imports_nothing_above_it(layer: str) -> None:
    bad = []
    for path in sorted((ROOT / layer).rglob("*.py")):
        for pkg in sorted(_imports(path) & set(PACKAGES) - {layer} - ALLOWED[layer]):
            bad.append(f"{path.relative_to(ROOT)} imports {pkg}")
    assert not bad, "\n".join(bad)


def _loaded_by(code: str) -> tuple[set[str], str]:
    """Top-level modules loaded by ``code`` in a fresh interpreter (MUJOCO_GL unset), and
    the shared libraries it mapped (Linux; "" elsewhere)."""
    probe = (f"{code}\nimport sys, os\n"
             "print('@@mods', ' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
             "p = '/proc/self/maps'\nprint(open(p).read() if os.path.exists(p) else '')")
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env,
                       check=True, timeout=120, cwd=ROOT)
    _, _, tail = p.stdout.partition("@@mods ")
    first, _, maps = tail.partition("\n")
    return set(first.split()), maps


GL_LIBS = ("libEGL", "libOSMesa", "libGL.", "libGLX")


def test_import_faults_loads_no_mujoco_and_no_gl() -> None:
    mods, maps = _loaded_by("import faults")
    assert not mods & {"mujoco", "OpenGL", "sim", "datagen", "learn", "bench", "ompl", "mink"}
    assert not [lib for lib in GL_LIBS if lib in maps]


def test_import_sim_probes_no_gl() -> None:
    mods, maps = _loaded_by("import sim, sim.errors, sim.config")
    assert "mujoco" not in mods and not [lib for lib in GL_LIBS if lib in maps]


def _origins(cwd: Path, extra_path: str = "") -> dict[str, Path]:
    """Where each top-level package is imported from, in a fresh interpreter run in ``cwd``."""
    env = dict(os.environ)
    if extra_path:
        env["PYTHONPATH"] = extra_path
    code = ("import importlib\n"
            f"for p in {PACKAGES!r}: print(importlib.import_module(p).__file__)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       check=True, timeout=120, cwd=cwd)
    return dict(zip(PACKAGES, (Path(x).resolve() for x in p.stdout.split("\n") if x)))


def test_every_package_resolves_inside_the_project(tmp_path: Path) -> None:
    """Run from elsewhere, ``import sim`` (``bench``...) is this project's package, not a
    same-named package of the user's environment."""
    for pkg, origin in _origins(tmp_path).items():
        assert origin.is_relative_to(ROOT / pkg), f"{pkg} imports from {origin}"


def test_shadowing_is_detected(tmp_path: Path) -> None:
    """The check above can fail: a user's own ``sim`` earlier on the path shadows ours."""
    (tmp_path / "shadow" / "sim").mkdir(parents=True)
    (tmp_path / "shadow" / "sim" / "__init__.py").write_text("")
    origins = _origins(tmp_path, extra_path=str(tmp_path / "shadow"))
    assert not origins["sim"].is_relative_to(ROOT)


def test_argument_parsing_lives_in_the_commands() -> None:
    """Only the command line (bench/cli.py, bench/commands/) and the benchmark scripts it
    runs (``f2f bench NAME``: bench/bench_*.py, bench/table*.py) import argparse."""
    bad = []
    for pkg in ("f2f", "sim", "faults", "datagen", "learn", "bench"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if rel.parts[:2] == ("bench", "commands") or rel.as_posix() == "bench/cli.py":
                continue
            if rel.parts[0] == "bench" and rel.name.startswith(("bench_", "table")):
                continue
            if "argparse" in _imports(path):
                bad.append(str(rel))
    assert not bad, f"argparse outside bench/commands: {bad}"


def test_top_level_help_imports_no_command() -> None:
    mods, _ = _loaded_by("from bench.cli import main; main([])")
    assert not mods & {"torch", "mujoco", "h5py", "ompl", "cv2", "sim", "datagen", "learn"}


def test_layout_and_validate_load_no_mujoco_and_no_ompl(tmp_path: Path) -> None:
    heavy = {"mujoco", "ompl", "mink", "torch"}
    mods, _ = _loaded_by("import datagen.layout")
    assert not mods & heavy
    missing = str(tmp_path / "x.h5")
    mods, _ = _loaded_by(f"from bench.cli import main; main(['validate', {missing!r}])")
    assert "datagen" in mods and not mods & heavy


def test_readme_layout_table_matches_the_code() -> None:
    """README's Layout table lists exactly the top-level folders, and names existing files."""
    import re

    text = (ROOT / "README.md").read_text()
    section = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    folders = set(re.findall(r"^\| `([a-z0-9_]+)/` \|", section, flags=re.M))
    assert folders == {*PACKAGES, "docs"}, folders ^ {*PACKAGES, "docs"}
    for path in re.findall(r"`((?:f2f|sim|faults|datagen|learn|bench)/[a-z0-9_/]+\.py)`", section):
        assert (ROOT / path).is_file(), path
    for name in re.findall(r"^\| `f2f (\w+)", section, flags=re.M):
        assert (ROOT / "bench" / "commands" / f"{name}.py").is_file(), name
