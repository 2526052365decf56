"""Learning failure responses (the paper's Sec. IV) on counterfactual recovery labels.

The paper could execute only one maneuver per failure; the simulator replays every failure
with all four (:meth:`ForestFlight.counterfactual`), so each failure image gets a recovery
outcome for every maneuver. From these, as in the paper:

* features: a small fixed extractor stands in for the fc7 layer (no model downloads): a
  downsampled grey image, a HOG descriptor and an HSV colour histogram (:func:`features`);
* redundancy removal: greedy L1 farthest-point selection keeps 10% of each failure's
  frames (:func:`greedy_l1_subset`; the paper's Eq. 1 with epsilon set so |X'|/|X| = 0.1);
* two linear SVMs with Platt scaling (``CalibratedClassifierCV(SVC, method="sigmoid")``;
  ``SVC(probability=True)`` is deprecated in scikit-learn 1.9): SVM+ on images whose maneuver
  recovered, SVM- on images whose maneuver failed, both predicting the maneuver;
* inference: argmax over maneuvers of p+(y|x) / p-(y|x) (Eq. 2).

:func:`collect` flies forests under sampled situational conditions (sun direction and
glare, backlit shadows, textureless bark) and records failures with their four outcomes;
:func:`evaluate` compares the learned choice with a random one on held-out failures;
:func:`experiment` does both, leave-one-forest-out (``f2f response``:
:mod:`bench.commands.response`).
"""

from __future__ import annotations

import dataclasses
import logging
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from learn.errors import CheckpointError
from sim.forest.constants import MANEUVERS

log = logging.getLogger(__name__)



def hog(gray: np.ndarray, cell: int = 8, bins: int = 9) -> np.ndarray:
    """A HOG descriptor (cells x bins,) of a grey image: unsigned gradient orientation
    histograms per ``cell`` x ``cell`` cell, weighted by magnitude, L2-normalized per cell
    (OpenCV 5 has no HOGDescriptor in the main modules)."""
    g = gray.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=1)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=1)
    mag = np.hypot(gx, gy)
    ang = np.mod(np.arctan2(gy, gx), np.pi)
    b = np.minimum((ang / np.pi * bins).astype(int), bins - 1)
    h, w = g.shape
    rows, cols = h // cell, w // cell
    out = np.zeros((rows, cols, bins), np.float32)
    cr = (np.arange(h)[:, None] // cell).repeat(w, 1)[: rows * cell, : cols * cell]
    cc = (np.arange(w)[None, :] // cell).repeat(h, 0)[: rows * cell, : cols * cell]
    np.add.at(out, (cr, cc, b[: rows * cell, : cols * cell]), mag[: rows * cell, : cols * cell])
    out /= np.linalg.norm(out, axis=2, keepdims=True) + 1e-6
    return out.ravel()


def features(image: np.ndarray) -> np.ndarray:
    """A fixed feature vector (d,) float32 of an RGB image (h, w, 3) uint8."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    small = cv2.resize(gray, (32, 24), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    hog_f = hog(cv2.resize(gray, (64, 48), interpolation=cv2.INTER_AREA))
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    hist = np.asarray(
        cv2.calcHist([hsv], [0, 1, 2], None, [8, 4, 4], [0, 180, 0, 256, 0, 256]), np.float32
    ).ravel()
    hist = hist / max(float(hist.sum()), 1.0)
    # Where in the image light and texture are: row/column means of brightness and gradient.
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0)
    grad = cv2.resize(np.abs(gx), (8, 6), interpolation=cv2.INTER_AREA).ravel() / 255.0
    bright = cv2.resize(gray, (8, 6), interpolation=cv2.INTER_AREA).ravel().astype(np.float32) / 255
    return np.concatenate([small.ravel(), hog_f, hist, grad, bright]).astype(np.float32)


def greedy_l1_subset(X: np.ndarray, fraction: float = 0.1) -> np.ndarray:
    """Indices of a subset of rows of X (n, d), ~``fraction`` of them, far apart in L1.

    Greedy farthest-point selection: start with the first row, repeatedly add the row whose
    L1 distance to the selected set is largest. Stopping at ``ceil(fraction * n)`` rows is
    Eq. 1 of the paper with epsilon chosen so that |X'| / |X| = fraction.
    """
    n = len(X)
    k = max(1, int(np.ceil(fraction * n)))
    chosen = [0]
    dmin = np.abs(X - X[0]).sum(axis=1)
    while len(chosen) < k:
        i = int(np.argmax(dmin))
        chosen.append(i)
        dmin = np.minimum(dmin, np.abs(X - X[i]).sum(axis=1))
    return np.array(chosen)


@dataclass
class FailureCase:
    """One failure: the images that triggered it and the outcome of every maneuver."""

    images: list[np.ndarray]  # the failed frames before the trigger (RGB)
    recovered: dict[str, bool]  # maneuver -> recovered
    condition: str
    seed: int


class ResponseModel:
    """SVM+ and SVM- with Platt scaling over maneuvers; choose argmax p+/p-."""

    def __init__(self, C: float = 0.01) -> None:
        self.C = C
        self.classes = list(MANEUVERS)
        self.fitted: dict[str, Any] = {}

    def _svm(self, n_min: int) -> Any:
        """Standardize -> linear SVM, Platt-scaled (sigmoid calibration on 3-fold splits)."""
        from sklearn.calibration import CalibratedClassifierCV
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler
        from sklearn.svm import SVC

        svc = SVC(kernel="linear", C=self.C)
        cal = CalibratedClassifierCV(svc, method="sigmoid", cv=min(3, n_min), ensemble=False)
        return make_pipeline(StandardScaler(), cal)

    @staticmethod
    def training_sets(
        cases: list[FailureCase], fraction: float = 0.1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """X+, y+, X-, y- from counterfactual cases (each case's frames L1-thinned)."""
        xp: list[np.ndarray] = []
        xm: list[np.ndarray] = []
        yp: list[int] = []
        ym: list[int] = []
        for c in cases:
            F = np.stack([features(im) for im in c.images])
            F = F[greedy_l1_subset(F, fraction)] if len(F) > 1 else F
            for m in MANEUVERS:
                for f in F:
                    (xp if c.recovered[m] else xm).append(f)
                    (yp if c.recovered[m] else ym).append(MANEUVERS.index(m))
        return np.array(xp), np.array(yp), np.array(xm), np.array(ym)

    def fit(self, cases: list[FailureCase], fraction: float = 0.1) -> ResponseModel:
        xp, yp, xm, ym = self.training_sets(cases, fraction)
        self.fitted = {}
        for name, X, y in (("plus", xp, yp), ("minus", xm, ym)):
            counts = {c: int((y == c).sum()) for c in set(y.tolist())}
            keep = [c for c, n in counts.items() if n >= 2]  # calibration needs 2 per class
            if len(keep) >= 2:
                m = np.isin(y, keep)
                self.fitted[name] = self._svm(min(counts[c] for c in keep)).fit(X[m], y[m])
            elif len(keep) == 1:  # one maneuver only: it gets all the probability
                self.fitted[name] = keep[0]
            else:
                raise CheckpointError(
                    f"no {'recovered' if name == 'plus' else 'failed'} examples to train "
                    "on; collect more failures"
                )
        return self

    def _proba(self, name: str, f: np.ndarray) -> np.ndarray:
        """(4,) probabilities over MANEUVERS; a maneuver absent from training gets 0."""
        out = np.zeros(len(MANEUVERS))
        m = self.fitted[name]
        if isinstance(m, int):
            out[m] = 1.0
        else:
            out[m.classes_] = m.predict_proba(f)[0]
        return out

    def scores(self, image: np.ndarray) -> np.ndarray:
        """p+(y|x) / p-(y|x) for each maneuver (4,) (Eq. 2; p- floored at 1e-3)."""
        f = features(image)[None]
        return self._proba("plus", f) / np.maximum(self._proba("minus", f), 1e-3)

    def choose(self, image: np.ndarray) -> str:
        return MANEUVERS[int(np.argmax(self.scores(image)))]

    def save(self, path: Path) -> None:
        with open(path, "wb") as fh:
            pickle.dump(self, fh)


_OLD_MODULE = "sim.forest.response"  # where this module lived: pickles written then name it


class _Unpickler(pickle.Unpickler):
    """Reads pickles of this module's classes, also those written under its old path."""

    def find_class(self, module: str, name: str) -> Any:
        return super().find_class(__name__ if module == _OLD_MODULE else module, name)


def load_pickle(data: bytes) -> Any:
    """``pickle.loads`` that maps :data:`_OLD_MODULE` to this module (models, cases)."""
    import io

    return _Unpickler(io.BytesIO(data)).load()


def load_policy(path: Path) -> Any:
    """A flight policy (flight, observation) -> maneuver from a saved :class:`ResponseModel`."""
    try:
        model = load_pickle(Path(path).read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError) as e:
        raise CheckpointError(f"cannot read response model {path}: {e}; train one with "
                              "`f2f response --out model.pkl`") from e

    def policy(flight: Any, obs: Any) -> str:
        return str(model.choose(obs.image))

    return policy


SITUATIONAL = ("glare", "dark_shadows", "textureless")


def sample_config(rng: np.random.Generator) -> tuple[str, Any]:
    """A situational condition with a random sun: =U over SITUATIONAL, azimuth =U(-70, 70)."""
    from sim.forest.config import SimConfig, condition

    name = str(rng.choice(SITUATIONAL))
    cfg = condition(name, SimConfig())
    az = float(rng.uniform(-70.0, 70.0))  # sun azimuth relative to the route [deg]
    el = float(rng.uniform(8.0, 20.0)) if name == "glare" else cfg.forest.sun_elevation
    f = dataclasses.replace(cfg.forest, sun_azimuth=az, sun_elevation=el)
    pl = dataclasses.replace(cfg.planner, depth_source="true")
    mc = dataclasses.replace(cfg.maneuver, probe_every=4)
    return name, dataclasses.replace(cfg, forest=f, planner=pl, maneuver=mc)


def collect(
    n_forests: int, seconds: float, seed0: int = 100, max_cases_per_forest: int = 6
) -> list[FailureCase]:
    """Fly ``n_forests`` sampled forests; at each triggered failure replay all maneuvers."""
    from tqdm import tqdm

    from datagen.forest import make_flight

    cases: list[FailureCase] = []
    for k in tqdm(range(n_forests), desc="forests", leave=False):
        seed = seed0 + k
        name, cfg = sample_config(np.random.default_rng(seed))
        fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 10.0)
        recent: list[np.ndarray] = []
        n_frames = int(seconds * cfg.camera.fps)
        found = 0
        for _ in range(n_frames):
            obs = fl.step(None, record=False)
            failed = fl.monitor.since_fail <= cfg.failure.hold_frames
            recent = [*recent, obs.image][-8:] if failed else []
            if fl.fail_streak >= cfg.flight.trigger_frames and fl.since_resume > 16:
                snap = fl.snapshot()
                res = fl.counterfactual(snap)
                cases.append(FailureCase(list(recent), {m: r.recovered for m, r in res.items()},
                                         name, seed))
                found += 1
                # carry on from a fresh start a little ahead, as after a handled failure
                p = fl.pos()
                fl.place(fl.clear_spot(p[0] + 3.0, p[1]), 0.0)
                if found >= max_cases_per_forest:
                    break
        fl.close()
    return cases


def evaluate(model: ResponseModel, cases: list[FailureCase]) -> dict[str, float]:
    """Recovery rates on held-out cases: learned choice, random (expected), best possible."""
    learned = [c.recovered[model.choose(c.images[-1])] for c in cases]
    rand = [np.mean([c.recovered[m] for m in MANEUVERS]) for c in cases]
    best = [any(c.recovered.values()) for c in cases]
    per = {f"always_{m}": float(np.mean([c.recovered[m] for c in cases])) for m in MANEUVERS}
    return dict(n=len(cases), learned=float(np.mean(learned)), random=float(np.mean(rand)),
                oracle=float(np.mean(best)), **per)


def experiment(n_forests: int, seconds: float, cases_path: Path, out: Path) -> dict[str, float]:
    """Collect (or reload from ``cases_path``) counterfactual failures, score the learned
    choice leave-one-forest-out, save the model fitted on all cases to ``out``; the rates."""
    if cases_path.exists():
        cases = load_pickle(cases_path.read_bytes())
    else:
        cases = collect(n_forests, seconds)
        cases_path.write_bytes(pickle.dumps(cases))
    # Leave one forest out: every failure is predicted by a model that never saw its forest.
    seeds = sorted({c.seed for c in cases})
    chosen_ok: list[bool] = []
    for s in seeds:
        train = [c for c in cases if c.seed != s]
        test = [c for c in cases if c.seed == s]
        m = ResponseModel().fit(train)
        chosen_ok += [c.recovered[m.choose(c.images[-1])] for c in test]
    ResponseModel().fit(cases).save(out)
    res = evaluate(ResponseModel().fit(cases), cases)  # random / oracle / always-X rates
    res["learned"] = float(np.mean(chosen_ok))  # replace the in-sample rate by the held-out one
    res["forests"] = len(seeds)
    return res
