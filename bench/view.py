"""Pictures of a Panda round so a person can see what happened (``f2f view``:
:mod:`bench.commands.view`).

The PNG shows the wrist image used for detection (with the target mask inset and the pick
and place points) beside the overview camera at the end of the round, with the outcome.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim.panda.config import DEFAULT_PROFILE

if TYPE_CHECKING:
    from sim.panda.episode import PandaSim

def _annotate(img: np.ndarray, text: str) -> np.ndarray:
    import cv2

    out = img.copy()
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
    return out


def _transform(blur: int = 0, noise: float = 0.0) -> Callable[..., np.ndarray] | None:
    """The detection-image fault of ``--blur`` then ``--noise`` (None: clean)."""
    import faults

    events = []
    if blur > 0:
        events.append(faults.FaultEvent("blur", {"k": int(blur)}))
    if noise > 0:
        events.append(faults.FaultEvent("gaussian_noise",
                                        {"sigma": float(noise), "mode": "uint8_wrap"}))
    return faults.FaultSchedule(events).as_transform() if events else None


def _sim(profile: str = DEFAULT_PROFILE) -> PandaSim:
    from sim.config import apply_overrides
    from sim.panda.config import PandaConfig, profile_overrides
    from sim.panda.episode import PandaSim

    return PandaSim(apply_overrides(PandaConfig(), profile_overrides(profile)))


def panda_png(seed: int, out: Path, blur: int = 0, noise: float = 0.0,
              profile: str = DEFAULT_PROFILE) -> str:
    """Write wrist | overview PNG of one round; returns the outcome name."""
    import cv2

    sim = _sim(profile)
    res = sim.run(seed, image_transform=_transform(blur, noise))
    wrist = res.faulty_rgb.copy()
    h, w = wrist.shape[:2]
    inset = cv2.resize(res.mask, (w // 4, h // 4), interpolation=cv2.INTER_AREA)
    wrist[: h // 4, w - w // 4 :] = inset
    for uv, col in ((res.pick_px, (255, 0, 255)), (res.place_px, (0, 255, 255))):
        if np.all(np.isfinite(uv)):
            cv2.drawMarker(
                wrist, (int(round(uv[0])), int(round(uv[1]))), col, cv2.MARKER_CROSS, 18, 2
            )
    over = sim.cameras.overview_rgb(sim.data)
    over = cv2.resize(over, (w, h)) if over.shape[:2] != (h, w) else over
    img = np.concatenate(
        [
            _annotate(wrist, f"wrist, seed {seed}, target {res.target_color}"),
            _annotate(over, f"end: {res.outcome.value}"),
        ],
        axis=1,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), img[..., ::-1])
    return res.outcome.value


def panda_mp4(seed: int, out: Path, fps: int = 30, blur: int = 0, noise: float = 0.0,
              profile: str = DEFAULT_PROFILE) -> str:
    """Write an MP4 of the round from the overview camera; returns the outcome name."""
    import imageio.v2 as imageio

    from sim._mujoco import mujoco

    sim = _sim(profile)
    res = sim.run(seed, image_transform=_transform(blur, noise))  # outcome; replay for frames
    sim.reset(seed)
    frames: list[np.ndarray] = []
    if len(res.waypoints):
        every = max(1, int(round(1.0 / (fps * sim.model.opt.timestep))))
        m, d = sim.model, sim.data
        counter = {"n": 0}

        def cb(model: mujoco.MjModel, data: mujoco.MjData) -> None:
            counter["n"] += 1
            if counter["n"] % every == 0:
                frames.append(
                    _annotate(sim.cameras.overview_rgb(d), f"seed {seed}: {res.outcome.value}")
                )

        mujoco.set_mjcb_control(cb)
        try:
            sim.executor.execute(
                d, res.waypoints, res.waypoint_times, res.gripper_commands, res.target_color
            )
        finally:
            mujoco.set_mjcb_control(None)
        del m
    else:
        frames = [
            _annotate(sim.cameras.overview_rgb(sim.data), f"seed {seed}: {res.outcome.value}")
        ] * fps
    out.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(str(out), fps=fps, macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)  # type: ignore[attr-defined]
    return res.outcome.value
