"""docs/envs.md's random-policy scripts run as they are written (issue 18: "a short
random-policy script for each is in docs"): every ```python block of its "Random-policy
scripts" section, extracted and run in a fresh interpreter."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnasium")
DOC = Path(__file__).resolve().parent.parent / "docs" / "envs.md"


def _scripts() -> list[str]:
    text = DOC.read_text()
    start = text.index("## Random-policy scripts")
    end = text.index("\n## ", start + 1)
    return re.findall(r"```python\n(.*?)```", text[start:end], flags=re.S)


def test_the_section_has_a_script_per_environment() -> None:
    scripts = _scripts()
    joined = "\n".join(scripts)
    for env_id in ("f2f/ColorMatchDecision-v0", "f2f/ColorMatchMonitor-v0",
                   "f2f/ForestFlight-v0", 'dmc.load("panda", "monitor"',
                   'dmc.load("forest", "flight"'):
        assert env_id in joined, env_id
    assert all("action_space.sample()" in s or "rng." in s for s in scripts)


@pytest.mark.slow
@pytest.mark.parametrize("k", range(4))
def test_random_policy_script_runs(k: int, tmp_path: Path) -> None:
    scripts = _scripts()
    assert len(scripts) == 4
    if "dm_control" in scripts[k]:
        pytest.importorskip("dm_control")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "PYTHONPATH": str(DOC.parent.parent)}
    r = subprocess.run([sys.executable, "-c", scripts[k]], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=900, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip(), "a script prints what it did"
