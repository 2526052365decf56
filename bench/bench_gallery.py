"""A picture of every camera fault on a real wrist image (one tile per fault).

Examples::

    f2f bench gallery --out docs/faults.png              # severity 3, seed 0
    f2f bench gallery --severity 5 --seed 4 --out sev5.png

The first tile is the clean wrist image of the Panda scene at the look pose; each other
tile is that frame through ``faults.apply`` with ``faults.params_for(name, severity)``
(``frozen_frame`` shows the frame it holds, here the same one).
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import cv2
import numpy as np

from f2f.errors import InvalidParameterError

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="output PNG")
    parser.add_argument("--severity", type=int, default=3, choices=range(1, 6))
    parser.add_argument("--seed", type=int, default=0, help="scene seed (layout)")
    parser.add_argument("--cols", type=int, default=6, help="tiles per row")
    parser.add_argument("--tile-width", type=int, default=320, help="tile width [px]")


def gallery(rgb: np.ndarray, severity: int, cols: int, tile_w: int) -> np.ndarray:
    """(rows*h, cols*w, 3) uint8 grid: the clean frame, then every fault at ``severity``."""
    import faults

    tiles = [("clean", rgb)]
    for i, name in enumerate(faults.names()):
        params = faults.params_for(name, severity)
        out = faults.apply(rgb, name, rng=np.random.default_rng([severity, i]), **params)
        tiles.append((name, out))
    h = int(round(rgb.shape[0] * tile_w / rgb.shape[1]))
    rows = math.ceil(len(tiles) / cols)
    grid = np.full((rows * h, cols * tile_w, 3), 255, np.uint8)
    for j, (name, img) in enumerate(tiles):
        t = cv2.resize(img, (tile_w, h), interpolation=cv2.INTER_AREA)
        cv2.rectangle(t, (0, 0), (tile_w, 22), (0, 0, 0), -1)
        cv2.putText(
            t, name, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        r, c = divmod(j, cols)
        grid[r * h : (r + 1) * h, c * tile_w : (c + 1) * tile_w] = t
    return grid


def main(args: argparse.Namespace) -> int:
    from sim.panda import PandaSim

    psim = PandaSim()
    psim.reset(args.seed)
    rgb = psim.cameras.wrist_rgb(psim.data)
    grid = gallery(rgb, args.severity, args.cols, args.tile_width)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(args.out, cv2.cvtColor(grid, cv2.COLOR_RGB2BGR),
                       [cv2.IMWRITE_PNG_COMPRESSION, 9]):  # OpenCV reports a failure by False
        raise InvalidParameterError(f"--out {args.out}: OpenCV could not write it as PNG")
    import faults

    n = len(faults.names())
    log.info("wrote %s (%d faults at severity %d)", args.out, n, args.severity)
    print(args.out)
    return 0
