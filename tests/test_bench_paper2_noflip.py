"""bench.paper2.noflip: the response features of an introspection net trained without
mirroring, and the side sub-problem measured on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.paper2 import data as D
from bench.paper2.noflip import SIDE_SETS, all_candidates, side_auc
from bench.paper2.scales import get_scale
from learn.forest.data import FailureSet, FrameSet
from sim.forest.constants import MANEUVERS


def _frames_file(tmp_path: Path) -> D.DataFile:
    # the medium scale's training flights, by the name the pipeline gives them
    return D.DataFile("frames_train", "introspection", 1601, 32,
                      tmp_path / "forest_introspection_n32_s1601_8079416476aa.h5",
                      "8079416476aa", True, 0.0)


def test_the_noflip_net_is_its_own_file_and_the_collection_model_keeps_its_name(
        tmp_path: Path) -> None:
    sc, ft = get_scale("medium"), _frames_file(tmp_path)
    # the 21 medium failure chunks are keyed by this model: its name must not move
    assert D.introspector_path(sc, ft, tmp_path).name == "introspection_5438afe15e7f.pt"
    assert D.intro_configs(sc)[1].flip is True
    assert D.intro_configs(sc, flip=False)[1].flip is False
    other = D.introspector_path(sc, ft, tmp_path, flip=False)
    assert other != D.introspector_path(sc, ft, tmp_path) and other.parent == tmp_path


def test_the_candidates_are_the_pipelines_plus_two_on_the_new_features() -> None:
    from learn.forest.response_eval import candidates

    c = all_candidates()
    assert {n for n, (v, _) in c.items() if v == "fc7"} == set(candidates())
    assert {n for n, (v, _) in c.items() if v == "fc7_noflip"} == {
        "svm_pair_noflip", "svm_pair_noflip_side"}


def _sets(n: int, rng: np.random.Generator) -> dict[str, tuple[FailureSet, FrameSet]]:
    """Failures whose better rotation is the free side ``s``: the collection's fc7 is
    mirror-invariant noise, the noflip fc7 carries ``s`` in one column, the side statistics
    carry it weakly."""
    left, right = MANEUVERS.index("rotate_left"), MANEUVERS.index("rotate_right")
    s = rng.integers(0, 2, n)
    rec = rng.random((n, 4)) < 0.4
    rec[:, left], rec[:, right] = s == 1, s == 0
    x = rng.normal(0, 1, (n, 8))
    xn = rng.normal(0, 1, (n, 8))
    xn[:, 0] += 3.0 * (2 * s - 1)
    side = rng.normal(0, 1, (n, 4))
    side[:, 0] += 0.5 * (2 * s - 1)
    group, cond = np.arange(n) // 10, np.array(["synthetic"] * n, object)
    empty = FrameSet(np.zeros((0, 8)), np.zeros(0, np.int64), np.zeros(0, np.int64),
                     np.zeros(0, bool), np.zeros((0, 4)))
    return {"fc7": (FailureSet(x, rec, group, cond, None, side), empty),
            "fc7_noflip": (FailureSet(xn, rec, group, cond, None, side), empty)}


def test_side_auc_reads_which_rotation_recovers_only_from_features_that_carry_it() -> None:
    res = side_auc(_sets(240, np.random.default_rng(0)), (0.01, 1.0))
    assert res["n"] == 240 and set(SIDE_SETS) <= set(res)
    assert res["fc7_noflip"]["auc"] > 0.95 and res["fc7_noflip+side"]["auc"] > 0.95
    assert abs(res["fc7"]["auc"] - 0.5) < 0.15
    assert 0.55 < res["side"]["auc"] < 0.95
    assert res["fc7_noflip"]["lo"] <= res["fc7_noflip"]["auc"] <= res["fc7_noflip"]["hi"]
