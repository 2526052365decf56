"""Render a scene and its episode so a person can see what happened.

Examples::

    f2f view --scene panda --seed 0 --out panda.png    # wrist (look pose) | overview, labeled
    f2f view --scene panda --seed 3 --out panda.mp4    # the episode from the overview camera
    f2f view --scene panda --seed 3 --out blur.png --blur 60

The PNG shows the wrist image used for detection (with the target mask inset and the pick
and place points) beside the overview camera at the end of the round, with the outcome.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from sim.errors import InvalidNameError, InvalidParameterError

log = logging.getLogger(__name__)
SCENES = ("panda",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="panda", help=f"scene name, one of {SCENES}")
    parser.add_argument("--seed", type=int, default=0, help="sample seed (layout, target, planner)")
    parser.add_argument("--out", required=True, help="output file: .png (stills) or .mp4 (episode)")
    parser.add_argument("--blur", type=int, default=0, help="box-blur the detection image, K px")
    parser.add_argument("--fps", type=int, default=30, help="MP4 frame rate")


def _annotate(img: np.ndarray, text: str) -> np.ndarray:
    import cv2

    out = img.copy()
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
    return out


def panda_png(seed: int, out: Path, blur: int = 0) -> str:
    """Write wrist | overview PNG of one round; returns the outcome name."""
    import cv2

    from sim.panda.episode import PandaSim

    tf = None
    if blur > 0:
        k = int(blur)

        def tf(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            return np.asarray(cv2.blur(rgb, (k, k)))

    sim = PandaSim()
    res = sim.run(seed, image_transform=tf)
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


def panda_mp4(seed: int, out: Path, fps: int = 30, blur: int = 0) -> str:
    """Write an MP4 of the round from the overview camera; returns the outcome name."""
    import cv2
    import imageio.v2 as imageio
    import mujoco

    from sim.panda.episode import PandaSim

    sim = PandaSim()
    tf = None
    if blur > 0:
        k = int(blur)

        def tf(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            return np.asarray(cv2.blur(rgb, (k, k)))

    res = sim.run(seed, image_transform=tf)  # the outcome; then replay for frames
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


def main(args: argparse.Namespace) -> int:
    if args.scene not in SCENES:
        raise InvalidNameError(f"Unknown scene {args.scene!r}; available: {', '.join(SCENES)}.")
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix == ".png":
        outcome = panda_png(args.seed, out, args.blur)
    elif suffix == ".mp4":
        outcome = panda_mp4(args.seed, out, args.fps, args.blur)
    else:
        raise InvalidParameterError(f"--out must end in .png or .mp4, got {out.name!r}.")
    log.info("seed %d: %s -> %s", args.seed, outcome, out)
    return 0
