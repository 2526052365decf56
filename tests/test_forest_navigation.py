"""Forest navigation: depth variants, the persistent obstacle map, the discounted collision
cost, the paper's trajectory-labelling failure, distance between interventions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim.forest.camera import CameraPose, intrinsics
from sim.forest.config import CameraConfig, MapConfig, PlannerConfig, SimConfig
from sim.forest.metrics import distance_between_interventions
from sim.forest.navigation import camera_heading, trajectory_label
from sim.forest.obstacle_map import ObstacleMap, clearance_field
from sim.forest.planner import Plan, PrimitivePlanner

K = intrinsics(CameraConfig())
# camera at 1.5 m looking along +x (OpenCV axes: x right = -y world, y down = -z world)
R_FWD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
POSE = CameraPose(R_FWD, np.array([0.0, 0.0, 1.5]))


def _wall_depth(x_wall: float, y_lo: float, y_hi: float) -> np.ndarray:
    """z-depth of a vertical wall at x = x_wall spanning y in [y_lo, y_hi] (NaN elsewhere)."""
    h, w = 240, 320
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([u, v, np.ones_like(u)], -1).astype(float) @ np.linalg.inv(K).T
    d = rays @ R_FWD.T  # world direction for camera z = 1 (its x-component is 1)
    y = d[..., 1] * x_wall
    return np.where((y >= y_lo) & (y <= y_hi), x_wall, np.nan).astype(np.float32)


def _map(cfg: MapConfig | None = None) -> ObstacleMap:
    return ObstacleMap(cfg or MapConfig(), K, (-5.0, 30.0), (-10.0, 10.0), (0.8, 2.5))


def test_obstacle_map_fuses_hits_and_carves_free_space():
    m = _map()
    depth = _wall_depth(5.0, -1.0, 1.0)
    for _ in range(3):
        m.integrate(depth, POSE)
    g = m.occupied_near(np.array([0.0, 0.0]), 10.0)
    res = g.resolution

    def occ(x: float, y: float) -> bool:
        return bool(g.occupied[int((y - g.y0) / res), int((x - g.x0) / res)])

    assert occ(5.05, 0.0) and occ(5.05, 0.8)  # the wall
    L = m.L
    cell = (int((0.0 - m.y0) / res), int((3.0 - m.x0) / res))
    assert L[cell] < -MapConfig().known  # seen free in front of it
    assert not occ(3.0, 0.0) and not occ(5.05, 3.0)  # not beyond its ends
    # persistent: still there after turning away (no new evidence)
    assert occ(5.05, 0.0)


def test_unobserved_cone_is_unknown_until_observed():
    m = _map()
    g = m.occupied_near(np.array([0.0, 0.0]), 10.0, cam_pos=np.array([0.0, 0.0, 1.5]),
                        cam_heading=0.0)
    res = g.resolution
    assert g.unobserved is not None
    r0, c2 = int((0.0 - g.y0) / res), int((2.0 - g.x0) / res)
    assert g.unobserved[r0, c2] and not g.occupied[r0, c2]  # 2 m ahead: unknown
    assert not g.unobserved[r0, int((0.5 - g.x0) / res)]  # not at the apex (cone_min)
    assert not g.unobserved[int((2.0 - g.y0) / res), c2]  # outside the cone: not
    m.integrate(_wall_depth(6.0, -3.0, 3.0), POSE)  # rays through the cone to a wall at 6 m
    g = m.occupied_near(np.array([0.0, 0.0]), 10.0, cam_pos=np.array([0.0, 0.0, 1.5]),
                        cam_heading=0.0)
    assert g.unobserved is not None and not g.unobserved[r0, c2]  # observed free now
    assert math.isclose(camera_heading(POSE), 0.0, abs_tol=1e-12)


def _field_with_disc(x: float, y: float, r: float) -> tuple[np.ndarray, float, float, float]:
    m = _map()
    rows, cols = m.shape
    yy = m.y0 + (np.arange(rows) + 0.5)[:, None] * m.res
    xx = m.x0 + (np.arange(cols) + 0.5)[None, :] * m.res
    occ = np.hypot(xx - x, yy - y) < r
    from sim.forest.obstacle_map import LocalGrid

    g = LocalGrid(occ, m.x0, m.y0, m.res)
    return clearance_field(g), m.x0, m.y0, m.res


def test_discounted_cost_prefers_late_over_early_collision():
    cfg = PlannerConfig()
    pl = PrimitivePlanner(cfg)
    f_near, *o = _field_with_disc(1.8, 0.0, 0.2)  # a trunk 1.8 m ahead
    f_far, *_ = _field_with_disc(5.5, 0.0, 0.2)  # a trunk 5.5 m ahead
    f_mid, *_ = _field_with_disc(3.5, 0.0, 0.2)  # a trunk 3.5 m ahead: avoidable
    pos = np.array([0.0, 0.0])
    near = pl.plan_field(f_near, *o, pos, 0.0, 0.0)
    far = pl.plan_field(f_far, *o, pos, 0.0, 0.0)
    straight = int(np.argmin(np.abs(pl.prims.turn)))
    assert near.p_collision[straight] > 0.5 > 0.2 > far.p_collision[straight]
    mid = pl.plan_field(f_mid, *o, pos, 0.0, 0.0)
    assert mid.p_collision[mid.choice] < 0.1 < mid.p_collision[straight]  # it swerves
    # the first version's max-over-the-arc cost cannot tell them apart
    mx = PrimitivePlanner(dataclasses.replace(cfg, collision="max"))
    a = mx.plan_field(f_near, *o, pos, 0.0, 0.0).p_collision[straight]
    b = mx.plan_field(f_far, *o, pos, 0.0, 0.0).p_collision[straight]
    assert a > 0.99 and b > 0.99


def _plan(p: list[float], choice: int) -> Plan:
    a = np.array(p)
    return Plan(choice, 0.0, a, a)


def test_trajectory_label_flags_wrongly_labelled_trajectories():
    ok = trajectory_label(_plan([0.1, 0.9], 0), _plan([0.2, 0.9], 0))
    assert not ok.failed
    chosen = trajectory_label(_plan([0.1, 0.2], 0), _plan([0.9, 0.1], 1))
    assert chosen.failed and chosen.reason == "chosen"  # chose 0: free on the estimate only
    best = trajectory_label(_plan([0.3, 0.8], 0), _plan([0.3, 0.1], 1))
    assert best.failed and best.reason == "best"  # truly best 1 looked blocked


def test_distance_between_interventions_counts_censored_runs():
    est = distance_between_interventions([100.0, 200.0, 300.0], [1, 0, 2])
    assert est.mean == pytest.approx(200.0)  # 600 m / 3, the clean run's 200 m counted
    assert est.censored_runs == 1 and est.interventions == 3
    lo, hi = est.ci_poisson
    assert lo < 200.0 < hi
    blo, bhi = est.ci_bootstrap
    assert blo <= 200.0 <= bhi
    clean = distance_between_interventions([500.0, 700.0], [0, 0])
    assert math.isinf(clean.mean)
    assert clean.ci_poisson[0] == pytest.approx(2400 / 7.3778, 1e-3)  # 2D / chi2(0.975; 2)
    with pytest.raises(ValueError):
        distance_between_interventions([], [])


def test_depth_source_is_selected_by_name():
    from sim.config import apply_overrides

    for name in ("semidense", "stereo", "true", "sparse"):
        cfg = apply_overrides(SimConfig(), [f"planner.depth_source={name}"])
        assert cfg.planner.depth_source == name
    with pytest.raises(Exception, match="not one of"):
        apply_overrides(SimConfig(), ["planner.depth_source=mono"])


def _logs(d):
    """Per-forest files with the wall-clock columns and fields left out."""
    import csv
    import json

    from datagen.forest_fly import TIMING_COLUMNS

    out = {}
    for sd in sorted(d.glob("seed_*")):
        rows = list(csv.DictReader(open(sd / "frames.csv")))
        for r in rows:
            for c in TIMING_COLUMNS:
                r.pop(c)
        summ = json.loads((sd / "summary.json").read_text())
        summ = {k: v for k, v in summ.items() if not k.endswith("_ms") and k != "wall_s"}
        out[sd.name] = (rows, summ)
    return out


def test_fly_seeds_reports_a_lower_bound_when_no_intervention_happened():
    from bench.commands.fly import distance_line
    from sim.forest.metrics import distance_between_interventions

    def tot(d, n):
        e = distance_between_interventions(d, n, n_boot=200)
        return dict(seeds=list(range(len(d))), distance=e.distance,
                    interventions=e.interventions, distance_between_interventions=e.mean,
                    ci95_bootstrap_over_forests=list(e.ci_bootstrap),
                    ci95_poisson=list(e.ci_poisson))

    none = distance_line(tot([100.0, 200.0], [0, 0]))
    assert "inf" not in none and "no intervention: more than 81 m" in none  # 600 / chi2(2)
    some = distance_line(tot([100.0, 200.0], [1, 2]))
    assert some.startswith("2 forests, 300 m in the forest, 3 interventions: 100 m between")
    edge = distance_line({**tot([100.0, 200.0], [1, 2]), "outside_distance": 42.0})
    assert edge.startswith("2 forests, 300 m in the forest (42 m beyond its edge, not "
                           "counted), 3 interventions")


def test_fly_many_same_logs_serial_pool_and_ray(tmp_path):
    from datagen.forest_fly import fly_many
    from sim.forest.config import ForestConfig

    cfg = SimConfig(forest=ForestConfig(length=20.0, width=12.0),
                    planner=PlannerConfig(depth_source="stereo"))
    kw = dict(max_frames=5, condition="good")
    a = fly_many(cfg, [4, 5], 10.0, "none", tmp_path / "serial", workers=1, **kw)
    b = fly_many(cfg, [4, 5], 10.0, "none", tmp_path / "pool", workers=2, **kw)
    assert a["distance"] == b["distance"] and a["seeds"] == [4, 5]
    la, lb = _logs(tmp_path / "serial"), _logs(tmp_path / "pool")
    assert set(la) == {"seed_4", "seed_5"} and la == lb
    cov = {k: [r["band_coverage"] for r in v[0]] for k, v in la.items()}
    assert cov["seed_4"] != cov["seed_5"]  # two different forests
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        fly_many(cfg, [4, 5], 10.0, "none", tmp_path / "ray", backend="ray", **kw)
    finally:
        ray.shutdown()
    assert _logs(tmp_path / "ray") == la


def test_free_run_brakes_and_escapes():
    pl = PrimitivePlanner(PlannerConfig())
    f, *o = _field_with_disc(3.0, 0.0, 0.2)
    plan = pl.plan_field(f, *o, np.array([0.0, 0.0]), 0.0, 0.0)
    straight = int(np.argmin(np.abs(pl.prims.turn)))
    assert plan.free_run is not None
    assert 2.0 <= plan.free_run[straight] <= 2.5  # ~3 m - 0.2 m trunk - 0.6 m radius
    assert math.isinf(plan.free_run[0]) and math.isinf(plan.free_run[-1])  # sharp arcs: free
    # boxed in ahead (a wall 1 m away): the longest free run wins over the heading terms
    m = _map()
    rows, cols = m.shape
    yy = m.y0 + (np.arange(rows) + 0.5)[:, None] * m.res
    xx = m.x0 + (np.arange(cols) + 0.5)[None, :] * m.res
    from sim.forest.obstacle_map import LocalGrid

    occ = (np.abs(xx - 1.2) < 0.1) & (np.abs(yy) < 3.0) | (np.abs(yy + 1.0) < 0.1) & (xx > 0)
    g = LocalGrid(occ, m.x0, m.y0, m.res)
    p2 = pl.plan_field(clearance_field(g), m.x0, m.y0, m.res, np.array([0.0, 0.0]), 0.0, 0.0)
    assert p2.free_run is not None
    assert p2.free_run[p2.choice] == p2.free_run.max()


def test_boxed_in_turns_on_the_spot():
    """Every arc blocked within stop_at: the sharpest arc is chosen, not a straight one
    (with which a stopped vehicle would stand still forever)."""
    pl = PrimitivePlanner(PlannerConfig())
    f, *o = _field_with_disc(1.3, 0.3, 0.25)  # a trunk just ahead, a little to the left
    plan = pl.plan_field(f, *o, np.array([0.0, 0.0]), 0.0, 0.0)
    assert plan.free_run is not None and plan.free_run.max() < PlannerConfig().stop_at
    assert plan.choice in (0, len(pl.prims.turn) - 1)
    assert pl.prims.turn[plan.choice] < 0  # away from it: turn right


def test_boxed_in_keeps_turning_to_the_same_side():
    """Boxed in, the side chosen once is kept while still boxed in (held-out seed 5000 stood
    still 20 s, yawing back and forth, when the side was chosen anew each frame), and an arc
    that runs free beyond stop_at ends the escape."""
    pl = PrimitivePlanner(PlannerConfig())
    o = np.array([0.0, 0.0])
    f, *g = _field_with_disc(1.3, 0.3, 0.25)  # trunk ahead-left: turn right
    first = pl.plan_field(f, *g, o, 0.0, 0.0)
    assert first.escape == -1 and first.choice == 0
    f2, *g2 = _field_with_disc(1.3, -0.3, 0.25)  # now ahead-right: alone, it would turn left
    assert pl.plan_field(f2, *g2, o, 0.0, 0.0).escape == 1
    kept = pl.plan_field(f2, *g2, o, 0.0, 0.0, escape=first.escape)
    assert kept.escape == -1 and kept.choice == 0
    f3, *g3 = _field_with_disc(4.0, 0.0, 0.2)  # clear ahead: the escape ends
    free = pl.plan_field(f3, *g3, o, 0.0, 0.0, escape=-1)
    assert free.escape == 0 and free.choice not in (0, 77)


def test_no_standstill_at_exactly_stop_at():
    """A free run of exactly stop_at stops the vehicle, so it must also trigger the escape
    (held-out seed 2000 stood still 20 s twice with the straight arc's run at 1.0 m)."""
    cfg = PlannerConfig()
    pl = PrimitivePlanner(cfg)
    for x in np.arange(1.6, 2.2, 0.05):  # a trunk ahead, at distances around the boundary
        f, *o = _field_with_disc(float(x), 0.0, 0.2)
        plan = pl.plan_field(f, *o, np.array([0.0, 0.0]), 0.0, 0.0)
        assert plan.free_run is not None
        assert plan.free_run[plan.choice] > cfg.stop_at or plan.choice in (0, 77), x


def test_no_standstill_when_the_longest_run_is_within_stop_at():
    """The cheapest arc blocked at 0.75 m and the others at exactly stop_at (1.0 m): every
    arc stops the vehicle, so it must turn on the spot; taking the longest run instead
    stood the vehicle still on a straight arc until the stall intervention (held-out
    stereo seed 6005 at x = 175 m)."""
    cfg = PlannerConfig()
    pl = PrimitivePlanner(cfg)
    n, s = pl.prims.samples.shape[:2]
    dist = np.full((n, s), 5.0)  # sample clearances [m]
    dist[:, 3:] = 0.0  # every arc blocked from arc length 1.0 m
    mid = np.abs(pl.prims.turn) < 0.3 * np.abs(pl.prims.turn).max()
    dist[mid, 2:] = 0.55  # the straighter ones just inside the radius from 0.75 m
    plan = pl.score(dist, 0.0, 0.0)
    assert plan.free_run is not None
    cheapest = int(np.argmin(plan.cost))
    assert plan.free_run[cheapest] < plan.free_run.max() == cfg.stop_at  # the case
    assert plan.choice in (0, n - 1) and plan.escape != 0
    kept = pl.score(dist, 0.0, 0.0, escape=plan.escape)  # and it keeps that side
    assert (kept.choice, kept.escape) == (plan.choice, plan.escape)


def _integrate_full_map(m: ObstacleMap, P: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The first version's fusion (counts over the whole map), as a reference for the
    touched-cell counting; the rays' cells come from the map's own ``ray_cells``."""
    cfg = m.cfg
    n = m.shape[0] * m.shape[1]
    hit_idx, free_idx, scale = m.ray_cells(P, origin)
    n_hit = np.bincount(hit_idx, minlength=n).astype(np.float32)
    n_free = np.bincount(free_idx, minlength=n).astype(np.float32)
    n_free *= scale
    hits = (n_hit > 0) & (n_hit >= cfg.free_vote * n_free)
    free = (n_free > 0) & ~hits
    L = m.L.copy().ravel()
    L[free] -= cfg.free
    L[hits] += cfg.hit
    return np.clip(L, -cfg.clamp, cfg.clamp).reshape(m.shape)


def test_map_fusion_over_touched_cells_equals_full_map_counts():
    rng = np.random.default_rng(0)
    m = _map(MapConfig(max_free_rays=300))
    for k in range(6):
        origin = np.array([0.5 * k, rng.uniform(-1, 1), 1.5])
        P = origin + rng.uniform([-1, -6, -1.2], [12, 6, 1.5], (900, 3))
        P[:50] = P[50:100]  # repeated points: counts above one per cell
        want = _integrate_full_map(m, P, origin)
        m.integrate_points(P, origin)
        assert np.array_equal(m.L, want)
        assert (m.L != 0).any()


def test_touched_counts_equal_unique_and_bincount():
    from sim.forest.obstacle_map import touched_counts

    rng = np.random.default_rng(2)
    width = 700
    for n_hit, n_free in ((0, 40), (30, 0), (500, 4000)):
        r0, c0 = rng.integers(0, 300, 2)
        hit = (rng.integers(r0, r0 + 60, n_hit) * width + rng.integers(c0, c0 + 90, n_hit))
        free = (rng.integers(r0, r0 + 80, n_free) * width + rng.integers(c0, c0 + 50, n_free))
        cells, inv = np.unique(np.concatenate([hit, free]), return_inverse=True)
        want_hit = np.bincount(inv[:n_hit], minlength=len(cells))
        want_free = np.bincount(inv[n_hit:], minlength=len(cells))
        got = touched_counts(hit, free, width)
        assert np.array_equal(got[0], cells)
        assert np.array_equal(got[1], want_hit) and np.array_equal(got[2], want_free)
        assert got[1].dtype == np.float32


def test_norm_is_bit_identical_to_numpy():
    from sim.forest.quadrotor import _norm

    rng = np.random.default_rng(3)
    for _ in range(500):
        x = rng.normal(size=3) * 10 ** rng.uniform(-3, 3)
        assert _norm(x) == np.linalg.norm(x)


def test_cross_is_bit_identical_to_numpy():
    from sim.forest.quadrotor import _cross

    rng = np.random.default_rng(1)
    for _ in range(200):
        a, b = rng.normal(size=3) * 10 ** rng.uniform(-3, 3), rng.normal(size=3)
        assert np.array_equal(_cross(a, b), np.cross(a, b))


def test_render_needs_follow_the_consumers():
    from types import SimpleNamespace

    from sim.forest.observation import render_needs

    off = ["failure.depth_label=false", "failure.band_quality=false",
           "failure.trajectory_label=false"]
    from sim.config import apply_overrides

    def needs(src: str, sets: list[str], video: bool = False) -> tuple[bool, bool]:
        cfg = apply_overrides(SimConfig(), [f"planner.depth_source={src}", *sets])
        truth = object() if cfg.failure.trajectory_label and src != "true" else None
        nav = SimpleNamespace(source=src, truth=truth)
        return render_needs(cfg, nav, video=video)  # type: ignore[arg-type]

    for src in ("true", "semidense", "stereo", "sparse"):
        assert needs(src, []) == (True, True)  # labels on: colour and depth, as before
        assert needs(src, off, video=True) == (True, True)
    assert needs("true", off) == (False, True)
    assert needs("semidense", off) == (True, False)
    assert needs("stereo", off) == (True, False)
    assert needs("semidense", [*off, "illumination.veil=0.5"]) == (True, True)  # glare
    assert needs("true", ["failure.band_quality=false", "failure.trajectory_label=false"]) \
        == (True, True)  # the depth-quality label's sparse estimate needs colour


def test_label_free_true_depth_flight_renders_depth_only():
    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.errors import InvalidParameterError
    from sim.forest.config import ForestConfig

    cfg = apply_overrides(SimConfig(forest=ForestConfig(length=20.0, width=12.0)), [
        "planner.depth_source=true", "failure.depth_label=false",
        "failure.band_quality=false", "failure.trajectory_label=false"])
    fl = make_flight(cfg, seed=0, distance=5.0)
    try:
        for _ in range(20):
            obs = fl.step(None, record=True)
        assert obs.image.shape == (0, 0, 3) and obs.depth.shape == (240, 320)
        assert not obs.label.failed and obs.label.n_points == 0
        assert fl.stats.distance > 0.3  # it flies on the depth alone
        with pytest.raises(InvalidParameterError, match="depth_label"):
            fl.step(lambda f, o: "hover")
    finally:
        fl.close()


def test_bench_compare_flies_each_source_with_labels_on_and_off():
    from bench.bench_forest import compare

    rows = compare(["true"], "good", 0, 0.5, ["forest.length=20", "forest.width=12"])
    assert [(r["depth_source"], r["labels"]) for r in rows] == [("true", True), ("true", False)]
    # labels off: no sparse estimator, no colour render
    assert rows[1]["perception_ms"] < 0.05 < rows[0]["perception_ms"]
    assert all(r["frames"] == 8 and r["km_per_cpu_hour"] > 0 for r in rows)
    # the CPU split: the labels-off flight's perception CPU is ~0, its render a depth pass
    # alone; the stages add up to no more than the frame
    assert rows[1]["perception_cpu_ms"] < 0.1 < rows[0]["perception_cpu_ms"]
    assert rows[1]["render_cpu_ms"] < rows[0]["render_cpu_ms"]
    for r in rows:
        stages = [r[f"{k}_cpu_ms"] for k in ("render", "perception", "map_and_labels", "plan",
                                              "physics")]
        assert min(stages) >= 0 and sum(stages) <= r["cpu_frame_ms"] + 1e-6
        assert r["frames_per_cpu_s"] == pytest.approx(1e3 / r["cpu_frame_ms"])
    from bench.bench_forest import compare_table

    table = compare_table(rows)
    assert len(table) == 4 and table[2].startswith("| true | on |")


def test_bench_forest_flies_the_depth_it_is_given(tmp_path):
    """--depth sets the throughput run's planner depth (it was parsed and ignored), and a
    --set after it still wins."""
    import json

    from bench.cli import main

    tiny = ["--seconds", "0.0625", "--set", "forest.length=20", "--set", "forest.width=12"]
    for argv, want in ((["--depth", "true"], "true"),
                       (["--depth", "true", "--set", "planner.depth_source=stereo"], "stereo")):
        out = tmp_path / "t.json"
        assert main(["bench", "forest", *argv, *tiny, "--json", str(out)]) == 0
        r = json.loads(out.read_text())
        assert r["depth_source"] == want and r["frames"] == 1


def test_the_tables_fly_the_set_overrides():
    """--failure-table and --label-table passed --set to no flight (parsed, then dropped)."""
    from bench.bench_forest import failure_rates, label_rates
    from f2f.errors import InvalidParameterError

    tiny = ["forest.length=20", "forest.width=12"]
    at8 = failure_rates(["good"], [0], 0.5, 0, [*tiny, "camera.fps=8"])
    at16 = failure_rates(["good"], [0], 0.5, 0, tiny)
    assert at8["good"]["frames"] == 4 and at16["good"]["frames"] == 8
    lab = label_rates(["good"], [0], 0.5, 0, "stereo", [*tiny, "camera.fps=8"])
    assert 0 < lab["good"]["frames"] <= 4
    # on true depth nothing is judged: refused before flying (it was a numpy TypeError
    # after every flight)
    with pytest.raises(InvalidParameterError, match="with --depth true there is no"):
        label_rates(["good"], [0], 0.5, 0, "true")


def test_the_tables_say_not_measured_when_a_label_is_off(capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    """A label switched off by --set gives its rates as None / "n/a (labels off)", not 0,
    which read as "perception never failed" (issue 15)."""
    import json

    from bench.bench_forest import failure_rates, label_rates
    from bench.cli import main
    from sim.forest.record import NOT_MEASURED

    tiny = ["forest.length=20", "forest.width=12", "camera.fps=8"]
    off = failure_rates(["good"], [0], 0.25, 0, [*tiny, "failure.depth_label=false"])["good"]
    assert (off["failure_rate"], off["median_rel_error"], off["mean_coverage"],
            off["frames"]) == (None, None, None, 2)
    on = failure_rates(["good"], [0], 0.25, 0, tiny)["good"]
    assert isinstance(on["failure_rate"], float) and on["frames"] == 2
    lab = label_rates(["good"], [0], 0.25, 0, "stereo",
                      [*tiny, "failure.trajectory_label=false", "failure.band_quality=false"])
    g = lab["good"]
    assert g["frames"] == 2 and isinstance(g["depth_label_rate"], float)
    assert [g[k] for k in ("trajectory_label_rate", "both_rate", "p_traj_given_depth_ok",
                           "band_coverage", "band_rel_error")] == [None] * 5
    lab = label_rates(["good"], [0], 0.25, 0, "stereo", [*tiny, "failure.depth_label=false"])
    assert lab["good"]["depth_label_rate"] is None
    assert isinstance(lab["good"]["trajectory_label_rate"], float)

    capsys.readouterr()
    sets = [a for t in tiny for a in ("--set", t)]
    assert main(["bench", "forest", "--failure-table", "--conditions", "good", "--seeds", "0",
                 "--seconds", "0.25", "--skip", "0", *sets, "--set",
                 "failure.depth_label=false"]) == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| good")][0]
    assert row == f"| good | {NOT_MEASURED} | {NOT_MEASURED} | {NOT_MEASURED} | 2 |"
    assert json.dumps(off).count("null") == 3


def test_paired_summary_says_not_measured_for_a_label_that_was_off() -> None:
    from bench.forest_paired import summarize, table
    from sim.forest.record import NOT_MEASURED

    n = 4
    cond = dict(route="main", traj=[False] * n, reason=[""] * n, missed=[0] * n,
                false_alarm=[0] * n, depth_failed=[False] * n, coverage=[np.nan] * n)
    raw = dict(conditions={"good": dict(cond, depth_labelled=False, band_measured=False),
                           "gain": dict(cond, depth_failed=[True] * n, coverage=[0.5] * n)},
               routes={"main": dict(seed=[1, 1, 2, 2], at_risk=[False] * n,
                                    colliding=[0] * n)}, arcs=78)
    s = summarize(raw, n_boot=20)
    assert (s["good"]["depth_label_rate"], s["good"]["band_coverage"]) == (None, None)
    assert (s["gain"]["depth_label_rate"], s["gain"]["band_coverage"]) == (1.0, 0.5)
    good = table(s)[2].split("|")
    assert [c.strip() for c in good[13:15]] == [NOT_MEASURED, NOT_MEASURED]


def test_compare_table_pairs_the_label_free_row_with_its_labelled_one():
    from bench.bench_forest import compare_table

    def row(depth: str, labels: bool, km: float) -> dict:
        keys = ("km_per_wall_hour", "frames_per_cpu_s", "mean_speed", "cpu_frame_ms",
                "render_cpu_ms", "perception_cpu_ms", "map_and_labels_cpu_ms", "plan_cpu_ms",
                "physics_cpu_ms", "load_before", "load_after")
        return dict(depth_source=depth, labels=labels, km_per_cpu_hour=km,
                    **{k: 1.0 for k in keys})

    paired = compare_table([row("stereo", True, 2.0), row("stereo", False, 5.0)])
    assert paired[2].split("|")[13].strip() == "1.00"
    assert paired[3].split("|")[13].strip() == "2.50"
    # --no-labels: no labelled flight to compare with, not a ratio against another source
    alone = compare_table([row("stereo", False, 5.0), row("semidense", False, 4.0)])
    assert [r.split("|")[13].strip() for r in alone[2:]] == ["n/a", "n/a"]


SMALL_DENSE = ["forest.length=20", "forest.width=12", "forest.density=0.4",
               "forest.clear_radius=1.0"]  # seed 3: a trunk within reach from frame ~4


def test_paired_label_table_judges_each_condition_on_the_shared_route():
    """The paired table: a condition's perception in shadow of the route is its own (alone
    or beside others, every per-frame figure the same), and an estimate that *is* rendered
    depth never mislabels a trajectory, even on frames with a trunk within reach (so the
    shadow plans from the route's pose on the route's frames)."""
    from bench.forest_paired import paired_labels, summarize

    alone = paired_labels(["good"], [3], 1.0, 4, "semidense", SMALL_DENSE, progress=False)
    many = paired_labels(["glare", "good", "fault:motion_blur"], [3], 1.0, 4, "semidense",
                         SMALL_DENSE, progress=False)
    g1, g2 = alone["conditions"]["good"], many["conditions"]["good"]
    assert len(g1["coverage"]) == 16
    for key in ("traj", "reason", "missed", "false_alarm", "depth_failed", "coverage"):
        assert np.array_equal(np.asarray(g1[key]), np.asarray(g2[key])), key
    assert alone["routes"] == {"main": many["routes"]["main"]}
    # another scene (glare's sun) and another image stream: different figures
    assert many["conditions"]["glare"]["coverage"] != g2["coverage"]

    true = paired_labels(["good", "textureless"], [3], 1.0, 4, "true", SMALL_DENSE,
                         progress=False)
    s = summarize(true, n_boot=50)
    assert s["good"]["at_risk_frames"] > 0  # a trunk within reach: labelling could fail
    assert all(r["trajectory_rate"] == 0.0 for r in s.values())
    assert all(r["arc_miss"] == r["arc_false_alarm"] == 0.0 for r in s.values())
    assert s["good"]["frames"] == s["textureless"]["frames"] == 16


def test_paired_label_table_puts_fast_yaw_on_its_own_route_with_a_good_reference():
    from bench.forest_paired import _route_conditions

    routes = _route_conditions(["good", "gain", "fast_yaw"], SimConfig())
    assert [names for _, names in routes] == [["good", "gain"],
                                             ["good [fast_yaw route]", "fast_yaw"]]
    assert routes[1][0].yaw_weave_deg > 0 == routes[0][0].yaw_weave_deg
