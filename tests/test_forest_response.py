"""Learned failure response: features, greedy L1 thinning, SVM+/SVM- with Platt scaling."""

from __future__ import annotations

import numpy as np

from learn.forest_response import FailureCase, ResponseModel, features, greedy_l1_subset
from sim.forest.constants import MANEUVERS


def test_greedy_l1_keeps_a_tenth_and_spreads():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(0, 0.01, (50, 5)), rng.normal(5, 0.01, (50, 5))])
    idx = greedy_l1_subset(X, 0.1)
    assert len(idx) == 10 and len(set(idx.tolist())) == 10
    assert (idx < 50).any() and (idx >= 50).any()  # both clusters represented


def _image(rng: np.random.Generator, side: int) -> np.ndarray:
    """A textured frame with a glare blob on the left (side 0) or the right (side 1)."""
    img = rng.integers(40, 120, (240, 320, 3), dtype=np.uint8)
    x0 = 0 if side == 0 else 200
    img[:, x0 : x0 + 120] = 250
    return img


def test_response_model_learns_which_way_to_turn():
    rng = np.random.default_rng(1)
    cases = []
    for k in range(40):
        side = k % 2
        # Glare on the left: rotating right (away) recovers; on the right: rotating left.
        ok = {m: False for m in MANEUVERS}
        ok["rotate_right" if side == 0 else "rotate_left"] = True
        ok["translate_left"] = bool(rng.random() < 0.3)
        cases.append(FailureCase([_image(rng, side) for _ in range(10)], ok, "glare", k))
    model = ResponseModel().fit(cases[:30])
    assert features(cases[0].images[0]).ndim == 1
    for c in cases[30:]:
        assert c.recovered[model.choose(c.images[0])]


def test_model_pickled_under_the_old_module_path_still_loads(tmp_path):
    """Models saved when the response lived in sim.forest.response still load as policies."""
    import pickle

    from learn.forest_response import load_policy

    rng = np.random.default_rng(2)
    cases = []
    for k in range(12):
        ok = {m: m == ("rotate_right" if k % 2 == 0 else "rotate_left") for m in MANEUVERS}
        cases.append(FailureCase([_image(rng, k % 2) for _ in range(4)], ok, "glare", k))
    model = ResponseModel().fit(cases)
    old = pickle.dumps(model, protocol=0).replace(b"learn.forest_response",
                                                  b"sim.forest.response")
    assert b"sim.forest.response" in old
    (tmp_path / "old.pkl").write_bytes(old)
    policy = load_policy(tmp_path / "old.pkl")

    class _Obs:
        image = cases[0].images[0]

    assert policy(None, _Obs()) == model.choose(cases[0].images[0])
