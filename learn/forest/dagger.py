"""DAgger (Ross, Gordon & Bagnell, 2011), the imitation learning behind the reactive
controller of the paper's Fig. 8 (its [23], Ross et al. 2013: monocular reactive flight).

Iteration 0 flies the expert and records (observation, expert action); every later
iteration flies the mixture "expert with probability beta_i, else the learner" (beta_i =
``beta0 ** i``), has the expert label every visited observation, aggregates all data so
far and refits the learner. The learner thus sees the states its own mistakes lead to,
which behaviour cloning (iteration 0 only) never does.

:func:`dagger` is independent of the simulator: ``rollout(act, beta, iteration)`` flies with
the action function ``act`` (None: the expert alone) and returns the visited observations
with the expert's labels; ``fit(observations, labels)`` returns a new action function.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from f2f.errors import InvalidParameterError

log = logging.getLogger(__name__)

Act = Callable[[Any], Any]
Rollout = Callable[[Act | None, float, int], tuple[np.ndarray, np.ndarray]]
Fit = Callable[[np.ndarray, np.ndarray], Act]


class DaggerResult(NamedTuple):
    policy: Act  # the last learner
    policies: list[Act]  # the learner after each iteration (0: behaviour cloning)
    sizes: list[int]  # aggregated dataset size after each iteration


def dagger(rollout: Rollout, fit: Fit, iterations: int, beta0: float = 0.5) -> DaggerResult:
    """Run DAgger for ``iterations`` (>= 1) rollouts (module doc)."""
    if iterations < 1 or not 0.0 <= beta0 <= 1.0:
        raise InvalidParameterError("dagger needs iterations >= 1 and beta0 in [0, 1]")
    obs_all: list[np.ndarray] = []
    lab_all: list[np.ndarray] = []
    policies: list[Act] = []
    sizes: list[int] = []
    learner: Act | None = None
    for i in range(iterations):
        beta = 1.0 if i == 0 else beta0**i
        obs, lab = rollout(learner, beta, i)
        if len(obs) != len(lab):
            raise InvalidParameterError(f"rollout {i}: {len(obs)} observations, {len(lab)} labels")
        obs_all.append(obs)
        lab_all.append(lab)
        learner = fit(np.concatenate(obs_all), np.concatenate(lab_all))
        policies.append(learner)
        sizes.append(sum(len(o) for o in obs_all))
        log.info("dagger iteration %d: beta %.2f, %d observations", i, beta, sizes[-1])
    assert learner is not None
    return DaggerResult(learner, policies, sizes)
