"""Fault injection into frame streams: onset, duration, intermittency, composition.

A :class:`FaultSchedule` is a list of :class:`FaultEvent` applied in order to each frame::

    sched = FaultSchedule([
        FaultEvent("gaussian_noise", {"sigma": 2.0, "mode": "uint8_wrap"}, onset=1.0),
        FaultEvent("dropped_frame", probability=0.1),              # 10% of frames black
        FaultEvent("blur", {"k": 60}, onset=2.0, duration=0.5, on=0.1, off=0.2),
        FaultEvent("frozen_frame", onset=4.0, duration=1.0),      # holds the frame at 4.0 s
    ], seed=7)
    for i, frame in enumerate(camera):  # 16 fps
        faulty = sched(frame, i / 16)
    sched.reset()  # before a new stream

Seeding: frame ``t`` uses generators derived from ``(seed, event index, round(t * 1e6))``,
one for the per-frame gate and one for the fault, so the same seed and time give the same
bytes whatever the call order or frame rate, and different frames get different noise.

State: a fault whose spec is ``stateful`` (``frozen_frame``) keeps state, the held frame
(its ``hold`` parameter says which); events later in the list act on
the held frame, earlier ones fed it. Put ``frozen_frame`` last to freeze the faulty frame, as
the paper's code did. One schedule per camera stream (or call ``reset()`` between streams).

A camera stream with one fault at a severity (the forest flight's ``frame_transform``):
``camera_schedule(name, severity, seed, width)``, pixel-sized parameters scaled to the width.

Single frames (the Panda episode's ``image_transform`` hook): ``sched.as_transform(t)``
returns ``(rgb, rng) -> rgb`` evaluating the events at time ``t`` with the episode's ``rng``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from faults.base import ImageTransform, _run, check_image, names, params_for, spec
from faults.errors import InvalidNameError, InvalidParameterError

_EPS = 1e-9  # [s] tolerance on window boundaries (frame times are i / fps)


@dataclass(frozen=True)
class FaultEvent:
    """One fault in a stream: what, when, how often."""

    fault: str  # a name from faults.names()
    params: Mapping[str, Any] = field(default_factory=dict)  # validated and completed on init
    onset: float = 0.0  # [s] stream time the fault starts
    duration: float = math.inf  # [s] how long it lasts after onset
    on: float | None = None  # [s] intermittent: on-period; None = continuous
    off: float = 0.0  # [s] intermittent: off-period after each on-period
    probability: float = 1.0  # per-frame probability of acting inside an on-window

    def __post_init__(self) -> None:
        s = spec(self.fault)
        object.__setattr__(self, "params", s.validate(dict(self.params)))
        for name in ("onset", "duration", "off"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or math.isnan(v) or v < 0:
                raise InvalidParameterError(f"FaultEvent.{name}={v!r}: valid: [0, inf] seconds")
        if self.on is not None and (not isinstance(self.on, (int, float)) or not
                                    0 < self.on < math.inf):
            raise InvalidParameterError(f"FaultEvent.on={self.on!r}: valid: (0, inf) s or None")
        if not 0.0 <= self.probability <= 1.0:
            raise InvalidParameterError(
                f"FaultEvent.probability={self.probability!r}: valid: [0, 1]"
            )

    def in_window(self, t: float) -> bool:
        """Whether ``t`` [s] is inside the onset/duration window and an on-period."""
        if t < self.onset - _EPS or t >= self.onset + self.duration - _EPS:
            return False
        if self.on is None:
            return True
        phase = (t - self.onset + _EPS) % (self.on + self.off)
        return phase < self.on

    def to_dict(self) -> dict[str, Any]:
        return {"fault": self.fault, "params": dict(self.params), "onset": self.onset,
                "duration": None if math.isinf(self.duration) else self.duration,
                "on": self.on, "off": self.off, "probability": self.probability}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> FaultEvent:
        d = dict(d)
        if d.get("duration") is None:
            d["duration"] = math.inf
        return FaultEvent(**d)


def _time_key(t: float) -> int:
    if not isinstance(t, (int, float, np.floating, np.integer)) or not math.isfinite(t) or t < 0:
        raise InvalidParameterError(f"t={t!r}: stream time must be a finite number >= 0 seconds")
    return int(round(float(t) * 1e6))  # [us]


class FaultSchedule:
    """Applies a list of :class:`FaultEvent` to a frame stream: ``schedule(frame, t)``."""

    def __init__(self, events: Sequence[FaultEvent], seed: int = 0) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError(f"seed={seed!r}: valid: an integer >= 0")
        for e in events:
            if not isinstance(e, FaultEvent):
                raise InvalidParameterError(f"events must be FaultEvent, got {type(e).__name__}")
        self.events: tuple[FaultEvent, ...] = tuple(events)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        """Forget held frames: call before a new stream."""
        n = len(self.events)
        self._held: list[np.ndarray | None] = [None] * n
        self._acting: list[bool] = [False] * n
        self._prev_input: list[np.ndarray | None] = [None] * n

    def get_state(self) -> dict[str, Any]:
        """A copy of the stream state (held frames), for branching a simulation."""
        return {"held": [None if h is None else h.copy() for h in self._held],
                "acting": list(self._acting),
                "prev_input": [None if p is None else p.copy() for p in self._prev_input]}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (copied, so the state can be reused)."""
        n = len(self.events)
        if any(len(state[k]) != n for k in ("held", "acting", "prev_input")):
            raise InvalidParameterError(f"state is for a schedule of another length than {n}")
        self._held = [None if h is None else np.array(h) for h in state["held"]]
        self._acting = [bool(a) for a in state["acting"]]
        self._prev_input = [None if p is None else np.array(p) for p in state["prev_input"]]

    def _rng(self, i: int, key: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, i, key, stream])

    def acting(self, t: float) -> list[bool]:
        """Which events act on the frame at ``t`` (window and per-frame gate); no state."""
        key = _time_key(t)
        out = []
        for i, e in enumerate(self.events):
            act = e.in_window(t)
            if act and e.probability < 1.0:
                act = bool(self._rng(i, key, 0).random() < e.probability)
            out.append(act)
        return out

    def __call__(self, frame: np.ndarray, t: float) -> np.ndarray:
        """The faulty frame at stream time ``t`` [s] (a new array; ``frame`` is not modified)."""
        x = check_image(frame)
        key = _time_key(t)
        acting = self.acting(t)
        for i, e in enumerate(self.events):
            s = spec(e.fault)
            act = acting[i]
            if s.stateful:  # a held frame (frozen_frame): the schedule keeps the state
                held = self._held[i]
                if held is not None and held.shape != x.shape:
                    raise InvalidParameterError(
                        f"frame shape {x.shape} differs from the held frame {held.shape}: "
                        "use one FaultSchedule per camera, or reset() between streams"
                    )
                prev = self._prev_input[i]
                if e.params["hold"] == "previous":
                    self._prev_input[i] = x.copy()
                if act and not self._acting[i]:  # a new frozen run starts
                    if e.params["hold"] == "previous" and prev is not None:
                        self._held[i] = prev
                    else:
                        self._held[i] = x.copy()
                elif not act:
                    self._held[i] = None
                self._acting[i] = act
                held = self._held[i]
                if act and held is not None:
                    x = held
                continue
            if act:
                x = _run(s, x, e.params, self._rng(i, key, 1))
        return x.copy() if x is frame or any(x is h for h in self._held) else x

    def as_transform(self, t: float = 0.0) -> ImageTransform:
        """``(rgb, rng) -> rgb`` for a single frame at time ``t``, drawing from the given rng.

        This is the Panda episode's ``image_transform`` hook. Stateless: a frozen frame is the
        frame itself.
        """
        _time_key(t)

        def transform(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            x = check_image(rgb)
            for e in self.events:
                act = e.in_window(t)
                if act and e.probability < 1.0:
                    act = bool(rng.random() < e.probability)
                if act and not spec(e.fault).stateful:
                    x = _run(spec(e.fault), x, e.params, rng)
            return x.copy() if x is rgb else x

        return transform

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable description (datasets store it)."""
        return {"seed": self.seed, "events": [e.to_dict() for e in self.events]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> FaultSchedule:
        return FaultSchedule([FaultEvent.from_dict(e) for e in d["events"]], seed=d["seed"])

    def __repr__(self) -> str:
        return f"FaultSchedule(seed={self.seed}, events={list(self.events)!r})"


def scale_pixel_params(name: str, params: Mapping[str, Any], scale: float) -> dict[str, Any]:
    """Scale the pixel-sized parameters of a fault defined for 640-wide frames by ``scale``.

    Severities are defined for 480x640 frames (docs/faults.md); for another width, every
    parameter declared ``Param(pixels=True)`` (blur kernels and radii, motion lengths,
    occlusion radii, texture cell sizes) scales with it.
    """
    keys = tuple(p.name for p in spec(name).params if p.pixels)  # Param(pixels=True)
    out = dict(params)
    for k in keys:
        v = out.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        out[k] = max(1, int(round(v * scale))) if isinstance(v, int) else float(v) * scale
    return out


def camera_schedule(name: str, severity: int, seed: int = 0, width: int = 640) -> FaultSchedule:
    """One fault ``name`` acting on every frame of a camera stream ``width`` pixels wide.

    The parameters are ``params_for(name, severity)`` with the pixel-sized ones scaled to
    ``width`` (:func:`scale_pixel_params`); the schedule keeps the stream state frozen
    frames need and draws from ``seed`` and the frame time, so a branch replays exactly.

    Raises:
        InvalidNameError: ``name`` is not a registered fault (the message lists them).
    """
    if name not in names():
        raise InvalidNameError(f"unknown camera fault {name!r}; faults.names() gives {names()}")
    params = scale_pixel_params(name, dict(params_for(name, severity)), width / 640.0)
    return FaultSchedule([FaultEvent(fault=name, params=params)], seed=seed)
