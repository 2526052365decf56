"""learn.forest.side: the left-right statistics that fc7 (trained mirror-invariant) lacks, and
the WithSide policy that uses them, on a synthetic problem only the side can solve."""

from __future__ import annotations

import numpy as np
import pytest

from f2f.errors import InvalidParameterError
from learn.forest.data import FailureSet, FrameSet
from learn.forest.policies import SVMPair, WithSide, choose, expected_recovery
from learn.forest.side import SIDE_DIM, side_features

H, W = 60, 80  # the stored thumbnails' size


def _scenes(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, H, W, 3) grey images with random texture (clutter) on one half, and that half
    (0 left, 1 right)."""
    side = rng.integers(0, 2, n)
    img = np.full((n, H, W, 3), 128, np.uint8)
    for i in range(n):
        tex = rng.integers(0, 256, (H, W // 2, 1), dtype=np.uint8).repeat(3, axis=2)
        if side[i] == 0:
            img[i, :, : W // 2] = tex
        else:
            img[i, :, W // 2 :] = tex
    return img, side


def test_side_features_change_sign_under_mirroring() -> None:
    rng = np.random.default_rng(0)
    img, side = _scenes(12, rng)
    f = side_features(img)
    assert f.shape == (12, SIDE_DIM) and f.dtype == np.float32
    np.testing.assert_allclose(side_features(img[:, :, ::-1]), -f, atol=1e-6)
    # clutter on the left: more gradient energy on the left (positive), and vice versa
    assert (np.sign(f[:, 0]) == np.where(side == 0, 1.0, -1.0)).all()
    sym = np.concatenate([img[:, :, : W // 2], img[:, :, : W // 2][:, :, ::-1]], axis=2)
    np.testing.assert_allclose(side_features(sym), 0.0, atol=1e-6)
    with pytest.raises(InvalidParameterError, match="RGB thumbnails"):
        side_features(img[..., 0])


def _problem(n: int, rng: np.random.Generator) -> tuple[FailureSet, FrameSet]:
    """Clutter on the left: rotate_right (2) recovers 90 %, rotate_left (3) 10 %; on the
    right the reverse; translations 30 %. The response features ``x`` are mirror-invariant
    (the same distribution either side), so only the side statistics separate the two."""
    img, side = _scenes(n, rng)
    x = rng.normal(0, 1.0, (n, 8))
    p = np.full((n, 4), 0.3)
    p[:, 2] = np.where(side == 0, 0.9, 0.1)
    p[:, 3] = np.where(side == 0, 0.1, 0.9)
    rec = rng.random((n, 4)) < p
    fs = FailureSet(x, rec, np.arange(n) // 20, np.array(["synthetic"] * n),
                    rng.integers(0, 4, n), side_features(img))
    per = 2
    rows = np.repeat(np.arange(n), 4 * per)
    arms = np.tile(np.repeat(np.arange(4), per), n)
    noisy = np.clip(img[rows].astype(int) + rng.integers(-8, 9, img[rows].shape), 0, 255)
    frames = FrameSet(x[rows] + rng.normal(0, 0.3, (len(rows), 8)), rows, arms,
                      rec[rows, arms], side_features(noisy.astype(np.uint8)))
    return fs, frames


def test_with_side_solves_what_the_symmetric_features_cannot() -> None:
    rng = np.random.default_rng(1)
    train, frames = _problem(240, rng)
    test, _ = _problem(240, rng)
    oracle_side = np.where(test.side[:, 0] > 0, 2, 3)  # the free side's rotation
    symmetric = SVMPair(C=0.1).fit(train, frames)
    sided = WithSide(SVMPair(C=0.1)).fit(train, frames)
    r_sym = expected_recovery(symmetric, test).mean()
    r_side = expected_recovery(sided, test).mean()
    pick = np.argmax(sided.action_probs(test), axis=1)
    assert (pick == oracle_side).mean() >= 0.9
    assert r_side >= 0.8 and r_side >= r_sym + 0.2
    # the flight's use: features and side statistics of one alarm frame
    assert choose(sided, test.x[:5], test.side[:5]).tolist() == pick[:5].tolist()
    with pytest.raises(InvalidParameterError, match="left-right statistics"):
        choose(sided, test.x[:5])
