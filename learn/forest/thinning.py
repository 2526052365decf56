"""Greedy L1 redundancy removal of a maneuver's frames (the paper's Eq. 1).

The paper records every frame from the failure alert until recovery or the maneuver's end
(~16 fps) and removes redundant ones greedily by the L1 distance between their fc7 feature
vectors, with the threshold epsilon chosen so that ``|X'| / |X| = 0.1``.

:func:`l1_thin` implements this as greedy farthest-point selection: start from the first
frame (the one closest to the alert), then repeatedly keep the frame farthest (in L1) from
the frames kept so far, until ``ceil(keep * n)`` are kept. The distance of the last frame
added is the epsilon of Eq. 1: every kept pair is at least epsilon apart (the
farthest-point distances never increase), and every dropped frame lies within epsilon of a
kept one, so the kept set is an epsilon-separated cover of the maneuver's frames with
exactly the requested ratio -- the threshold needs no search.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from f2f.errors import InvalidParameterError


class Thinning(NamedTuple):
    indices: np.ndarray  # (k,) int64 rows kept, in the order they were selected
    epsilon: float  # min L1 distance between kept rows (inf when one row is kept)


def keep_count(n: int, keep: float) -> int:
    """Rows kept out of ``n`` at ratio ``keep``: ``ceil(keep * n)``, at least 1 (0 if n = 0)."""
    return 0 if n == 0 else max(1, math.ceil(keep * n - 1e-9))


def l1_thin(features: npt.ArrayLike, keep: float = 0.1) -> Thinning:
    """Keep ``ceil(keep * n)`` rows of ``features`` (n, d) far apart in L1 (module doc)."""
    X = np.asarray(features, dtype=np.float64)
    if X.ndim != 2:
        raise InvalidParameterError(f"features must be (n, d), got shape {X.shape}")
    if not 0.0 < keep <= 1.0:
        raise InvalidParameterError(f"keep ratio must be in (0, 1], got {keep}")
    n = len(X)
    k = keep_count(n, keep)
    if k == 0:
        return Thinning(np.zeros(0, np.int64), math.inf)
    chosen = [0]
    dmin = np.abs(X - X[0]).sum(axis=1)
    eps = math.inf
    while len(chosen) < k:
        i = int(np.argmax(dmin))
        eps = float(dmin[i])
        chosen.append(i)
        dmin = np.minimum(dmin, np.abs(X - X[i]).sum(axis=1))
    return Thinning(np.asarray(chosen, np.int64), eps)


def l1_thin_groups(
    features: npt.ArrayLike, groups: npt.ArrayLike, keep: float = 0.1
) -> np.ndarray:
    """(n,) bool mask of rows kept when each group (one maneuver's frames, in time order)
    is thinned on its own with :func:`l1_thin`."""
    X = np.asarray(features)
    g = np.asarray(groups)
    if len(g) != len(X):
        raise InvalidParameterError(f"{len(X)} feature rows but {len(g)} group ids")
    mask = np.zeros(len(X), bool)
    for key in np.unique(g):
        rows = np.flatnonzero(g == key)
        mask[rows[l1_thin(X[rows], keep).indices]] = True
    return mask
