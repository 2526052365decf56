"""The registry of scenes, by name: every command that takes ``--scene`` reads it here.

``f2f generate`` and ``f2f view`` run the Panda color-match game; the forest quadrotor is
flown by ``f2f fly`` (its variants are named conditions, ``sim.forest.constants.CONDITIONS``).
"""

from __future__ import annotations

from sim.errors import InvalidNameError

SCENES: tuple[str, ...] = ("panda",)


def check_scene(name: str) -> str:
    """``name`` when it is a registered scene.

    Raises:
        InvalidNameError: an unknown scene; the message lists the scenes.
    """
    if name not in SCENES:
        raise InvalidNameError(f"unknown scene {name!r}; available scenes: {list(SCENES)}")
    return name
