"""A fitted geometric oracle: how much of a dataset's failures the true geometry predicts.

The rule-based oracle (:func:`bench.reference_rules.oracle`) thresholds five physical
margins whose tolerances come from the scene; it has no term for a cube gripped off-centre
that turns in the fingertips (docs/dataset.md, "Motion blur"). This one learns how the
geometry combines instead: a standardized logistic regression (scikit-learn) on
:data:`FEATURES`, computed only from simulator ground truth (the true cube and cylinder
poses at planning time) and the plan (planned grasp point and height, grasp yaw, place
point) -- never the fault, its severity, the image or the outcome. It is fitted on
calibration rows (sample seeds 0-99,999; refused otherwise) of one fault family: one model
per family, a row scored by the model of its fault type, never by its parameters (a pooled
model with one threshold lost 0.08 F1 on motion in cross-validation). The model is stored as
plain coefficients in ``bench/fitted_oracle.json``, so scoring needs neither the
calibration files (gigabytes of images) nor a refit, and a row's score cannot depend on the
rows being scored. Its threshold is the best-F1 threshold of the calibration rows'
out-of-fold probabilities and is not refitted on the scored rows (unlike every other
reference rule's). A round without a plan scores 1 (fails), as in the rule oracle. Why a
linear logistic regression: on the calibration rows it cross-validated at least as well as
degree-2 terms, depth-3/4 trees and depth-2 gradient boosting (docs/dataset.md).

Examples::

    f2f bench fit_oracle cal_motion_*.h5 --param-range length 8 40
    f2f bench fit_oracle cal_noise.h5
    f2f bench rules eval_motion.h5      # reports `fitted_oracle` beside `oracle`
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.reference_rules import RuleColumns, _wrap90, oracle_margins
from datagen.errors import DatasetError
from f2f.errors import InvalidParameterError

# Features, [m] or [rad], from the true poses and the plan only (c: true cube centre,
# g: planned grasp point, a / b: the grasp's closing / pad-width axes, p: planned place
# point, cylinder: the target cylinder's true axis).
FEATURES = (
    "pad_offset",      # |(c - g) . b|: the cube off the grasp point along the pads
    "closing_offset",  # |(c - g) . a|: the same along the closing axis
    "yaw_error",       # |grasp yaw - true cube yaw| folded into [0, pi/4] (90-deg symmetry)
    "height_error",    # planned TCP height minus the intended one (table + s - grasp depth)
    "place_offset",    # |p - cylinder axis| in the table plane
    "landing_offset",  # |p + ((c - g) . b) b - axis|: where a cube kept in the hand lands
    "transport",       # |c - cylinder axis|: how far the cube is carried
    "obstacle",        # the rule oracle's obstacle margin (hand footprint vs other objects)
)
DEFAULT_MODEL = Path(__file__).with_name("fitted_oracle.json")
DEFAULT_NAME = "paper"
CALIBRATION_SEEDS = (0, 99_999)  # sample seeds a calibration row may have
PHYSICS_SECTIONS = ("scene", "executor", "planner", "labels")  # what the fit depends on
# Fields of those sections that no row depends on: the planner's wall-clock safety net
# raises instead of ending a solve (issue 12; under the old 1 s bound no solve of 900
# default samples came within 20x of it, docs/panda.md), so another value makes the same rows.
NOT_PHYSICS = frozenset({"planner.solve_time"})


def features(c: RuleColumns) -> np.ndarray | None:
    """(n, len(FEATURES)); a row is NaN where there is no plan (it scores 1). None when
    the files lack the true poses or the plan's columns."""
    if (c.true_poses is None or c.grasp_yaw is None or c.target is None or c.pick_xyz is None
            or c.place_xyz is None):
        return None
    m = oracle_margins(c)
    assert m is not None
    out = np.full((len(c.failure), len(FEATURES)), np.nan)
    for i in range(len(out)):
        g, p, yaw = c.pick_xyz[i], c.place_xyz[i], float(c.grasp_yaw[i])
        if (c.waypoints_len[i] == 0 or not np.all(np.isfinite(g)) or not np.all(np.isfinite(p))
                or not np.isfinite(yaw)):
            continue
        pose = c.true_poses[i][str(c.target[i])]
        cube = np.asarray(pose["cube"], dtype=np.float64)
        cyl = np.asarray(pose["cylinder"], dtype=np.float64)[:2]
        a = np.array([np.cos(yaw), np.sin(yaw)])
        b = np.array([-np.sin(yaw), np.cos(yaw)])
        d = cube[:2] - g[:2]
        z_want = c.table_height[i] + c.cube_size[i] - c.grasp_depth[i]
        out[i] = (abs(d @ b), abs(d @ a), abs(float(_wrap90(np.asarray(yaw - cube[2])))),
                  g[2] - z_want, float(np.linalg.norm(p[:2] - cyl)),
                  float(np.linalg.norm(p[:2] + (d @ b) * b - cyl)),
                  float(np.linalg.norm(cube[:2] - cyl)), m["obstacle"][i])
    return out


@dataclass(frozen=True)
class FittedOracle:
    """A fitted model in plain numbers: features standardized by ``mean`` / ``scale``, then
    a logistic regression (``coef``, ``intercept``); ``threshold`` on its probability.
    ``fault``: the fault type of its calibration rows (the rows it scores)."""

    name: str
    fault: str
    mean: tuple[float, ...]
    scale: tuple[float, ...]
    coef: tuple[float, ...]
    intercept: float
    threshold: float
    provenance: dict

    def probability(self, x: np.ndarray) -> np.ndarray:
        """(n,) failure probability of feature rows ``x`` (n, len(FEATURES)); a NaN row
        (no plan) gives 1."""
        out = np.ones(len(x))
        ok = np.all(np.isfinite(x), axis=1)
        z = (x[ok] - np.asarray(self.mean)) / np.asarray(self.scale)
        out[ok] = 1.0 / (1.0 + np.exp(-(z @ np.asarray(self.coef) + self.intercept)))
        return out

    def to_json(self) -> dict:
        return {"name": self.name, "fault": self.fault, "features": list(FEATURES),
                "mean": list(self.mean), "scale": list(self.scale), "coef": list(self.coef),
                "intercept": self.intercept, "threshold": self.threshold,
                "provenance": self.provenance}

    @classmethod
    def from_json(cls, d: dict) -> FittedOracle:
        if list(d.get("features", [])) != list(FEATURES):
            raise DatasetError(f"fitted oracle {d.get('name')!r} was fitted on features "
                               f"{d.get('features')}, this code computes {list(FEATURES)}; "
                               "refit it with `f2f bench fit_oracle`")
        return cls(str(d["name"]), str(d["fault"]), tuple(d["mean"]), tuple(d["scale"]),
                   tuple(d["coef"]), float(d["intercept"]), float(d["threshold"]),
                   dict(d.get("provenance", {})))


def load_models(path: Path = DEFAULT_MODEL) -> dict[str, dict[str, FittedOracle]]:
    """name -> fault type -> model of a models file (``{"models": [...]}``); {} when it
    does not exist."""
    if not path.exists():
        return {}
    try:
        raw = json.loads(path.read_text())
        out: dict[str, dict[str, FittedOracle]] = {}
        for d in raw["models"]:
            m = FittedOracle.from_json(d)
            out.setdefault(m.name, {})[m.fault] = m
        return out
    except (KeyError, TypeError, ValueError) as e:
        raise DatasetError(f"{path}: not a fitted-oracle file ({e}); refit it with "
                           "`f2f bench fit_oracle`") from None


def score(c: RuleColumns, models: dict[str, FittedOracle]) -> np.ndarray | None:
    """(n,) per row its fault type's model's probability minus that model's threshold
    (>= 0: predicted to fail; a round without a plan: 1 - threshold); NaN for a row whose
    fault type has no model. None without the geometry columns."""
    x = features(c)
    if x is None:
        return None
    out = np.full(len(x), np.nan)
    for fault, m in models.items():
        sel = c.fault_type == fault
        if sel.any():
            out[sel] = m.probability(x[sel]) - m.threshold
    return out


def fit(x: np.ndarray, y: np.ndarray, name: str, fault: str, provenance: dict,  # noqa: PLR0913
        c_reg: float = 1.0, folds: int = 5, seed: int = 0) -> tuple[FittedOracle, np.ndarray]:
    """Fit on the planned rows of ``x`` (n, len(FEATURES)), ``y`` (n,) failures. The
    threshold is the best F1 of the out-of-fold probabilities (stratified ``folds``-fold,
    no-plan rows 1); returns the model fitted on all rows and those out-of-fold scores."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold, cross_val_predict

    from learn.metrics import best_f1_threshold

    y = np.asarray(y, dtype=bool)
    ok = np.all(np.isfinite(x), axis=1)
    xs, ys = x[ok], y[ok].astype(int)
    if len(set(ys.tolist())) < 2 or min(np.sum(ys), np.sum(1 - ys)) < folds:
        raise InvalidParameterError(f"fitting needs >= {folds} planned failures and "
                                    f"successes each, got {int(ys.sum())} / "
                                    f"{int(len(ys) - ys.sum())}; give more calibration rows")
    mean, scale = xs.mean(axis=0), xs.std(axis=0)
    scale[scale == 0] = 1.0
    z = (xs - mean) / scale
    oof = np.ones(len(x))
    oof[ok] = cross_val_predict(
        LogisticRegression(C=c_reg, max_iter=5000), z, ys, method="predict_proba",
        cv=StratifiedKFold(folds, shuffle=True, random_state=seed))[:, 1]
    full = LogisticRegression(C=c_reg, max_iter=5000).fit(z, ys)
    model = FittedOracle(name, fault, tuple(map(float, mean)), tuple(map(float, scale)),
                         tuple(map(float, full.coef_[0])), float(full.intercept_[0]),
                         float(best_f1_threshold(y, oof)), provenance)
    return model, oof


def physics_config(path: str | Path) -> dict:
    """The file's simulator sections the fit depends on (:data:`PHYSICS_SECTIONS`), each
    field resolved: the file's stored value, the current default for a field the file
    predates. Stored with a fitted model (``provenance.physics_config``)."""
    import h5py

    from bench.reference_rules import _panda_config

    with h5py.File(path, "r") as f:
        cfg = _panda_config(f)
    return {k: cfg.get(k) for k in PHYSICS_SECTIONS}


def _fingerprint(sections: dict) -> str:
    return hashlib.sha1(json.dumps(sections, sort_keys=True).encode()).hexdigest()[:12]


def physics_fingerprint(path: str | Path) -> str:
    """Hash of the file's :func:`physics_config`: a model fitted under other physics says
    so when it scores these rows."""
    return _fingerprint(physics_config(path))


def physics_differences(fitted: dict, have: dict) -> list[str]:
    """``section.field`` of every value of a file's :func:`physics_config` ``have`` that
    differs from the one a model was fitted under (``fitted``, its stored sections; a field
    added to the config since, absent there, is compared against its current default), but
    for the fields in :data:`NOT_PHYSICS`."""
    from sim.config import to_dict
    from sim.panda.config import PandaConfig

    default = to_dict(PandaConfig())
    out = []
    for sec in PHYSICS_SECTIONS:
        want = json.loads(json.dumps({**default.get(sec, {}), **(fitted.get(sec) or {})}))
        got = json.loads(json.dumps(have.get(sec) or {}))
        out += [f"{sec}.{k}" for k in sorted(set(want) | set(got))
                if want.get(k) != got.get(k) and f"{sec}.{k}" not in NOT_PHYSICS]
    return out


def physics_note(models: Sequence[FittedOracle], files: Sequence[str | Path]) -> str:
    """The note a score carries when ``models`` were fitted under other physics than
    ``files`` hold ("" when every value is the same): both fingerprints and the fields that
    differ. A model stored without its sections' values (``provenance.physics_config``)
    is compared by fingerprint alone; one without a fingerprint is not compared."""
    have = {str(p): physics_config(p) for p in files}
    prints = sorted({_fingerprint(h) for h in have.values()})
    want: set[str] = set()
    keys: set[str] = set()
    for m in models:
        fp = m.provenance.get("physics")
        stored = m.provenance.get("physics_config")
        if stored is not None:
            diff = {k for h in have.values() for k in physics_differences(stored, h)}
        elif fp is not None:
            diff = {"(values not stored with the model)"} if {str(fp)} != set(prints) else set()
        else:
            continue
        if diff:
            want.add(str(fp))
            keys |= diff
    if not keys:
        return ""
    return (f"fitted under another simulator config ({', '.join(sorted(want))}; these files: "
            f"{', '.join(prints)}; differs: {', '.join(sorted(keys))})")


def _param_mask(paths: Sequence[Path], name: str, lo: float, hi: float) -> np.ndarray:
    import h5py

    from datagen import layout as L

    out = []
    for path in paths:
        with h5py.File(path, "r") as f:
            for s in f[L.SAMPLES][L.FAULT_PARAMS].asstr()[:]:
                v = json.loads(s).get(name)
                out.append(v is not None and lo <= float(v) <= hi)
    return np.asarray(out, dtype=bool)


def fit_files(files: Sequence[Path], name: str = DEFAULT_NAME, c_reg: float = 1.0,
              param_range: Sequence[str] | None = None,
              out: Path = DEFAULT_MODEL) -> str:
    """Fit one model on calibration ``files`` (one fault family, sample seeds in
    :data:`CALIBRATION_SEEDS`, one simulator config; ``param_range``: drop rows whose fault
    parameter lies outside [lo, hi]), store it under ``name`` in ``out`` beside the models
    already there, and return a one-line summary (``f2f bench fit_oracle``)."""
    import h5py

    from bench.reference_rules import load
    from datagen import layout as L

    files = list(files)
    cols = load(files)
    x = features(cols)
    if x is None:
        raise DatasetError("the files lack true_poses / grasp_yaw / pick_xyz / place_xyz; "
                           "generate them with this version")
    seeds = []
    prints = set()
    for path in files:
        with h5py.File(path, "r") as h:
            seeds.append(np.asarray(h[L.SAMPLES][L.SEED][:], dtype=np.int64))
        prints.add(physics_fingerprint(path))
    s = np.concatenate(seeds)
    lo_s, hi_s = CALIBRATION_SEEDS
    if s.min() < lo_s or s.max() > hi_s:
        raise DatasetError(f"calibration rows must have sample seeds in {lo_s}-{hi_s}, these "
                           f"span {s.min()}-{s.max()}; fit on calibration seeds only")
    if len(prints) != 1:
        raise DatasetError(f"the files were generated under {len(prints)} different "
                           "simulator configs; fit one physics at a time")
    keep = np.ones(len(s), bool)
    if param_range is not None:
        pname, plo, phi = param_range[0], float(param_range[1]), float(param_range[2])
        has = _param_mask(files, pname, -np.inf, np.inf)
        keep = ~has | _param_mask(files, pname, plo, phi)
    kinds = sorted(set(cols.fault_type[keep].tolist()))
    if len(kinds) != 1:
        raise DatasetError(f"calibration rows of one fault type per model, got {kinds}; fit "
                           "each fault family on its own files")
    y = cols.failure[keep]
    prov = {"files": [p.name for p in files], "rows": int(keep.sum()),
            "failures": int(y.sum()), "sample_seeds": [int(s[keep].min()), int(s[keep].max())],
            "param_range": param_range, "C": c_reg, "physics": prints.pop(),
            "physics_config": physics_config(files[0])}
    model, oof = fit(x[keep], y, name, kinds[0], prov, c_reg)
    from sklearn.metrics import f1_score

    f1 = f1_score(y, oof >= model.threshold)  # at the out-of-fold best-F1 threshold
    models = load_models(out)
    models.setdefault(name, {})[model.fault] = model
    every = [m.to_json() for by_fault in models.values() for m in by_fault.values()]
    tmp = out.with_name(out.name + ".tmp")  # whole or not at all: the other models live here
    tmp.write_text(json.dumps({"models": every}, indent=1) + "\n")
    os.replace(tmp, out)
    return (f"{out}: model {name!r} for {model.fault} on {prov['rows']} rows "
            f"({prov['failures']} failures), out-of-fold F1 {f1:.3f} at threshold "
            f"{model.threshold:.3f}")
