"""sim.forest.map_features: the vehicle-frame left/right statistics of its own obstacle map,
and learn.forest.policies.WithMap, the policies that use them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from f2f.errors import InvalidParameterError
from learn.forest.data import FailureSet, FrameSet
from learn.forest.policies import PerManeuver, SVMPair, WithMap, WithSide, choose, expected_recovery
from learn.forest.response_eval import MAP_CANDIDATES, candidates
from sim.forest.config import MapConfig
from sim.forest.map_features import (
    ANTISYMMETRIC,
    MAP_FEATURE_DIM,
    MAP_FEATURE_NAMES,
    WINDOW_HALF,
    map_features,
    map_features_window,
)
from sim.forest.obstacle_map import ObstacleMap

RES = 0.1
M = 100  # a (2M + 1)^2 window, the vehicle at the centre of cell (M, M)


def _window(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """A random log-odds window (occupied, free and unknown cells, a few outside the map),
    its origin, and a vehicle pose at the centre of its middle cell."""
    L = rng.choice([-3.0, -0.1, 0.0, 0.5, 1.5, 3.0], size=(2 * M + 1, 2 * M + 1)).astype(np.float32)
    outside = np.zeros(L.shape, bool)
    outside[:4] = True  # the fence below
    x0 = y0 = -(M + 0.5) * RES
    return L, outside, x0, y0, np.zeros(2)


def test_mirroring_about_the_heading_negates_the_antisymmetric_columns() -> None:
    rng = np.random.default_rng(0)
    L, outside, x0, y0, pos = _window(rng)
    f = map_features_window(L, outside, x0, y0, RES, pos, 0.0)
    g = map_features_window(L[::-1], outside[::-1], x0, y0, RES, pos, 0.0)
    assert f.shape == (MAP_FEATURE_DIM,) == (len(MAP_FEATURE_NAMES),) and f.dtype == np.float32
    assert np.abs(f[ANTISYMMETRIC]).max() > 0.01  # a random map is not symmetric
    np.testing.assert_array_equal(g[ANTISYMMETRIC], -f[ANTISYMMETRIC])
    np.testing.assert_allclose(g[ANTISYMMETRIC.stop:], f[ANTISYMMETRIC.stop:], atol=1e-6)
    # a map symmetric about the heading has no side
    sym = np.concatenate([L[: M + 1], L[:M][::-1]])
    so = np.concatenate([outside[: M + 1], outside[:M][::-1]])
    np.testing.assert_array_equal(
        map_features_window(sym, so, x0, y0, RES, pos, 0.0)[ANTISYMMETRIC], 0.0)


def test_a_wall_on_the_left_reads_as_occupied_left() -> None:
    L = np.full((2 * M + 1, 2 * M + 1), -3.0, np.float32)  # all known free
    wall = M + int(round(1.5 / RES))  # a wall 1.5 m left of the vehicle (rows are +y)
    L[wall : wall + 3] = 3.0
    outside = np.zeros(L.shape, bool)
    x0 = y0 = -(M + 0.5) * RES
    f = dict(zip(MAP_FEATURE_NAMES, map_features_window(L, outside, x0, y0, RES, np.zeros(2),
                                                        0.0)))
    assert f["occ_outer_left_minus_right"] > 0 and f["occ_inner_left_minus_right"] > 0
    assert f["hit_outer_left_minus_right"] < 0  # the left rays end sooner
    assert f["lateral_clearance_left_minus_right"] < 0
    assert f["unknown_inner_left_minus_right"] == 0.0 and f["unknown_forward"] == 0.0
    assert f["hit_forward"] == 1.0  # straight ahead runs free
    # facing the other way (heading pi) the same wall is on the right: the sign turns
    g = dict(zip(MAP_FEATURE_NAMES, map_features_window(L, outside, x0, y0, RES, np.zeros(2),
                                                        math.pi)))
    assert g["occ_outer_left_minus_right"] < 0 and g["lateral_clearance_left_minus_right"] > 0


def test_map_features_of_an_obstacle_map_are_its_window_features_and_deterministic() -> None:
    cfg = MapConfig()
    K = np.array([[200.0, 0, 160], [0, 200.0, 120], [0, 0, 1]])
    m = ObstacleMap(cfg, K, (-5.0, 40.0), (-12.0, 12.0), (0.8, 2.5))
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 20, 400), rng.uniform(-12, 12, 400),
                           rng.uniform(1.0, 2.0, 400)])
    m.integrate_points(pts, np.array([0.0, 0.0, 1.5]))
    pos, yaw = np.array([3.0, 1.0, 1.5]), 0.3
    f = map_features(m, pos, yaw)
    win, outside, x0, y0 = m.local(pos[:2], WINDOW_HALF)
    np.testing.assert_array_equal(f, map_features_window(win, outside, x0, y0, m.res, pos[:2],
                                                         yaw, cfg.occupied, cfg.known))
    np.testing.assert_array_equal(f, map_features(m, pos.copy(), yaw))
    assert np.isfinite(f).all() and not np.all(f == 0)
    # an empty map is unknown everywhere but at the fence: a 0 side difference near y = 0
    e = map_features(ObstacleMap(cfg, K, (-5.0, 40.0), (-12.0, 12.0), (0.8, 2.5)),
                     np.array([10.0, 0.0]), 0.0)
    np.testing.assert_allclose(e[ANTISYMMETRIC], 0.0, atol=1e-6)
    assert e[MAP_FEATURE_NAMES.index("unknown_forward")] == 1.0


def _map_problem(n: int, rng: np.random.Generator) -> tuple[FailureSet, FrameSet]:
    """Only the map tells: where its outer-left sector is more occupied, rotate_left (3)
    recovers 90 % and rotate_right (2) 10 %, else the reverse; translations 30 %. The
    response features and the side statistics are noise."""
    mp = rng.normal(0, 0.1, (n, MAP_FEATURE_DIM))
    left = rng.random(n) < 0.5
    j = MAP_FEATURE_NAMES.index("occ_outer_left_minus_right")
    mp[:, j] = np.where(left, 1.0, -1.0) * rng.uniform(0.1, 0.4, n)
    p = np.full((n, 4), 0.3)
    p[:, 3] = np.where(left, 0.9, 0.1)
    p[:, 2] = np.where(left, 0.1, 0.9)
    rec = rng.random((n, 4)) < p
    fs = FailureSet(rng.normal(0, 1, (n, 8)), rec, np.arange(n) // 20,
                    np.array(["synthetic"] * n), rng.integers(0, 4, n),
                    rng.normal(0, 1, (n, 4)), mp)
    rows = np.repeat(np.arange(n), 4)
    arms = np.tile(np.arange(4), n)
    frames = FrameSet(rng.normal(0, 1, (len(rows), 8)), rows, arms, rec[rows, arms],
                      rng.normal(0, 1, (len(rows), 4)))
    return fs, frames


def test_with_map_solves_what_the_image_features_cannot() -> None:
    rng = np.random.default_rng(2)
    train, frames = _map_problem(240, rng)
    test, _ = _map_problem(240, rng)
    truth = np.where(test.map[:, MAP_FEATURE_NAMES.index("occ_outer_left_minus_right")] > 0,
                     3, 2)
    image = WithSide(SVMPair(C=0.1)).fit(train, frames)
    alone = WithMap(PerManeuver(C=0.1), fc7=False, side=False).fit(train, frames)
    both = WithMap(SVMPair(C=0.1)).fit(train, frames)  # frames carry their failure's map
    r_image = expected_recovery(image, test).mean()
    for pol in (alone, both):
        pick = np.argmax(pol.action_probs(test), axis=1)
        assert (pick == truth).mean() >= 0.9
        assert expected_recovery(pol, test).mean() >= r_image + 0.2
        # the flight's use: one alarm's features, side statistics and map features
        assert choose(pol, test.x[:5], test.side[:5], test.map[:5]).tolist() == pick[:5].tolist()
    with pytest.raises(InvalidParameterError, match="obstacle-map features"):
        choose(alone, test.x[:5], test.side[:5])
    # a candidate only where every file has the map features
    assert not set(MAP_CANDIDATES) & set(candidates())
    assert set(MAP_CANDIDATES) <= set(candidates(with_map=True))
