"""MJCF assets authored in this project (no downloads at run time)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent


def path(*parts: str) -> Path:
    """Absolute path of an asset file, e.g. ``assets.path("panda", "panda.xml")``."""
    p = ROOT.joinpath(*parts)
    if not p.exists():
        available = sorted(str(q.relative_to(ROOT)) for q in ROOT.rglob("*.xml"))
        raise FileNotFoundError(f"asset {'/'.join(parts)!r} not found; available: {available}")
    return p
