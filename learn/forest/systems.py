"""Closed-loop forest flights of the paper's Fig. 8 systems, on the same forests.

Every system flies the same forest (seed) under the same drawn situation
(:mod:`datagen.forest_conditions`) along +x until ``route`` metres or ``max_seconds`` of
simulated time, and is intervened on as the paper counts it (:mod:`sim.forest.flight`): a
crash, a rotor tip closer than ``flight.tip_clearance`` to a trunk, or ``max_failed_recoveries``
successive failed recoveries; after one the vehicle is put back on a clear spot ahead.

* ``reactive`` -- the paper's [23]: camera image in, heading command out, no map; the
  network of :mod:`learn.forest.reactive`, learned by DAgger (:func:`dagger_reactive`) from
  an expert that flies the deliberative planner on rendered true depth;
* ``deliberative`` -- the 78-primitive planner on depth from motion, no introspection:
  perception failures are never noticed, only their crashes;
* ``introspection_hover`` -- the same planner with introspection (the paper's [2]): when
  the introspection model alarms on ``trigger_frames`` successive frames the vehicle stops
  and hovers for a maneuver's length, judging perception by the same probes as a maneuver
  (hover and wait: recovered when a probe succeeds);
* ``learned_response`` -- introspection and the learned failure response: the maneuver the
  policy picks from the alarm frame's response features;
* ``random_response`` -- introspection and a uniformly drawn maneuver (Fig. 7b's baseline);
* ``introspection_hover_trajectory``, ``learned_response_trajectory`` -- the same two
  responses triggered by another score on the introspection network's features (the
  paper's trigger: the failure of the trajectory label, :data:`TRIGGERED`), taken from
  ``Components.triggers``; everything else as their model-triggered versions.

Only public methods of :class:`~sim.forest.flight.ForestFlight` are called, plus the
post-maneuver resume that ``ForestFlight.step`` does (:func:`_resume`) and the navigator's
planner, which the reactive system replaces by its network (:func:`reactive_flight`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch

from f2f.errors import InvalidNameError, InvalidParameterError
from learn.forest.introspection import Frames, MotionStream, thumbnail
from learn.forest.reactive import ReactiveConfig, ReactiveNet, fit_reactive, predict_turn
from sim.forest.constants import MANEUVERS

log = logging.getLogger(__name__)

BASE_SYSTEMS: tuple[str, ...] = ("reactive", "deliberative", "introspection_hover",
                                 "learned_response", "random_response")
FIG8: tuple[str, ...] = BASE_SYSTEMS[:4]  # the paper's four bars
# system -> (the response it flies, the trigger source it responds to): the trigger's
# detector is ``Components.triggers[source]`` (same network, another alarm score)
TRIGGERED: dict[str, tuple[str, str]] = {
    "introspection_hover_trajectory": ("introspection_hover", "trajectory"),
    "learned_response_trajectory": ("learned_response", "trajectory"),
}
SYSTEMS: tuple[str, ...] = (*BASE_SYSTEMS, *TRIGGERED)
RESPONDING = ("introspection_hover", "learned_response", "random_response", *TRIGGERED)
HOVER = "hover"


def response_of(system: str) -> tuple[str, str | None]:
    """(the response system ``system`` flies, its trigger source; None: the introspection
    model's own trigger label)."""
    return TRIGGERED.get(system, (system, None))


class FlightOutcome(NamedTuple):
    system: str
    seed: int
    family: str  # the situation's condition family
    distance: float  # flown in flight mode [m]
    progress: float  # x reached along the route [m]
    interventions: int
    crashes: int
    too_close: int
    failed_recoveries: int  # interventions after max_failed_recoveries failed responses
    alarms: int  # introspection alarms that started a response
    maneuvers: int  # responses flown (hovers included)
    recovered: int  # responses that recovered perception
    sim_s: float  # simulated time [s]
    frames: int  # camera frames in flight mode
    failed_frames: int  # frames whose ground-truth perception label failed
    completed: bool  # reached the route's end (else stopped by max_seconds)
    wall_s: float
    responses: list[tuple[str, bool]]  # (maneuver, recovered) in order

    def as_dict(self) -> dict[str, Any]:
        d = self._asdict()
        d["responses"] = [list(r) for r in self.responses]
        return d


# -- the reactive controller online ------------------------------------------------------
class OnlineReactive:
    """A :class:`ReactiveNet` used frame by frame: ``push(image)`` returns the heading
    change [rad] it commands; ``reset()`` at a segment's start (no motion history)."""

    def __init__(self, net: ReactiveNet) -> None:
        self.net = net.eval()
        self.cfg = net.config.net
        self.stream = MotionStream(self.cfg)

    def reset(self) -> None:
        self.stream.reset()

    def push(self, image: np.ndarray) -> float:
        rgb, flo = self.stream.push(image)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return float(predict_turn(self.net, rgb, flo)[0])
        finally:
            torch.set_num_threads(threads)


class ReactivePlanner:
    """Stands in for the primitive planner of a flight's navigator (``fl.nav.planner``, the
    one the flight plans with): flies the primitive nearest to the heading change
    ``command`` (set each frame), ignoring the obstacle map (no braking: every arc's free
    run is infinite). With ``expert`` set, the real planner is also asked (on the field the
    navigator passes, the map of rendered true depth in the DAgger flights) and its heading
    change kept in ``expert_turn``; ``use_expert`` then flies the expert's choice instead.
    :func:`reactive_flight` installs it."""

    def __init__(self, planner: Any) -> None:
        self.inner = planner
        self.prims = planner.prims
        self.arc = planner.arc
        self.command = 0.0
        self.expert = False
        self.use_expert = False
        self.expert_turn = 0.0

    def plan_field(self, field: np.ndarray, x0: float, y0: float, res: float,
                   pos: np.ndarray, heading: float, goal_heading: float,
                   escape: int = 0) -> Any:
        """:meth:`sim.forest.planner.PrimitivePlanner.plan_field`'s interface."""
        return self._choose(lambda: self.inner.plan_field(field, x0, y0, res, pos, heading,
                                                          goal_heading, escape))

    def plan(self, points_world: np.ndarray, pos: np.ndarray, heading: float,
             goal_heading: float, altitude: float) -> Any:
        """:meth:`sim.forest.planner.PrimitivePlanner.plan`'s interface (obstacle points)."""
        return self._choose(lambda: self.inner.plan(points_world, pos, heading, goal_heading,
                                                    altitude))

    def _choose(self, expert: Callable[[], Any]) -> Any:
        if self.expert:
            p = expert()
            self.expert_turn = float(self.prims.turn[p.choice])
            if self.use_expert:
                return p
        i = int(np.argmin(np.abs(self.prims.turn - self.command)))
        return _plan(i, self.prims, len(self.prims.turn))


def _plan(i: int, prims: Any, n: int) -> Any:
    from sim.forest.planner import Plan

    return Plan(i, float(prims.curvature[i]), np.zeros(n), np.zeros(n),
                free_run=np.full(n, math.inf))


def reactive_flight(fl: Any) -> ReactivePlanner:
    """Make flight ``fl`` fly a :class:`ReactivePlanner` (returned; set its ``command``
    each frame): it replaces the navigator's planner, and the navigator's cap on the speed
    into the unobserved cone is off (a reactive controller has no map; the map is still
    fused, for the expert)."""
    wrap = ReactivePlanner(fl.nav.planner)
    fl.nav.planner = wrap
    fl.nav.cone = False
    return wrap


# -- responses -----------------------------------------------------------------------------
def hover_and_wait(fl: Any) -> Any:
    """Hover in place for a maneuver's length, probing as a maneuver does; recovered at the
    first successful probe (a :class:`~sim.forest.flight.ManeuverResult` named "hover")."""
    from sim.forest.flight import ManeuverResult
    from sim.forest.maneuvers import total_duration
    from sim.forest.quadrotor import hover

    mc = fl.cfg.maneuver
    n = int(round(total_duration(mc) / fl.frame_dt))
    first = int(round(mc.hover_before / fl.frame_dt))
    ref = hover(fl.pos(), fl.yaw())
    labels = []
    for k in range(n):
        if k >= first and (k - first) % mc.probe_every == 0:
            lab, _ = fl.probe(depth=False)  # the observation is not read
            labels.append(lab)
            if not lab.failed:
                return ManeuverResult(HOVER, True, k, k + 1, False, tuple(labels))
        fl.quad.step(fl.data, ref, n=fl.steps_per_frame)
        fl.frame += 1
        if fl.crashed():
            return ManeuverResult(HOVER, False, -1, k + 1, True, tuple(labels))
    return ManeuverResult(HOVER, False, -1, n, False, tuple(labels))


def _resume(fl: Any) -> None:
    """What ``ForestFlight.step`` does after a response: a fresh perception buffer (the
    fused obstacle points stay, they are in the world frame) and the reference re-anchored
    at the vehicle, from a standstill."""
    fl.fail_streak = 0
    fl.since_resume = 0
    fl.perception.reset()
    fl.ref_pos = fl.pos()
    fl.ref_heading = fl.yaw()
    fl.ref_speed = 0.0


Chooser = Callable[[Any, Any], str]  # (flight, observation) -> maneuver name or HOVER


def respond(fl: Any, obs: Any, choose: Chooser, log_: list[tuple[str, bool]]) -> str:
    """The paper's response loop: a maneuver, and while it fails a new one chosen on the
    view then, until recovery, a crash, or ``max_failed_recoveries`` failures (both end in
    an intervention, returned as its kind; "" when recovered)."""
    failed = 0
    event = ""
    while True:
        name = choose(fl, obs)
        res = hover_and_wait(fl) if name == HOVER else fl.run_maneuver(name)
        fl.stats.maneuvers += 1
        log_.append((name, bool(res.recovered)))
        if res.crashed:
            event = "crash"
            break
        if res.recovered:
            fl.stats.recovered += 1
            break
        failed += 1
        if failed >= fl.cfg.flight.max_failed_recoveries:
            event = "failed_recoveries"
            break
        obs = fl.observe()  # the view the next choice is made on
    if event:
        fl.intervene(event)
    else:
        _resume(fl)
    return event


# -- one flight ----------------------------------------------------------------------------
@dataclass
class Components:
    """What the systems need: the introspection detector (``datagen.forest_failures``'s
    Detector protocol), the learned policy (response features (n, d), thumbnails
    (n, h, w, 3) and the vehicle's obstacle-map features (n, 16),
    :func:`datagen.forest_failures.alarm_map_features` -> maneuver indices), the reactive
    network, and the detectors of other trigger sources by name (:data:`TRIGGERED`; e.g.
    :class:`learn.forest.introspection.LabelDetector` on the trajectory label)."""

    detector: Any = None
    choose_learned: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None
    reactive: ReactiveNet | None = None
    triggers: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


def fly_system(system: str, situation: Any, seed: int, route: float, max_seconds: float,
               parts: Components) -> FlightOutcome:
    """Fly ``system`` (:data:`SYSTEMS`) through forest ``seed`` under ``situation``."""
    from datagen.forest_frames import make_flight

    if system not in SYSTEMS:
        raise InvalidNameError(f"unknown system {system!r}; use one of {list(SYSTEMS)}")
    response, source = response_of(system)
    if system in RESPONDING and parts.detector is None:
        raise InvalidParameterError(f"system {system!r} needs the introspection detector")
    if source is not None and source not in parts.triggers:
        raise InvalidParameterError(f"system {system!r} needs the {source!r} trigger's "
                                    f"detector (have {sorted(parts.triggers)})")
    if response == "learned_response" and parts.choose_learned is None:
        raise InvalidParameterError(f"system {system!r} needs the learned policy")
    if system == "reactive" and parts.reactive is None:
        raise InvalidParameterError("system 'reactive' needs the reactive network")
    t0 = time.perf_counter()
    cfg = situation.cfg
    fl = make_flight(situation, seed, route)
    det = (None if system not in RESPONDING else parts.detector if source is None
           else parts.triggers[source])
    ctrl = OnlineReactive(parts.reactive) if system == "reactive" else None  # type: ignore[arg-type]
    wrap = reactive_flight(fl) if ctrl is not None else None
    choose = _chooser(response, det, parts)
    responses: list[tuple[str, bool]] = []
    alarms = 0
    try:
        fl.place(fl.clear_spot(0.0, 0.0), 0.0)
        if det is not None:
            det.reset()
        streak, since = 0, 0
        while fl.progress() < route and fl.data.time < max_seconds:
            obs = fl.observe()
            failed = fl.monitor(obs.label)
            fl.stats.frames += 1
            fl.stats.flight_frames += 1
            fl.stats.failed_frames += int(failed)
            since += 1
            if det is not None:
                score = float(det.push(obs.image))
                streak = streak + 1 if det.alarm(score) else 0
                if streak >= cfg.flight.trigger_frames and since > cfg.flight.warmup_frames:
                    alarms += 1
                    respond(fl, obs, choose, responses)
                    det.reset()
                    streak, since = 0, 0
                    continue
            if ctrl is not None and wrap is not None:
                wrap.command = ctrl.push(obs.image)
            fl.fly_frame(obs)
            event = "crash" if fl.crashed() else "too_close" if fl.too_close() else ""
            if event:
                fl.intervene(event)
                if det is not None:
                    det.reset()
                if ctrl is not None:
                    ctrl.reset()
                streak, since = 0, 0
        st = fl.stats
        return FlightOutcome(
            system, int(seed), situation.family, float(st.distance), float(fl.progress()),
            int(st.interventions), int(st.crashes), int(st.too_close),
            int(st.failed_recoveries), alarms, int(st.maneuvers), int(st.recovered),
            float(fl.data.time), int(st.flight_frames), int(st.failed_frames),
            bool(fl.progress() >= route), time.perf_counter() - t0, responses)
    finally:
        fl.close()


def _chooser(system: str, det: Any, parts: Components) -> Chooser:
    """The response choice of ``system`` (a response system, :func:`response_of`), on the
    response features of ``det``, the detector that triggered it."""
    if system == "introspection_hover":
        return lambda fl, obs: HOVER
    if system == "random_response":
        return lambda fl, obs: str(fl.policy_rng.choice(MANEUVERS))
    if system == "learned_response":
        pick = parts.choose_learned
        assert det is not None and pick is not None

        def learned(fl: Any, obs: Any) -> str:
            th = thumbnail(obs.image, det.intro.cfg)
            x = det.response_features(th[None])
            # the map features as the failure collector stores them at the alarm
            from datagen.forest_failures import alarm_map_features

            return MANEUVERS[int(pick(x, th[None], alarm_map_features(fl)[None])[0])]

        return learned
    return lambda fl, obs: MANEUVERS[0]  # never called: the system does not respond


# -- DAgger for the reactive controller ------------------------------------------------------
class DaggerData(NamedTuple):
    frames: Frames  # every visited frame (labels empty), segments per flight and reset
    turn: np.ndarray  # (N,) the expert's heading change [rad] at each frame
    sizes: list[int]  # aggregated frames after each iteration
    net: ReactiveNet  # the last learner
    history: list[dict[str, Any]]  # per iteration: beta, frames, interventions, distance


def dagger_reactive(situations: list[tuple[int, Any]], seconds: float, iterations: int,
                    cfg: ReactiveConfig, beta0: float = 0.5, seed: int = 0) -> DaggerData:
    """DAgger (:mod:`learn.forest.dagger`) in the simulator: iteration ``i`` flies every
    (seed, situation) of ``situations`` for ``seconds`` with, at each frame, the expert's
    command with probability ``beta0 ** i`` (1 at iteration 0) and the learner's otherwise;
    the expert (the primitive planner on rendered true depth) labels every visited frame,
    and the learner is refitted on all frames so far."""
    import dataclasses

    from datagen.forest_frames import make_flight

    if iterations < 1 or not situations:
        raise InvalidParameterError("dagger_reactive needs iterations >= 1 and situations")
    thumbs: list[np.ndarray] = []
    segs: list[int] = []
    turns: list[float] = []
    sizes: list[int] = []
    hist: list[dict[str, Any]] = []
    rng = np.random.default_rng([seed, 17])
    net: ReactiveNet | None = None
    seg = 0
    for it in range(iterations):
        beta = 1.0 if it == 0 else beta0**it
        ctrl = OnlineReactive(net) if net is not None else None
        inter, dist = 0, 0.0
        for s, sit in situations:
            pl = dataclasses.replace(sit.cfg.planner, depth_source="true")
            sit_t = dataclasses.replace(sit, cfg=dataclasses.replace(sit.cfg, planner=pl))
            fl = make_flight(sit_t, s, seconds * sit.cfg.flight.speed + 20.0)
            wrap = reactive_flight(fl)
            wrap.expert = True
            try:
                fl.place(fl.clear_spot(0.0, 0.0), 0.0)
                if ctrl is not None:
                    ctrl.reset()
                seg += 1
                for _ in range(int(round(seconds * sit.cfg.camera.fps))):
                    obs = fl.observe()
                    th = thumbnail(obs.image, cfg.net)
                    wrap.use_expert = ctrl is None or bool(rng.random() < beta)
                    if ctrl is not None:
                        wrap.command = ctrl.push(obs.image)
                    fl.fly_frame(obs)
                    thumbs.append(th)
                    segs.append(seg)
                    turns.append(wrap.expert_turn)
                    if fl.crashed() or fl.too_close():
                        fl.intervene("crash" if fl.crashed() else "too_close")
                        inter += 1
                        seg += 1
                        if ctrl is not None:
                            ctrl.reset()
                dist += float(fl.stats.distance)
            finally:
                fl.close()
        sizes.append(len(thumbs))
        frames = _frames(thumbs, segs)
        net = fit_reactive(frames, np.asarray(turns), dataclasses.replace(cfg, seed=cfg.seed + it))
        hist.append({"iteration": it, "beta": beta, "frames": len(thumbs),
                     "interventions": inter, "distance": dist})
        log.info("dagger %d: beta %.2f, %d frames, %d interventions over %.0f m", it, beta,
                 len(thumbs), inter, dist)
    assert net is not None
    return DaggerData(_frames(thumbs, segs), np.asarray(turns), sizes, net, hist)


def _frames(thumbs: list[np.ndarray], segs: list[int]) -> Frames:
    seg = np.asarray(segs)
    n = len(seg)
    return Frames(np.stack(thumbs), Frames.prev_from_segments(seg), np.zeros((n, 0), np.float32),
                  np.array(["dagger"] * n, object), seg)


# -- the censored-aware summary of Fig. 8 -------------------------------------------------------
def distance_per_intervention(distance: npt.ArrayLike, interventions: npt.ArrayLike,
                              rng: np.random.Generator, reps: int = 2000,
                              level: float = 0.95) -> dict[str, float]:
    """Total distance over total interventions across flights (each flight censored at its
    end: the distance after its last intervention counts, with no intervention), with a
    percentile bootstrap interval over flights (forests). A resample without interventions
    has an unbounded ratio (inf); ``lower_bound`` is True when no flight was intervened on
    (the estimate is then the total distance, a lower bound)."""
    d = np.asarray(distance, float)
    k = np.asarray(interventions, float)
    if len(d) == 0 or len(d) != len(k):
        raise InvalidParameterError("distance_per_intervention needs one distance and one "
                                    "intervention count per flight")
    total_i = float(k.sum())
    est = float(d.sum() / total_i) if total_i > 0 else float(d.sum())
    idx = rng.integers(0, len(d), (reps, len(d)))
    ds, ks = d[idx].sum(1), k[idx].sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(ks > 0, ds / np.maximum(ks, 1e-12), math.inf)
    a = (1 - level) / 2
    lo, hi = np.quantile(r, [a, 1 - a], method="inverted_cdf")  # no interpolation into inf
    return {"mean": est, "lo": float(lo), "hi": float(hi),
            "n": int(len(d)), "distance": float(d.sum()), "interventions": int(total_i),
            "lower_bound": bool(total_i == 0)}
