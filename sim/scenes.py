"""The registry of scenes, by name: every command that takes ``--scene`` reads it here.

``f2f generate`` runs both: the Panda color-match game, and the forest quadrotor's
recorded flights and failures (its variants are named conditions,
``sim.forest.constants.CONDITIONS``, flown by ``f2f fly``); ``f2f view`` draws the Panda
scene (:data:`VIEWABLE`).
"""

from __future__ import annotations

from sim.errors import InvalidNameError

SCENES: tuple[str, ...] = ("panda", "forest")
VIEWABLE: tuple[str, ...] = ("panda",)  # f2f view; the forest's pictures come from f2f fly


def check_scene(name: str, among: tuple[str, ...] = SCENES) -> str:
    """``name`` when it is a registered scene (of ``among``, a command's subset).

    Raises:
        InvalidNameError: an unknown scene; the message lists the scenes.
    """
    if name not in among:
        hint = ("; the forest's video comes from `f2f fly --out DIR` (flight.mp4)"
                if name == "forest" else "")
        raise InvalidNameError(f"unknown scene {name!r}; available scenes: {list(among)}{hint}")
    return name
