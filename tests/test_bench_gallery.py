"""The fault gallery draws one tile per registered fault, each different from the clean one."""

import numpy as np

import faults
from bench.bench_gallery import gallery


def test_gallery_has_a_tile_per_fault():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    grid = gallery(rgb, severity=3, cols=6, tile_w=64)
    n = len(faults.names()) + 1
    rows = -(-n // 6)
    assert grid.shape == (rows * 48, 6 * 64, 3) and grid.dtype == np.uint8
    clean = grid[22:48, 0:64]
    dropped = grid[
        (n - 1) // 6 * 48 + 22 : (n - 1) // 6 * 48 + 48, (n - 1) % 6 * 64 : (n - 1) % 6 * 64 + 64
    ]
    assert clean.std() > 10 and dropped.max() == 0  # the last tile is the dropped (black) frame
