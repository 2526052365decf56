"""The failure-response learning problem as arrays: failures with counterfactual outcomes,
and the frames recorded during maneuvers (the paper's training images).

A *failure* is one introspection alert in flight. The simulator replays it with each of the
four maneuvers from the saved state, so every failure has the outcome of every maneuver
(``recovered``, the paper's "recovered at any time during the maneuver"); the paper could
observe one. Column ``m`` of ``recovered`` is maneuver ``MANEUVERS[m]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from f2f.errors import InvalidParameterError
from sim.forest.constants import MANEUVERS

N_ARMS = len(MANEUVERS)


@dataclass(frozen=True)
class FailureSet:
    """``n`` failures: the trigger frame's features and every maneuver's outcome."""

    x: np.ndarray  # (n, d) float features of the frame that raised the alert
    recovered: np.ndarray  # (n, 4) bool, recovered[i, m]: maneuver m recovered failure i
    group: np.ndarray  # (n,) int forest seed (failures of one forest are correlated)
    condition: np.ndarray  # (n,) str condition the forest was flown under
    executed: np.ndarray | None = None  # (n,) int maneuver the flight executed (-1: none)
    side: np.ndarray | None = None  # (n, k) left-right statistics of the trigger frame
    # (n, 16) the vehicle's obstacle-map features at the alarm (sim.forest.map_features)
    map: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.x)
        if self.x.ndim != 2 or self.recovered.shape != (n, N_ARMS):
            raise InvalidParameterError(
                f"FailureSet needs x (n, d) and recovered (n, {N_ARMS}); got {self.x.shape} "
                f"and {self.recovered.shape}")
        if len(self.group) != n or len(self.condition) != n:
            raise InvalidParameterError("FailureSet: group and condition need one entry per row")
        if self.side is not None and len(self.side) != n:
            raise InvalidParameterError("FailureSet: side needs one row per failure")
        if self.map is not None and len(self.map) != n:
            raise InvalidParameterError("FailureSet: map needs one row per failure")

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, rows: np.ndarray) -> FailureSet:
        ex = None if self.executed is None else self.executed[rows]
        side = None if self.side is None else self.side[rows]
        mp = None if self.map is None else self.map[rows]
        return FailureSet(self.x[rows], self.recovered[rows], self.group[rows],
                          self.condition[rows], ex, side, mp)


@dataclass(frozen=True)
class FrameSet:
    """Frames recorded during maneuvers, each labelled with its maneuver and its outcome.

    The paper's X+ is ``x[recovered]`` and X- is ``x[~recovered]``, both labelled by
    ``maneuver``. ``failure`` indexes the :class:`FailureSet` the frame belongs to.
    """

    x: np.ndarray  # (m, d) float features
    failure: np.ndarray  # (m,) int row of the failure in its FailureSet
    maneuver: np.ndarray  # (m,) int index into MANEUVERS
    recovered: np.ndarray  # (m,) bool, whether that maneuver recovered that failure
    side: np.ndarray | None = None  # (m, k) left-right statistics of each frame

    def __post_init__(self) -> None:
        m = len(self.x)
        cols = (self.failure, self.maneuver, self.recovered,
                *(() if self.side is None else (self.side,)))
        if any(len(a) != m for a in cols):
            raise InvalidParameterError("FrameSet: every column needs one entry per frame")

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, rows: np.ndarray) -> FrameSet:
        return FrameSet(self.x[rows], self.failure[rows], self.maneuver[rows],
                        self.recovered[rows], None if self.side is None else self.side[rows])

    def of_failures(self, failures: np.ndarray) -> FrameSet:
        """The frames of the given failure rows, re-indexed to ``0..len(failures)-1``."""
        remap = -np.ones(int(max(self.failure.max(initial=-1), failures.max(initial=-1))) + 1,
                         np.int64)
        remap[failures] = np.arange(len(failures))
        keep = np.isin(self.failure, failures)
        fs = self.subset(np.flatnonzero(keep))
        return FrameSet(fs.x, remap[fs.failure], fs.maneuver, fs.recovered, fs.side)
