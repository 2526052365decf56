"""The paired trajectory-label table: every condition's perception judged on one route.

``f2f bench forest --label-table`` flies each condition on its own estimate, so each
condition flies its own route (a blind one flies straight and meets fewer trunks) and the
rate of the paper's label measures the route as much as the condition. Here the vehicle
flies one route per forest with the planner on rendered depth, and at every frame each
condition's perception runs *in shadow* from the same pose:

* its own image of that pose: conditions that change the scene (the sun, shadows, flat
  textures: a different :class:`~sim.forest.config.ForestConfig`) get their own colour
  render of the same state, the others share one; the illumination model and the camera
  fault are the condition's own post-processing of it (``ImagePipeline.frame``), with a
  generator in the same state for every condition (common random numbers);
* its own estimator, map and planner state (the semi-dense filter is multi-frame, fed that
  condition's images with the known odometry: :func:`sim.forest.observation.perceive`, the
  flight's own perception code);
* the paper's label for it, :func:`sim.forest.navigation.trajectory_label`: the primitive
  its planner chooses on its estimate against the primitives judged on a map of rendered
  depth (the route's own map, the vehicle flying on it), from the same reference pose.

A condition that changes the trajectory itself (``fast_yaw``: a yaw weave, a different
``FlightConfig``) flies its own shared route, and good light is judged on that route too
(the row ``good [fast_yaw route]``) as its paired reference: on the main route every
condition, good light included, would otherwise be weaving.

Reported per condition: the label's rate over all frames, over the frames with a trunk
within the primitives' reach (some of the 78 arcs colliding on rendered depth: P above the
label's threshold, the frames where the "chosen" failure can happen at all), the
depth-quality label's rate, and against good light on the same frames the difference with
a bootstrap interval over forests and the discordant frame counts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.forest.config import FaultConfig, SimConfig

# trajectory_label's "colliding" threshold (its default): a frame has a trunk within the
# primitives' reach when some arc's P(collision) on rendered depth is above it
REACH_P = 0.5
# per-frame lists kept per condition (trajectory label, its reason, arcs mislabelled each
# way, depth-quality label, band coverage)
KEYS = ("traj", "reason", "missed", "false_alarm", "depth_failed", "coverage")


@dataclass
class _Shadow:
    """One condition's perception in shadow of a route."""

    name: str
    cfg: SimConfig
    scene: Any  # the ForestFlight whose scene it sees (a key of the route's renders)
    images: Any
    perception: Any
    rng: np.random.Generator
    nav: Any
    traj: list[bool] = field(default_factory=list)
    reason: list[str] = field(default_factory=list)
    missed: list[int] = field(default_factory=list)  # arcs colliding on truth, free here
    false_alarm: list[int] = field(default_factory=list)  # arcs free on truth, colliding here
    depth_failed: list[bool] = field(default_factory=list)
    coverage: list[float] = field(default_factory=list)


def _route_conditions(conditions: list[str], base: SimConfig) -> list[tuple[Any, list[str]]]:
    """[(flight config, [condition names])]: one route per distinct ``FlightConfig``, the
    base's first, each led by good light as its paired reference (``good``, or
    ``good [<name> route]`` on the route of a condition that changes the flight)."""
    from sim.forest.config import condition

    routes: dict[Any, list[str]] = {base.flight: ["good"]}
    for name in conditions:
        if name != "good":
            f = condition(name, base).flight
            routes.setdefault(f, [f"good [{name} route]"]).append(name)
    return list(routes.items())


def _condition_cfg(name: str, base: SimConfig, flight: Any, depth: str) -> SimConfig:
    from sim.config import apply_overrides
    from sim.forest.config import condition

    cname = "good" if name.startswith("good [") else name
    cfg = dataclasses.replace(condition(cname, base), flight=flight)
    return apply_overrides(cfg, [f"planner.depth_source={depth}"])


def paired_labels(
    conditions: list[str], seeds: list[int], seconds: float, skip: int,
    depth: str = "semidense", sets: list[str] | None = None, progress: bool = True,
) -> dict[str, Any]:
    """Per-frame labels of every condition on shared routes (module docstring).

    Returns ``{"conditions": {name: {"route", "traj", "reason", "depth_failed",
    "coverage", "missed", "false_alarm"}}, "routes": {route: {"seed", "at_risk",
    "colliding"}}, "arcs", "interventions", "cpu_s",
    "stage_cpu_s", "frames", "route_frames"}``: per-frame lists over the counted frames of
    every seed, in order (``seed`` and ``at_risk``: a trunk within the arcs' reach on
    rendered depth, per frame of the route)."""
    import time

    from tqdm import tqdm

    from bench.bench_forest import check_runs
    from bench.commands.fly import NO_LABELS
    from datagen.forest import fault_stream
    from sim.config import apply_overrides
    from sim.forest.flight import ForestFlight, flight_streams
    from sim.forest.forest import sun_direction
    from sim.forest.imaging import ImagePipeline
    from sim.forest.navigation import Navigator, trajectory_label
    from sim.forest.observation import perceive, render
    from sim.forest.perception import DepthFromMotion

    check_runs(conditions, seeds, seconds, skip, sets)
    base = apply_overrides(SimConfig(), list(sets or []))
    routes = _route_conditions(conditions, base)
    n_frames = int(seconds * base.camera.fps)
    out: dict[str, Any] = dict(conditions={}, routes={}, interventions=0, frames=n_frames,
                               arcs=base.planner.n_primitives)
    stage = dict(route=0.0, renders=0.0, shadows=0.0)  # CPU [s] (process time: render
    # threads included) of the route (its depth render, map, plans, physics), the colour
    # renders of the scenes, and the conditions' perception, maps and plans
    cpu0 = time.process_time()
    total = len(seeds) * len(routes) * (skip + n_frames)
    bar = tqdm(total=total, desc="paired frames", leave=False, disable=not progress)
    for ri, (flight_cfg, names) in enumerate(routes):
        rkey = "main" if ri == 0 else names[1]
        rrec = out["routes"].setdefault(rkey, dict(seed=[], at_risk=[], colliding=[]))
        for seed in seeds:
            dcfg = apply_overrides(dataclasses.replace(base, flight=flight_cfg),
                                   ["planner.depth_source=true", *NO_LABELS])
            distance = seconds * base.flight.speed + 5.0
            driver = ForestFlight(dcfg, seed=seed, distance=distance)
            scenes: dict[Any, ForestFlight] = {}
            shadows: list[_Shadow] = []
            try:
                for name in names:
                    cfg = _condition_cfg(name, base, flight_cfg, depth)
                    if cfg.forest not in scenes:
                        scfg = dataclasses.replace(cfg, fault=FaultConfig(),
                                                   planner=dcfg.planner, failure=dcfg.failure)
                        scenes[cfg.forest] = ForestFlight(scfg, seed=seed, distance=distance)
                    sc = scenes[cfg.forest]
                    if not np.array_equal(sc.forest.trunks, driver.forest.trunks):
                        raise AssertionError(f"{name}: the scene's forest is not the route's")
                    rng = flight_streams(seed)[1]  # the flight's image stream
                    to_sun = -sun_direction(cfg.forest.sun_azimuth, cfg.forest.sun_elevation)
                    images = ImagePipeline(sc.camera, cfg.illumination, to_sun, sc.far, rng,
                                           fault_stream(cfg, seed))
                    nav = Navigator(cfg, sc.camera.K, (cfg.camera.height, cfg.camera.width),
                                    *driver.map_extent, truth_map=False)
                    shadows.append(_Shadow(name, cfg, cfg.forest, images,
                                           DepthFromMotion(cfg.perception, sc.camera.K),
                                           rng, nav))
                    out["conditions"].setdefault(name, dict(
                        route=rkey, depth_labelled=cfg.failure.depth_label,
                        band_measured=cfg.failure.band_quality, **{k: [] for k in KEYS}))
                right = any(s.nav.needs_right for s in shadows)
                for k in range(skip + n_frames):
                    c0 = time.process_time()
                    obs = driver.observe()  # rendered depth; the route's map fuses it
                    goal = driver.plan_heading()
                    pos, heading = driver.ref_pos.copy(), driver.ref_heading
                    truth = driver.nav.truth_plan(pos, heading, goal, obs.pose)
                    assert truth is not None
                    c1 = time.process_time()
                    renders = {}
                    for key, sc in scenes.items():
                        sc.data.qpos[:] = driver.data.qpos
                        sc.data.qvel[:] = driver.data.qvel
                        sc.data.time = driver.data.time
                        r = render(sc.model, sc.data, sc.quad, sc.images, right, (True, False))
                        r.rgb.flags.writeable = False  # shared: post-processing copies it
                        renders[key] = r._replace(depth=obs.depth, pose=obs.pose)
                    c2 = time.process_time()
                    for s in shadows:
                        o = perceive(renders[s.scene], s.images, s.perception, s.rng,
                                     s.cfg.failure, s.nav)
                        plan, _ = s.nav.plan(pos, heading, goal, obs.pose)
                        if k >= skip:
                            tl = trajectory_label(plan, truth)
                            s.traj.append(tl.failed)
                            s.reason.append(tl.reason)
                            hit_t = truth.p_collision > REACH_P
                            hit_e = plan.p_collision > REACH_P
                            s.missed.append(int((hit_t & ~hit_e).sum()))
                            s.false_alarm.append(int((hit_e & ~hit_t).sum()))
                            s.depth_failed.append(bool(o.label.failed))
                            s.coverage.append(np.nan if o.quality is None
                                              else float(o.quality.coverage))
                    c3 = time.process_time()
                    if k >= skip:
                        rrec["seed"].append(seed)
                        rrec["at_risk"].append(bool((truth.p_collision > REACH_P).any()))
                        rrec["colliding"].append(int((truth.p_collision > REACH_P).sum()))
                    driver.fly_frame(obs)
                    event = ("crash" if driver.crashed() else "too_close"
                             if driver.too_close() else "stuck" if driver.stuck() else "")
                    if event:  # the vehicle is put back ahead: every estimator restarts
                        driver.intervene(event)
                        out["interventions"] += 1
                        for s in shadows:
                            s.perception.reset()
                            s.nav.reset_perception()
                    c4 = time.process_time()
                    stage["route"] += (c1 - c0) + (c4 - c3)
                    stage["renders"] += c2 - c1
                    stage["shadows"] += c3 - c2
                    bar.update(1)
            finally:
                driver.close()
                for sc in scenes.values():
                    sc.close()
            for s in shadows:
                rec = out["conditions"][s.name]
                for key in KEYS:
                    rec[key].extend(getattr(s, key))
    bar.close()
    out["cpu_s"] = time.process_time() - cpu0
    out["stage_cpu_s"] = stage
    out["route_frames"] = total
    return out


def _counts(n_forests: int, n: int, seed: int = 0) -> np.ndarray:
    """(n, F) how often each of the F forests is drawn in each of n bootstrap resamples."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(n_forests, np.full(n_forests, 1.0 / n_forests), size=n)


def _ci(values: np.ndarray) -> tuple[float, float]:
    """95 % percentile interval of the finite bootstrap values."""
    v = values[np.isfinite(values)]
    if not len(v):
        return float("nan"), float("nan")
    lo, hi = np.percentile(v, [2.5, 97.5])
    return float(lo), float(hi)


def summarize(res: dict[str, Any], n_boot: int = 10000) -> dict[str, dict[str, Any]]:
    """The table's figures per condition from :func:`paired_labels`' per-frame lists.
    Intervals: percentile bootstrap over forests (a resample draws forests with
    replacement and pools their frames; the difference to good light resamples both on
    the same forests, the frames being the same)."""
    refs = {c["route"]: name for name, c in res["conditions"].items()
            if name == "good" or name.startswith("good [")}
    out: dict[str, dict[str, Any]] = {}
    for name, c in res["conditions"].items():
        route = res["routes"][c["route"]]
        seeds = np.asarray(route["seed"])
        forests = np.unique(seeds)
        of = seeds[None, :] == forests[:, None]  # (F, frames) frame of forest
        risk = np.asarray(route["at_risk"], bool)
        tr = np.asarray(c["traj"], bool)
        reason = np.asarray(c["reason"])
        ref = np.asarray(res["conditions"][refs[c["route"]]]["traj"], bool)
        C = _counts(len(forests), n_boot)

        def ratio(num: np.ndarray, den: np.ndarray, C: np.ndarray = C,
                  of: np.ndarray = of) -> np.ndarray:
            with np.errstate(invalid="ignore", divide="ignore"):
                return (C @ (of @ num)) / (C @ (of @ den))

        one = np.ones(len(tr))
        lo, hi = _ci(ratio(tr * 1.0, one))
        rlo, rhi = _ci(ratio((tr & risk) * 1.0, risk * 1.0))
        dlo, dhi = _ci(ratio(tr * 1.0, one) - ratio(ref * 1.0, one))
        n_risk = int(risk.sum())
        colliding = np.asarray(route["colliding"], float)
        n_arcs = res.get("arcs", 78)
        cov = np.asarray(c["coverage"], float)
        out[name] = dict(
            route=c["route"], reference=refs[c["route"]], frames=len(tr), forests=len(forests),
            trajectory_rate=float(tr.mean()), ci_low=lo, ci_high=hi,
            chosen=int((reason == "chosen").sum()), best=int((reason == "best").sum()),
            at_risk_frames=n_risk,
            rate_at_risk=float(tr[risk].mean()) if n_risk else float("nan"),
            risk_ci_low=rlo, risk_ci_high=rhi,
            failed_off_reach=int((tr & ~risk).sum()),
            # the 78 arcs' labels: of those colliding on rendered depth, the share the
            # estimate calls free; of those free, the share it calls colliding
            arc_miss=float(np.sum(c["missed"]) / colliding.sum()) if colliding.sum()
            else float("nan"),
            arc_false_alarm=float(np.sum(c["false_alarm"]) / max(
                n_arcs * len(tr) - colliding.sum(), 1.0)),
            # None: that label was off (--set failure.depth_label / band_quality=false)
            depth_label_rate=(float(np.mean(c["depth_failed"]))
                              if c.get("depth_labelled", True) else None),
            band_coverage=(float(np.nanmean(cov)) if np.isfinite(cov).any() else float("nan"))
            if c.get("band_measured", True) else None,
            diff_vs_good=float(tr.mean() - ref.mean()), diff_ci_low=dlo, diff_ci_high=dhi,
            only_this=int((tr & ~ref).sum()), only_good=int((ref & ~tr).sum()),
            forests_above_good=int(sum(tr[seeds == f].mean() > ref[seeds == f].mean()
                                       for f in forests)),
        )
    return out


def table(summary: dict[str, dict[str, float]]) -> list[str]:
    """The Markdown table of :func:`summarize`."""
    from sim.forest.record import rate_text

    lines = [
        "| condition | route | trajectory label (95 % CI over forests) | chosen / best | "
        "frames with a trunk in reach | rate there (95 % CI) | failed off reach | "
        "minus good, same frames (95 % CI) | only this / only good | forests above good | "
        "colliding arcs called free | free arcs called colliding | "
        "depth-quality label | band coverage | frames |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in summary.items():
        lines.append(
            f"| {name} | {r['route']} | {r['trajectory_rate']:.3f} ({r['ci_low']:.3f}-"
            f"{r['ci_high']:.3f}) | {r['chosen']} / {r['best']} | {r['at_risk_frames']} | "
            f"{r['rate_at_risk']:.3f} ({r['risk_ci_low']:.3f}-{r['risk_ci_high']:.3f}) | "
            f"{r['failed_off_reach']} | {r['diff_vs_good']:+.3f} ({r['diff_ci_low']:+.3f} to "
            f"{r['diff_ci_high']:+.3f}) | {r['only_this']} / {r['only_good']} | "
            f"{r['forests_above_good']} of {r['forests']} | {r['arc_miss']:.2f} | "
            f"{r['arc_false_alarm']:.3f} | {rate_text(r['depth_label_rate'])} | "
            f"{rate_text(r['band_coverage'])} | {r['frames']} |")
    return lines
