"""Faults from other distributions: the ``f2f.faults`` entry-point group, discovered lazily."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from plugin_dist import make_dist, smear_dist

PROBE = r"""
import json, sys
import numpy as np
import faults
lazy = "f2f_test_smear" not in sys.modules
faults.spec("blur")  # a built-in name never scans the entry points
lazy_after_builtin = "f2f_test_smear" not in sys.modules
names = faults.names()
img = np.zeros((8, 16, 3), np.uint8); img[:, 8] = 255
out = faults.apply(img, "test_smear", k=3)
from datagen.presets import get_preset
draw = get_preset("test_smear").draw(np.random.default_rng(0))
print(json.dumps({"lazy": lazy, "lazy_after_builtin": lazy_after_builtin, "names": names,
                  "row": out[0, :, 0].tolist(), "draw": [draw.fault, draw.params]}))
"""


def _run(code: str, path: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(path), *sys.path]))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120, check=False)


def test_entry_point_fault_is_listed_applied_and_gets_a_preset(tmp_path: Path) -> None:
    r = _run(PROBE, smear_dist(tmp_path))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["lazy"] and out["lazy_after_builtin"]
    assert "test_smear" in out["names"] and out["names"][:2] == ["blur", "gaussian_noise"]
    assert out["row"][6:11] == [0, 85, 85, 85, 0]  # a 3x3 box over a vertical line
    assert out["draw"][0] == "test_smear" and 1 <= out["draw"][1]["k"] <= 200


def test_broken_plugin_is_one_line_error_naming_the_distribution(tmp_path: Path) -> None:
    make_dist(tmp_path, "f2f-broken", {"f2f_broken": "raise ImportError('no cv3')\n"},
              {"f2f.faults": {"broken": "f2f_broken:SPEC"}})
    r = _run("import faults\ntry:\n    faults.names()\nexcept faults.FaultPluginError as e:\n"
             "    print(e)\n", tmp_path)
    assert r.returncode == 0, r.stderr
    msg = r.stdout.strip()
    assert "\n" not in msg and "f2f-broken 0.1" in msg and "no cv3" in msg and "uninstall" in msg


def test_plugin_that_is_not_a_fault_spec_is_refused(tmp_path: Path) -> None:
    make_dist(tmp_path, "f2f-wrong", {"f2f_wrong": "SPEC = 3\n"},
              {"f2f.faults": {"wrong": "f2f_wrong:SPEC"}})
    r = _run("import faults\ntry:\n    faults.spec('wrong')\nexcept faults.FaultPluginError as e:\n"
             "    print(e)\n", tmp_path)
    assert r.returncode == 0, r.stderr
    assert "must be a faults.FaultSpec" in r.stdout
