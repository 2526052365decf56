"""Build a tiny installed-looking distribution on disk for plugin tests.

``make_dist(root, "f2f-test-smear", {"f2f_test_smear": SOURCE}, {"f2f.faults": {...}})`` writes
the module(s) and a ``<name>-<version>.dist-info`` folder (METADATA, entry_points.txt) under
``root``; with ``root`` on ``sys.path`` (or ``PYTHONPATH``), ``importlib.metadata`` sees the
distribution and its entry points exactly as it sees one installed by pip.
"""

from __future__ import annotations

from pathlib import Path


def make_dist(root: Path, name: str, modules: dict[str, str],
              entry_points: dict[str, dict[str, str]], version: str = "0.1") -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for mod, source in modules.items():
        (root / f"{mod}.py").write_text(source)
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = []
    for group, eps in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{k} = {v}" for k, v in eps.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return root


# A user's fault: a square smear (box filter) of ``k * STRENGTH`` px; STRENGTH is the knob a
# test turns to make the "same" fault stronger.
SMEAR_SOURCE = '''
import cv2
import numpy as np
from faults import FaultSpec, Param

STRENGTH = {strength}


def _smear(image, params, rng):
    k = max(1, int(round(params["k"] * STRENGTH)))
    return cv2.blur(image, (k, k))


SMEAR = FaultSpec(
    name="test_smear", family="blur", fn=_smear, random=False,
    summary="square box smear of k * STRENGTH px (a test plugin)",
    params=(Param("k", "int", 9, "smear width [px]: =U{{1..99}}", low=1, high=200,
                  sample=(1, 99)),),
    severity=tuple({{"k": k}} for k in (10, 25, 40, 60, 80)),
)
'''


def smear_dist(root: Path, strength: float = 1.0) -> Path:
    """The test_smear fault plugin as an installed distribution under ``root``."""
    return make_dist(root, "f2f-test-smear", {"f2f_test_smear": SMEAR_SOURCE.format(
        strength=strength)}, {"f2f.faults": {"test_smear": "f2f_test_smear:SMEAR"}})
