"""Response features from an introspection net trained without mirroring (issue 16).

The response features (:mod:`learn.forest.response_eval`) are the spatial fc7 of the
collection's introspection net, which is trained with half of every batch mirrored
left-right (``TrainConfig.flip``), so they lean mirror-symmetric while the choice that
matters most is the side (rotate_left or rotate_right). This measures the untried remedy:
the same net, data, epochs and seed with ``flip=False``
(:func:`bench.paper2.data.ensure_introspector`), its spatial fc7 computed for the stored
trigger thumbnails and kept maneuver frames of every failure chunk, and the policy
selection run as the pipeline runs it (forest-grouped CV on the training failures only,
:func:`learn.forest.policies.group_cv_select`) over the pipeline's candidates
(:func:`learn.forest.response_eval.candidates`, on the collection net's fc7) plus two on the
new features (``svm_pair_noflip``: the SVM pair on them; ``svm_pair_noflip_side``: with the
left-right statistics of :mod:`learn.forest.side` beside them). The held-out failures are
read only by ``eval``, after ``cv`` has been run and its choice written down.

    f2f bench paper2_noflip train --data-dir /work/data/paper2 --work-dir W
    f2f bench paper2_noflip cv    --data-dir /work/data/paper2 --work-dir W
    f2f bench paper2_noflip eval  --data-dir /work/data/paper2 --work-dir W

``--data-dir`` is only read (frames and failure chunks of ``--scale``); the net, the
feature cache and the results go to ``--work-dir``. Also measured on the training failures
(CV): the side sub-problem -- where the two rotations differ, which one recovers -- as a
forest-grouped CV ROC-AUC of a logistic regression on each feature set, and how far each
net's features move when the image is mirrored.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from bench.paper2 import data as D
from bench.paper2.compute import Compute
from bench.paper2.pipeline import _cpu_seconds as _cpu
from bench.paper2.scales import Scale, get_scale
from datagen import forest_layout as FL
from datagen.errors import DatasetError
from datagen.layout import SAMPLES
from learn.forest.data import FailureSet, FrameSet
from learn.forest.policies import ResponsePolicy, SVMPair, WithSide

log = logging.getLogger(__name__)

NEW = ("svm_pair_noflip", "svm_pair_noflip_side")  # the candidates on the flip=False fc7
SIDE_SETS = ("fc7", "fc7_noflip", "side", "fc7+side", "fc7_noflip+side")


def failure_paths(scale: Scale, data_dir: Path, model: Path) -> tuple[list[Path], list[Path]]:
    """(training, held-out) failure chunks of ``scale`` found complete in ``data_dir``
    (nothing is generated)."""
    from bench.paper2.pipeline import split_failures

    return split_failures(D.ensure_failures(scale, model, data_dir, Compute(), False, False))


def models(scale: Scale, data_dir: Path, work_dir: Path) -> tuple[Path, Path]:
    """(the collection's model in ``data_dir``, the flip=False model in ``work_dir``,
    trained there once and reused by its key)."""
    spec = D.frames_specs(scale)["frames_train"]
    ft = D.ensure("frames_train", spec, data_dir, Compute(), False, generate=False)
    if ft is None:
        raise DatasetError(f"{D.file_for(data_dir, spec)} is missing; run `f2f bench paper2 "
                           f"--scale {scale.name}` first")
    base = D.introspector_path(scale, ft, data_dir)
    if not base.is_file():  # never trained here: --data-dir is only read
        raise DatasetError(f"{base} is missing; run `f2f bench paper2 --scale {scale.name}` "
                           "first")
    work_dir.mkdir(parents=True, exist_ok=True)
    noflip, _, _ = D.ensure_introspector(scale, ft, work_dir, flip=False)
    return base, noflip


def _response(model: Path) -> Callable[[np.ndarray], np.ndarray]:
    from learn.forest.introspection import load_detector

    det = load_detector(str(model))
    return lambda th: det.response_features(th) if len(th) else np.zeros(
        (0, det.response_dim), np.float32)


def file_features(path: Path, base: Path, noflip: Path, cache: Path) -> dict[str, np.ndarray]:
    """One failure chunk's response features from the flip=False net for its trigger
    frames (``trig``) and kept maneuver frames (``frames``, in :func:`read_failures`'s
    order), with checks: the collection net recomputed on the same stored thumbnails must
    give the stored features (``*_check``: max abs difference), and both nets' features of
    the mirrored trigger frames (``trig_mirror``, ``trig_base_mirror``). Cached in
    ``cache``."""
    if cache.is_file():
        with np.load(cache) as z:
            return {k: z[k] for k in z.files}
    fb, fn = _response(base), _response(noflip)
    with h5py.File(path, "r") as f:
        g = f[SAMPLES]
        rows = np.flatnonzero(g[FL.HAS_FAILURE][:])
        trig = g[FL.TRIGGER_IMAGES][:, -1][rows]
        stored = g[FL.TRIGGER_RESPONSE][:][rows]
        i, a, j = np.nonzero(g[FL.MANEUVER_KEPT][:][rows])
        mi = g[FL.MANEUVER_IMAGES]
        imgs = (np.stack([mi[rows[i[k]], a[k], j[k]] for k in range(len(i))])
                if len(i) else np.zeros((0, *trig.shape[1:]), np.uint8))
        mf = g[FL.MANEUVER_FEATURES][:][rows][i, a, j]
    out: dict[str, np.ndarray] = {
        "trig": fn(trig), "frames": fn(imgs), "trig_mirror": fn(trig[:, :, ::-1]),
        "trig_base_mirror": fb(trig[:, :, ::-1]),
        "trig_check": np.asarray(np.abs(fb(trig) - stored).max(initial=0.0), np.float32),
        "frames_check": np.asarray(np.abs(fb(imgs) - mf).max(initial=0.0), np.float32),
    }
    tmp = cache.with_name(cache.stem + ".tmp.npz")
    np.savez(tmp, allow_pickle=False, **out)
    tmp.replace(cache)
    return out


def read_both(paths: list[Path], base: Path, noflip: Path, work_dir: Path
              ) -> tuple[dict[str, tuple[FailureSet, FrameSet]], dict[str, Any]]:
    """The failures of ``paths`` twice: ``"fc7"`` (the pipeline's
    :func:`learn.forest.response_eval.read_failures`) and ``"fc7_noflip"`` (the same rows,
    their response features from the flip=False net), and the checks."""
    from learn.forest.response_eval import read_failures

    fs, fr = read_failures(paths)
    tag = D.sha_prefix(noflip)[:8]
    feats = [file_features(p, base, noflip, work_dir / f"{p.stem}_noflip_{tag}.npz")
             for p in paths]
    cat = {k: np.concatenate([f[k] for f in feats]) for k in ("trig", "frames", "trig_mirror",
                                                                 "trig_base_mirror")}
    if len(cat["trig"]) != len(fs) or len(cat["frames"]) != len(fr):
        raise DatasetError("noflip features do not line up with read_failures' rows")
    nf = FailureSet(cat["trig"].astype(np.float32), fs.recovered, fs.group, fs.condition,
                    fs.executed, fs.side)
    nfr = FrameSet(cat["frames"].astype(np.float32), fr.failure, fr.maneuver, fr.recovered,
                   fr.side)

    def asym(x: np.ndarray, xm: np.ndarray) -> float:
        """Median over frames of |f(x) - f(mirror x)| / |f(x)|."""
        num, den = np.linalg.norm(x - xm, axis=1), np.linalg.norm(x, axis=1)
        return float(np.median(num[den > 0] / den[den > 0]))

    checks = {"max_abs_trigger_recompute": float(max(f["trig_check"] for f in feats)),
              "max_abs_frames_recompute": float(max(f["frames_check"] for f in feats)),
              "mirror_change_fc7": asym(fs.x, cat["trig_base_mirror"]),
              "mirror_change_fc7_noflip": asym(cat["trig"], cat["trig_mirror"])}
    return {"fc7": (fs, fr), "fc7_noflip": (nf, nfr)}, checks


def all_candidates() -> dict[str, tuple[str, Callable[[float], ResponsePolicy]]]:
    """Every candidate the selection compares: name -> (feature set, policy of C)."""
    from learn.forest.response_eval import candidates

    out: dict[str, tuple[str, Callable[[float], ResponsePolicy]]] = {
        n: ("fc7", m) for n, m in candidates().items()}
    out["svm_pair_noflip"] = ("fc7_noflip", lambda c: SVMPair(C=c, name="svm_pair_noflip"))
    out["svm_pair_noflip_side"] = ("fc7_noflip", lambda c: WithSide(
        SVMPair(C=c, name="svm_pair"), name="svm_pair_noflip_side"))
    return out


def select(sets: dict[str, tuple[FailureSet, FrameSet]], grid: tuple[float, ...]
           ) -> dict[str, Any]:
    """Forest-grouped CV of every candidate on the training failures (the pipeline's
    :func:`group_cv_select`: same folds, same grid); the learned policy is the best."""
    from threadpoolctl import threadpool_limits

    from learn.forest.policies import group_cv_select

    cv: dict[str, Any] = {}
    with threadpool_limits(1):
        for name, (view, make) in all_candidates().items():
            fs, fr = sets[view]
            C, table = group_cv_select(make, grid, fs, fr)
            cv[name] = {"features": view, "C": C, "cv_recovery": table.get(C, -1.0),
                        "table": table}
            log.info("%s: C %g, CV %.4f", name, C, cv[name]["cv_recovery"])
    learned = max(cv, key=lambda n: cv[n]["cv_recovery"])
    return {"learned": learned, "cv": cv, "candidates": len(cv),
            "configurations": sum(len(v["table"]) for v in cv.values())}


def side_auc(sets: dict[str, tuple[FailureSet, FrameSet]], grid: tuple[float, ...],
             folds: int = 4) -> dict[str, Any]:
    """The side sub-problem on the training failures: among failures where rotate_left and
    rotate_right differ, P(rotate_left recovers) by a standardized logistic regression on
    each feature set of :data:`SIDE_SETS`, forest-grouped CV ROC-AUC (folds as
    :func:`group_cv_select` draws them) per C, and a bootstrap interval over forests for
    each set's best C (the best of the grid: optimistic by a little, alike for all)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from threadpoolctl import threadpool_limits

    from learn.forest.stats import bootstrap_auc
    from sim.forest.constants import MANEUVERS

    fs, nf = sets["fc7"][0], sets["fc7_noflip"][0]
    left, right = MANEUVERS.index("rotate_left"), MANEUVERS.index("rotate_right")
    rows = np.flatnonzero(fs.recovered[:, left] != fs.recovered[:, right])
    y = fs.recovered[rows, left].astype(int)
    if fs.side is None:
        raise DatasetError("the training failures carry no left-right statistics")
    X = {"fc7": fs.x, "fc7_noflip": nf.x, "side": fs.side,
         "fc7+side": np.hstack([fs.x, fs.side]), "fc7_noflip+side": np.hstack([nf.x, fs.side])}
    groups = fs.group[rows]
    order = np.random.default_rng(0).permutation(np.unique(fs.group))
    fold_of = {g: i % folds for i, g in enumerate(order)}
    fid = np.array([fold_of[g] for g in groups])
    out: dict[str, Any] = {"n": len(rows), "of": len(fs), "left_better": float(y.mean())}
    rng = np.random.default_rng(0)
    with threadpool_limits(1):
        for name in SIDE_SETS:
            x = X[name][rows]
            table, preds = {}, {}
            for C in grid:
                p = np.zeros(len(rows))
                for f in range(folds):
                    tr, te = fid != f, fid == f
                    m = make_pipeline(StandardScaler(), LogisticRegression(C=C, max_iter=5000))
                    p[te] = m.fit(x[tr], y[tr]).predict_proba(x[te])[:, 1]
                table[float(C)], preds[float(C)] = float(roc_auc_score(y, p)), p
            best = max(table, key=lambda c: table[c])
            ci = bootstrap_auc(y, preds[best], rng, groups)
            out[name] = {"table": table, "best_C": best, "auc": table[best],
                         "lo": ci.lo, "hi": ci.hi}
    return out


def evaluate(sets_tr: dict[str, tuple[FailureSet, FrameSet]],
             sets_te: dict[str, tuple[FailureSet, FrameSet]], sel: dict[str, Any],
             seed: int = 0) -> dict[str, Any]:
    """The held-out evaluation of the selected candidate (and, for the record, every
    other, each at its CV-chosen C), as :func:`learn.forest.response_eval.compare` reports
    it: rates with forest-bootstrap intervals, learned minus random / best constant /
    oracle paired on the same failures."""
    from threadpoolctl import threadpool_limits

    from learn.forest.data import N_ARMS
    from learn.forest.policies import (
        ConstantPolicy,
        OraclePolicy,
        RandomPolicy,
        expected_recovery,
    )
    from learn.forest.stats import bootstrap_mean, paired_difference
    from sim.forest.constants import MANEUVERS

    train, test = sets_tr["fc7"][0], sets_te["fc7"][0]
    if set(train.group.tolist()) & set(test.group.tolist()):
        raise DatasetError("training and held-out failures share forests")
    rng = np.random.default_rng(seed)
    per: dict[str, np.ndarray] = {}
    with threadpool_limits(1):
        for name, (view, make) in all_candidates().items():
            pol = make(sel["cv"][name]["C"]).fit(*sets_tr[view])
            per[name] = expected_recovery(pol, sets_te[view][0])
    best = ConstantPolicy().fit(train)
    base: dict[str, ResponsePolicy] = {"random": RandomPolicy(), "best_constant": best,
                                       "oracle": OraclePolicy()}
    for m in range(N_ARMS):
        base[f"always_{MANEUVERS[m]}"] = ConstantPolicy(m)
    per.update({n: expected_recovery(p, test) for n, p in base.items()})
    per["learned"] = per[sel["learned"]]
    rates = {n: bootstrap_mean(v, rng, test.group).as_dict() for n, v in per.items()}
    paired = {f"learned-{b}": paired_difference(per["learned"], per[b], rng,
                                                test.group).as_dict()
              for b in ("random", "best_constant", "oracle")}
    return {"learned": sel["learned"], "rates": rates, "paired": paired,
            "best_constant": MANEUVERS[int(best.maneuver)],  # type: ignore[arg-type]
            "n_train": len(train), "n_test": len(test),
            "forests": {"train": sorted(set(train.group.tolist())),
                        "test": sorted(set(test.group.tolist()))}}


def run(step: str, scale_name: str, data_dir: Path, work_dir: Path) -> dict[str, Any]:
    """One step (``train``, ``cv`` or ``eval``; ``f2f bench paper2_noflip``): its summary,
    also written to ``work_dir`` (``cv``, ``eval``)."""
    scale = get_scale(scale_name)
    t0, c0 = time.perf_counter(), _cpu()
    base, noflip = models(scale, data_dir, work_dir)
    out: dict[str, Any] = {"base_model": str(base), "noflip_model": str(noflip),
                           "noflip_sha256": D.sha_prefix(noflip)}
    if step != "train":
        tr, te = failure_paths(scale, data_dir, base)
        sets_tr, checks = read_both(tr, base, noflip, work_dir)
        out["checks_train"] = checks
        sel_path = work_dir / "noflip_cv.json"
        if step == "cv":
            out["selection"] = select(sets_tr, scale.c_grid)
            out["side_auc"] = side_auc(sets_tr, scale.c_grid)
            out["train_chunks"] = [x.name for x in tr]
            D.write_json(sel_path, out, indent=1, default=float)
        else:
            if not sel_path.is_file():
                raise DatasetError(f"{sel_path} is missing: run the cv step first")
            sel = D.read_json(sel_path)["selection"]
            sets_te, checks_te = read_both(te, base, noflip, work_dir)
            out["checks_test"] = checks_te
            out["heldout"] = evaluate(sets_tr, sets_te, sel)
            out["test_chunks"] = [x.name for x in te]
            D.write_json(work_dir / "noflip_eval.json", out, indent=1, default=float)
    out["wall_s"], out["cpu_s"] = time.perf_counter() - t0, _cpu() - c0
    return out
