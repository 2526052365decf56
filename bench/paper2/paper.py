"""The paper's own numbers (real quadrotor, Sec. V), set beside the benchmark's."""

from __future__ import annotations

from typing import Final

# Fig. 7: recovery rate [fraction] of the failures, learned response vs a random maneuver.
FIG7: Final[dict[str, dict[str, float]]] = {
    "hand_flown": {"learned": 0.69, "random": 0.45},  # over 3 km hand-flown
    "flight": {"learned": 0.66, "random": 0.43},  # over 6 km of autonomous flight
}
# Fig. 8: average distance flown without intervention [m]. The text gives the learned
# system's (> 1,200 m) and the ratios: > 6x the reactive controller, > 2x the deliberative
# planner without introspection; the other bars are read as those bounds (upper bounds).
FIG8_LEARNED_M: Final = 1200.0
FIG8_RATIO: Final[dict[str, float]] = {"reactive": 6.0, "deliberative": 2.0}
FIG8_TEXT: Final = ("learned response > 1,200 m between interventions, > 6x a reactive "
                    "controller [23], > 2x the deliberative planner without introspection [14]; "
                    "the deliberative planner with introspection [2] lies between (no number "
                    "in the text)")
FOREST_DENSITY: Final = "~2 trees per 4 m x 4 m, 1.5 m/s"
LABELS: Final[dict[str, str]] = {
    "reactive": "reactive (DAgger) [23]",
    "deliberative": "deliberative [14]",
    "introspection_hover": "deliberative + introspection, hover-and-wait [2]",
    "learned_response": "deliberative + introspection + learned response (ours)",
    "random_response": "deliberative + introspection + random maneuver",
    "introspection_hover_trajectory": "hover-and-wait, trajectory-label trigger",
    "learned_response_trajectory": "learned response, trajectory-label trigger",
    "learned": "learned (CV-selected)",
    "svm_pair_paper": "SVM pair, executed only (paper)",
    "svm_pair": "SVM pair, counterfactual frames",
    "svm_pair_trigger": "SVM pair, trigger frame",
    "per_maneuver": "per-maneuver logistic",
    "svm_pair_side": "SVM pair, fc7 + left-right side statistics",
    "random": "random", "best_constant": "best constant", "oracle": "oracle",
    "linucb": "LinUCB (online)", "thompson": "Thompson (online)",
}
