"""Branching: save a flight's whole state and put it back, so that a failure replays
bit-exactly with each maneuver.

:func:`snapshot` saves the physics with ``mj_getState`` (``mjSTATE_INTEGRATION``) and the
Python-side state (reference path, counters, perception buffer, failure monitor, RNG state,
fault stream state, fused obstacle points); :func:`restore` puts both back.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from sim._mujoco import mujoco

if TYPE_CHECKING:
    from sim.forest.flight import ForestFlight

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class Snapshot(NamedTuple):
    mj: np.ndarray  # mj_getState(..., mjSTATE_INTEGRATION)
    py: dict[str, Any]


def snapshot(fl: ForestFlight) -> Snapshot:
    """The state of ``fl`` now (copies: flying on does not change it)."""
    st = np.empty(fl.state_size)
    mujoco.mj_getState(fl.model, fl.data, st, STATE_SPEC)
    ft = fl.frame_transform
    py = dict(
        ref=fl.reference.get_state(),
        counters=(fl.fail_streak, fl.failed_in_row, fl.since_resume, fl.frame),
        perception=fl.perception.get_state(),
        monitor=fl.monitor.get_state(),
        rng=copy.deepcopy(fl.rng.bit_generator.state),
        faults=None if ft is None else ft.get_state(),
        nav=fl.nav.get_state(),
        progress=(fl.best_x, fl.best_x_frame),
    )
    return Snapshot(st, py)


def restore(fl: ForestFlight, snap: Snapshot) -> None:
    """Put ``fl`` back into the state of ``snap`` (which stays valid for another restore)."""
    mujoco.mj_setState(fl.model, fl.data, snap.mj, STATE_SPEC)
    mujoco.mj_forward(fl.model, fl.data)
    p = snap.py
    fl.reference.set_state(p["ref"])
    fl.fail_streak, fl.failed_in_row, fl.since_resume, fl.frame = p["counters"]
    fl.perception.set_state(p["perception"])
    fl.monitor.set_state(p["monitor"])
    fl.rng.bit_generator.state = copy.deepcopy(p["rng"])
    if fl.frame_transform is not None and p["faults"] is not None:
        fl.frame_transform.set_state(p["faults"])
    fl.nav.set_state(p["nav"])
    fl.best_x, fl.best_x_frame = p["progress"]
