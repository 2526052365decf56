"""Learn failure responses from counterfactual failures and compare the policies (Fig. 7a).

Reads :mod:`datagen.forest_failures` files into a :class:`FailureSet` (the trigger frame's
response features and every maneuver's outcome) and a :class:`FrameSet` (the probe frames of
each maneuver, optionally only those kept by the L1 thinning). Policies are fitted on the
training file (training forests) and evaluated once on the held-out file:

* the paper's SVM pair as the paper had it (frames of the executed maneuver only), and with
  the counterfactual frames of all four maneuvers;
* per-maneuver logistic regressions on the counterfactual labels;
* the SVM pair on the response features with the left-right statistics beside them
  (:mod:`learn.forest.side`: fc7 is trained mirror-invariant, these keep the side);
* random (in expectation), the best constant maneuver, the oracle;
* the *learned* policy: the candidate with the best forest-grouped cross-validated recovery
  on the training failures (chosen before the held-out failures are looked at);
* contextual bandits (LinUCB, linear Thompson sampling) learning online from the executed
  outcome only, over the training failures then the held-out ones, with regret curves.

Every rate carries a bootstrap interval; learned-vs-baseline differences are paired on the
same held-out failures.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import forest_layout as FL
from datagen.errors import DatasetError
from datagen.layout import SAMPLES
from f2f.errors import InvalidParameterError
from learn.forest.bandit import ContextMap, LinearThompson, LinUCB, OnlineRun, run_online
from learn.forest.data import N_ARMS, FailureSet, FrameSet
from learn.forest.policies import (
    ConstantPolicy,
    OraclePolicy,
    PerManeuver,
    RandomPolicy,
    ResponsePolicy,
    SVMPair,
    WithMap,
    WithSide,
    expected_recovery,
    group_cv_select,
)
from learn.forest.side import side_features
from learn.forest.stats import bootstrap_mean, paired_difference
from sim.forest.constants import MANEUVERS

log = logging.getLogger(__name__)

C_GRID = (0.001, 0.01, 0.1, 1.0)


def read_failures(paths: Sequence[str | Path], kept_only: bool = True
                  ) -> tuple[FailureSet, FrameSet]:
    """The failures (``has_failure`` rows) of ``paths`` and their maneuver frames, each with
    its response features and its left-right statistics (:func:`learn.forest.side.side_features`
    of the stored thumbnail), and the obstacle-map features at the alarm
    (``trigger_map_features``) where every file has them (files collected before they
    existed do not: then ``FailureSet.map`` is None)."""
    xs, rec, grp, cond, ex, sd = [], [], [], [], [], []
    maps: list[np.ndarray | None] = []
    fx, ff, fm, fr, fsd = [], [], [], [], []
    base = 0
    for p in paths:
        try:
            with h5py.File(p, "r") as f:
                g = f[SAMPLES]
                has = g[FL.HAS_FAILURE][:]
                rows = np.flatnonzero(has)
                x = g[FL.TRIGGER_RESPONSE][:][rows].astype(np.float32)
                r = g[FL.RECOVERED][:][rows].astype(bool)
                seed = g[FL.SEED][:][rows]
                fam = np.asarray([s.decode() if isinstance(s, bytes) else str(s)
                                  for s in g[FL.FAMILY][:]], object)[rows]
                e = g[FL.EXECUTED][:][rows].astype(np.int64)
                maps.append(g[FL.TRIGGER_MAP][:][rows].astype(np.float32)
                            if FL.TRIGGER_MAP in g else None)
                mf = g[FL.MANEUVER_FEATURES][:][rows].astype(np.float32)  # (n, A, P, d)
                mv = g[FL.MANEUVER_VALID][:][rows]
                mk = g[FL.MANEUVER_KEPT][:][rows]
                sel = mk if kept_only else mv
                i, a, j = np.nonzero(sel)
                trig = g[FL.TRIGGER_IMAGES][:, -1][rows]  # (n, h, w, 3) the trigger frames
                mi = g[FL.MANEUVER_IMAGES]
                frames_img = (np.stack([mi[rows[i[k]], a[k], j[k]] for k in range(len(i))])
                              if len(i) else np.zeros((0, *trig.shape[1:]), np.uint8))
        except (OSError, KeyError) as err:
            raise DatasetError(f"{p} is not a forest failures dataset ({err}); generate one "
                               "with `f2f generate --scene forest --preset failures`") from err
        xs.append(x)
        rec.append(r)
        grp.append(seed)
        cond.append(fam)
        ex.append(e)
        sd.append(side_features(trig))
        fsd.append(side_features(frames_img))
        fx.append(mf[i, a, j])
        ff.append(i + base)
        fm.append(a)
        fr.append(r[i, a])
        base += len(rows)
    have = [m for m in maps if m is not None]
    if have and len(have) < len(maps):
        log.warning("%d of %d failure files lack trigger_map_features (collected before "
                    "they existed): the map candidates are left out", len(maps) - len(have),
                    len(maps))
    fs = FailureSet(np.concatenate(xs), np.concatenate(rec), np.concatenate(grp),
                    np.concatenate(cond), np.concatenate(ex), np.concatenate(sd),
                    np.concatenate(have) if len(have) == len(maps) else None)
    frames = FrameSet(np.concatenate(fx), np.concatenate(ff), np.concatenate(fm),
                      np.concatenate(fr), np.concatenate(fsd))
    return fs, frames


def candidates(with_map: bool = False) -> dict[str, Callable[[float], ResponsePolicy]]:
    """The learned-policy candidates, by name, as functions of the regularization C; with
    ``with_map`` (every training and held-out file has ``trigger_map_features``) also those
    on the vehicle's obstacle map at the alarm (:data:`MAP_CANDIDATES`)."""
    return {
        "svm_pair_paper": lambda c: SVMPair(C=c, executed_only=True, name="svm_pair_paper"),
        "svm_pair": lambda c: SVMPair(C=c, name="svm_pair"),
        "svm_pair_trigger": lambda c: SVMPair(C=c, source="trigger", name="svm_pair_trigger"),
        "per_maneuver": lambda c: PerManeuver(C=c, name="per_maneuver"),
        # fc7 is trained mirror-invariant (TrainConfig.flip); the left-right statistics keep
        # the side (chosen by forest-grouped CV on the training failures only, docs/paper2.md;
        # fc7 of a net trained without mirroring was measured as two more candidates and
        # not selected: bench/paper2/noflip.py)
        "svm_pair_side": lambda c: WithSide(SVMPair(C=c, name="svm_pair"), name="svm_pair_side"),
        **(MAP_CANDIDATES if with_map else {}),
    }


# An addition beside the paper's image features, not a replacement: the vehicle's own
# obstacle map at the alarm (sim.forest.map_features; built from its own depth estimate,
# an input the robot has), measured on training failures only (docs/paper2.md, "Map-state
# response features")
MAP_CANDIDATES: dict[str, Callable[[float], ResponsePolicy]] = {
    # per-maneuver logistic regressions on fc7 + side statistics + map features (the pick
    # of the training-only CV on 170 re-flown failures) and the SVM pair on the maneuver
    # frames with the same three (each frame carries its failure's map features)
    "per_maneuver_side_map": lambda c: WithMap(PerManeuver(C=c, name="per_maneuver"),
                                               name="per_maneuver_side_map"),
    "svm_pair_side_map": lambda c: WithMap(SVMPair(C=c, name="svm_pair"),
                                           name="svm_pair_side_map"),
}


def _bandit_runs(train: FailureSet, test: FailureSet, reps: int, seed: int
                 ) -> dict[str, Any]:
    """Each bandit over ``reps`` random orders of the training failures, then the held-out
    ones in a random order; regret curves (mean and 5-95 % band) and held-out recovery."""
    cmap = ContextMap(k=16).fit(train.x)
    out: dict[str, Any] = {}
    rng = np.random.default_rng(seed)
    orders = [(rng.permutation(len(train)), rng.permutation(len(test))) for _ in range(reps)]
    for name in ("linucb", "thompson"):
        ro, rc, held = [], [], []
        for k, (a, b) in enumerate(orders):
            ctx = np.concatenate([cmap(train.x[a]), cmap(test.x[b])])
            R = np.concatenate([train.recovered[a], test.recovered[b]]).astype(float)
            bandit = (LinUCB(N_ARMS, cmap.dim, alpha=0.5) if name == "linucb" else
                      LinearThompson(N_ARMS, cmap.dim, np.random.default_rng([seed, k])))
            run: OnlineRun = run_online(bandit, ctx, R)
            ro.append(run.regret_oracle)
            rc.append(run.regret_constant)
            held.append(run.reward[len(train):])
        RO, RC = np.stack(ro), np.stack(rc)
        H = np.stack(held)  # (reps, n_test), rows aligned to each rep's order
        out[name] = {
            "regret_oracle_mean": RO.mean(0).tolist(),
            "regret_oracle_lo": np.quantile(RO, 0.05, axis=0).tolist(),
            "regret_oracle_hi": np.quantile(RO, 0.95, axis=0).tolist(),
            "regret_constant_mean": RC.mean(0).tolist(),
            "heldout_recovery": float(H.mean()),
            "heldout_recovery_reps": H.mean(1).tolist(),
            "n_train": len(train), "n_test": len(test), "reps": reps,
        }
    return out


def compare(train: FailureSet, train_frames: FrameSet, test: FailureSet,
            seed: int = 0, bandit_reps: int = 20, grid: Sequence[float] = C_GRID
            ) -> tuple[dict[str, Any], ResponsePolicy]:
    """Fit on ``train``, evaluate on ``test`` (module doc): a JSON-able result and the
    fitted learned policy. BLAS runs single-threaded: these are many small fits, which a
    thread pool slows down on a shared CPU (measured 5x)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return _compare(train, train_frames, test, seed, bandit_reps, grid)


def _compare(train: FailureSet, train_frames: FrameSet, test: FailureSet, seed: int,
             bandit_reps: int, grid: Sequence[float]) -> tuple[dict[str, Any], ResponsePolicy]:
    if set(train.group.tolist()) & set(test.group.tolist()):
        raise DatasetError("training and held-out failures share forests; generate the "
                           "held-out file with another --seed")
    rng = np.random.default_rng(seed)
    cv: dict[str, Any] = {}
    fitted: dict[str, ResponsePolicy] = {}
    for name, make in candidates(train.map is not None and test.map is not None).items():
        C, table = group_cv_select(make, grid, train, train_frames)
        try:
            fitted[name] = make(C).fit(train, train_frames)
        except InvalidParameterError as e:  # too few frames of some kind: say so, go on
            cv[name] = {"C": C, "cv_recovery": -1.0, "table": table, "error": str(e)}
            continue
        cv[name] = {"C": C, "cv_recovery": table.get(C, -1.0), "table": table}
    if not fitted:
        raise InvalidParameterError(
            f"no response policy could be fitted on {len(train)} training failures "
            f"({[c.get('error') for c in cv.values()]}); collect more failures")
    learned = max(fitted, key=lambda n: cv[n]["cv_recovery"])
    base: dict[str, ResponsePolicy] = {
        "random": RandomPolicy(), "best_constant": ConstantPolicy().fit(train),
        "oracle": OraclePolicy(),
    }
    for m in range(N_ARMS):
        base[f"always_{MANEUVERS[m]}"] = ConstantPolicy(m)
    per_failure = {n: expected_recovery(p, test) for n, p in {**fitted, **base}.items()}
    per_failure["learned"] = per_failure[learned]
    rates = {n: bootstrap_mean(v, rng, test.group).as_dict() for n, v in per_failure.items()}
    paired = {
        f"learned-{b}": paired_difference(per_failure["learned"], per_failure[b], rng,
                                          test.group).as_dict()
        for b in ("random", "best_constant", "oracle")
    }
    per_cond: dict[str, Any] = {}
    for c in sorted(set(test.condition.tolist())):
        m = test.condition == c
        per_cond[c] = {"n": int(m.sum()), **{n: float(per_failure[n][m].mean()) for n in
                                             ("learned", "random", "best_constant", "oracle")}}
    return {
        "learned": learned, "cv": cv, "rates": rates, "paired": paired,
        "per_condition": per_cond,
        "best_constant": MANEUVERS[int(base["best_constant"].maneuver)],  # type: ignore[attr-defined]
        "train_recovery_by_maneuver": dict(zip(MANEUVERS, train.recovered.mean(0).tolist())),
        "test_recovery_by_maneuver": dict(zip(MANEUVERS, test.recovered.mean(0).tolist())),
        "n_train": len(train), "n_test": len(test), "train_frames": len(train_frames),
        "bandit": _bandit_runs(train, test, bandit_reps, seed),
    }, fitted[learned]
