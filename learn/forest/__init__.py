"""Learning for the forest quadrotor (the second paper): introspection, failure responses.

* :mod:`learn.forest.introspection` -- the spatio-temporal ConvNet that predicts perception
  failure from the camera stream, its fc7 features, and the linear-SVM failure score;
* :mod:`learn.forest.thinning` -- greedy L1 redundancy removal of a maneuver's frames (Eq. 1);
* :mod:`learn.forest.policies` -- the paper's SVM pair with the Platt ratio (Eq. 2),
  per-maneuver classifiers, random / best-constant / oracle baselines;
* :mod:`learn.forest.bandit` -- LinUCB and linear Thompson sampling, online, with regret;
* :mod:`learn.forest.dagger` -- DAgger, for the reactive controller;
* :mod:`learn.forest.stats` -- bootstrap and paired intervals (forest-clustered);
* :mod:`learn.forest.data` -- failures with counterfactual outcomes, maneuver frames.
"""

from learn.forest.bandit import ContextMap, LinearThompson, LinUCB, regret_exponent, run_online
from learn.forest.dagger import dagger
from learn.forest.data import FailureSet, FrameSet
from learn.forest.introspection import (
    Frames,
    IntrospectionConfig,
    IntrospectionNet,
    Introspector,
    LinearScore,
    lead_times,
)
from learn.forest.policies import (
    ConstantPolicy,
    OraclePolicy,
    PerManeuver,
    RandomPolicy,
    SVMPair,
    expected_recovery,
)
from learn.forest.stats import Interval, bootstrap_mean, paired_difference, wilson
from learn.forest.thinning import Thinning, l1_thin, l1_thin_groups

__all__ = [
    "ConstantPolicy", "ContextMap", "FailureSet", "FrameSet", "Frames", "IntrospectionConfig",
    "IntrospectionNet", "Introspector", "Interval", "LinUCB", "LinearScore", "LinearThompson",
    "OraclePolicy", "PerManeuver", "RandomPolicy", "SVMPair", "Thinning", "bootstrap_mean",
    "dagger", "expected_recovery", "l1_thin", "l1_thin_groups", "lead_times",
    "paired_difference", "regret_exponent", "run_online", "wilson",
]
