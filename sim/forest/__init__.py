"""The forest quadrotor simulator (the second paper, Sections III-IV). See docs/forest.md.

::

    from sim.forest import ForestFlight, SimConfig, condition, random_policy

    fl = ForestFlight(condition("glare"), seed=0, distance=100)
    obs = fl.step(random_policy)             # one camera frame (a maneuver runs inside)
    snap = fl.snapshot()                     # mj_getState + Python state
    outcomes = fl.counterfactual(snap)       # every maneuver replayed from the same state
"""

from sim.forest.config import SimConfig, condition
from sim.forest.constants import CONDITIONS, MANEUVERS
from sim.forest.flight import (
    ForestFlight,
    ManeuverResult,
    Observation,
    Snapshot,
    fixed_policy,
    random_policy,
)
from sim.forest.forest import Forest, build_forest

__all__ = [
    "CONDITIONS",
    "MANEUVERS",
    "Forest",
    "ForestFlight",
    "ManeuverResult",
    "Observation",
    "SimConfig",
    "Snapshot",
    "build_forest",
    "condition",
    "fixed_policy",
    "random_policy",
]
