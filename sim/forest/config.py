"""Frozen-dataclass configuration of the forest quadrotor simulator, and named conditions.

Change a field with ``dataclasses.replace`` or from the CLI with dotted overrides
(``--set illumination.gain=3``, see :mod:`sim.config`). :func:`condition` returns the
configuration of one of the named conditions whose perception-failure rate docs/forest.md
reports.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

from sim.config import (
    ANY,
    FRACTION,
    Checked,
    ConfigValueError,
    Range,
    at_least,
    between,
    positive,
)
from sim.errors import InvalidNameError, InvalidParameterError
from sim.forest.constants import CONDITIONS, DepthSource

IMAGE_PX = between(32, 4096, "px")  # smaller images leave GFTT no room for corners


@dataclass(frozen=True)
class ForestConfig(Checked):
    """A procedural forest patch; the route runs along +x from x=0 to x=length."""

    length: float = 120.0  # route length the trees cover [m]
    # patch width, centred on y = 0 [m]. 48 since 2026-12-24 (24 before): with the goal on
    # the centre line flights wander up to ~10 m off it in 500 m, and a vehicle boxed in
    # against the map's edge (the fence) has to turn back, which an unbounded forest never
    # asks (docs/forest.md, "Inside the forest")
    width: float = 48.0
    density: float = 2.0 / 16.0  # trees per m^2 (the paper: ~2 trees per 4 m x 4 m)
    min_spacing: float = 1.6  # Poisson-disc minimum trunk distance [m]
    trunk_radius: tuple[float, float] = (0.10, 0.25)  # =U(lo, hi) [m]
    trunk_height: tuple[float, float] = (7.0, 12.0)  # =U(lo, hi) [m]
    canopy_prob: float = 0.8  # P(tree has a canopy ellipsoid)
    branches_per_tree: tuple[int, int] = (0, 2)  # =randint(lo, hi) inclusive
    bush_density: float = 0.05  # undergrowth bushes per m^2
    clear_radius: float = 2.5  # no trees this close to the start [m]
    textured: bool = True  # False: flat, textureless twins of bark and ground
    shadows: bool = False  # the sun casts shadows (slower rendering)
    sun_azimuth: float = 140.0  # sun direction, degrees from +x towards +y
    sun_elevation: float = 45.0  # sun elevation above the horizon [deg]
    sun_strength: float = 0.7  # directional diffuse intensity
    ambient: float = 0.35  # ambient intensity
    cull_distance: float = 25.0  # hide forest geoms farther than this from the camera [m]
    # Stands: discs of forest where a situation holds locally instead of everywhere
    # (docs/forest.md, "Stands"). "dark": the light under them is scaled by
    # ``stand_irradiance`` (a dense stand under closed canopy); "flat": their trees, bushes
    # and ground have the flat, textureless twins of their materials. Disc radii
    # =U(stand_radius) [m], centres =U(patch), as many as cover ``stand_cover`` of the patch
    # counted without overlap, drawn from ``default_rng([stand_seed, 5712])`` (none of the
    # forest's own draws: the trees are those of the forest without stands).
    stands: Literal["none", "dark", "flat"] = "none"
    stand_cover: float = 0.35
    stand_radius: tuple[float, float] = (3.0, 7.0)
    stand_irradiance: float = 0.015
    stand_seed: int = 0

    RANGES: ClassVar[dict[str, Range]] = {
        "length": positive("m"), "width": positive("m"),
        "stand_cover": FRACTION, "stand_radius": positive("m"),
        "stand_irradiance": between(0, 1, low_open=True),
        "density": between(0, 2, "trees/m^2", low_open=True, high_open=True),
        "trunk_radius": positive("m"), "trunk_height": positive("m"),
        "canopy_prob": FRACTION, "sun_azimuth": between(-360, 360, "deg"),
        "sun_elevation": between(-90, 90, "deg"), "cull_distance": positive("m"),
    }

    def check(self) -> None:
        for name in ("trunk_radius", "trunk_height", "branches_per_tree", "stand_radius"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigValueError(name, (lo, hi), "(low, high) with low <= high",
                                       owner="ForestConfig")


@dataclass(frozen=True)
class CameraConfig(Checked):
    width: int = 320  # [px]
    height: int = 240  # [px]
    fps: float = 16.0  # the paper's frame rate [Hz]
    fovy: float = 60.0  # vertical field of view [deg] (must match the MJCF camera)
    # multisample antialiasing of the colour render (MuJoCo's vis.quality.offsamples): 4
    # as MuJoCo ships; 0 renders colour ~2.5x faster on Mesa llvmpipe (27 -> 11 ms CPU at
    # 320x240) with jagged trunk edges (docs/forest.md, "Throughput")
    antialias: int = 4

    RANGES: ClassVar[dict[str, Range]] = {
        "width": IMAGE_PX, "height": IMAGE_PX, "fps": positive("Hz"), "antialias": at_least(0),
        "fovy": between(0, 180, "deg", low_open=True, high_open=True),
    }


@dataclass(frozen=True)
class IlluminationConfig(Checked):
    """Post-processing of the rendered image for effects MuJoCo does not render."""

    gain: float = 2.5  # exposure gain before clipping at white (2.5: the forest well exposed)
    light_scale: float = 1.0  # scene irradiance scale (low light < 1); digital gain restores it
    read_noise: float = 1.0  # sensor read noise, std in 8-bit units at the sensor
    shot_noise: float = 0.3  # shot-noise scale: std = shot_noise * sqrt(signal in 8-bit units)
    bloom: float = 0.0  # bloom amplitude around the projected sun (0 none, 1 saturating)
    bloom_radius: float = 0.25  # bloom Gaussian radius, fraction of the image width
    veil: float = 0.0  # veiling glare added everywhere when the sun is in view (0..1)
    exposure_s: float = 0.004  # exposure time for rotational motion blur [s]

    RANGES: ClassVar[dict[str, Range]] = {
        "gain": positive(), "light_scale": positive(), "bloom_radius": positive(),
        "veil": FRACTION,
    }


@dataclass(frozen=True)
class PerceptionConfig(Checked):
    """Sparse monocular depth from motion: GFTT corners, pyramidal LK, triangulation."""

    max_corners: int = 600
    quality: float = 0.002  # GFTT quality level
    min_distance: int = 6  # GFTT minimum corner distance [px]
    lk_window: int = 9  # LK window [px] (small: wide windows mix a trunk with its background)
    lk_levels: int = 4  # LK pyramid levels
    fb_max_px: float = 1.0  # forward-backward LK consistency threshold [px]
    min_baseline: float = 0.3  # reference frame at least this far back [m]
    max_lookback: int = 8  # frames kept for choosing a reference
    min_parallax_deg: float = 1.0  # reject triangulations with less parallax [deg]
    max_reproj_px: float = 1.5  # reject triangulations reprojecting worse [px]
    max_depth: float = 20.0  # reject points farther than this [m]
    odometry_noise: float = 0.0  # std of the reference-pose translation error [m]

    RANGES: ClassVar[dict[str, Range]] = {
        "max_corners": at_least(1), "quality": between(0, 1, low_open=True),
        "lk_window": at_least(3, "px"), "lk_levels": at_least(0),
        "fb_max_px": positive("px"), "max_lookback": at_least(1),
        "max_reproj_px": positive("px"), "max_depth": positive("m"),
    }


@dataclass(frozen=True)
class SemiDenseConfig(Checked):
    """Semi-dense inverse-depth filter (the paper's [14]; ``sim/forest/semidense.py``)."""

    min_gradient: float = 6.0  # Sobel gradient magnitude (grey levels / px) of an observed pixel
    min_baseline: float = 0.3  # reference frame at least this far back [m]
    max_lookback: int = 8  # frames kept for choosing a reference
    dis_preset: Literal["fast", "medium"] = "medium"  # cv2.DISOpticalFlow preset
    fb_max_px: float = 0.0  # forward-backward flow check [px] (0: none; 1 px did not help)
    flow_px: float = 0.7  # std of a DIS flow match along the epipolar line [px]
    max_epipolar_px: float = 1.5  # flow matches farther from the epipolar line are outliers
    predict_var: float = 1e-4  # inverse-depth variance added per propagation [1/m^2]
    outlier_sigma: float = 2.5  # prior and observation disagreeing by more are not fused
    max_rel_std: float = 0.12  # report a pixel when std(rho)/rho is below this
    forget_var: float = 0.5  # drop a pixel whose inverse-depth variance exceeds this
    max_depth: float = 20.0  # [m]

    RANGES: ClassVar[dict[str, Range]] = {
        "min_gradient": at_least(0), "min_baseline": positive("m"),
        "max_lookback": at_least(1), "flow_px": positive("px"),
        "max_epipolar_px": positive("px"), "outlier_sigma": positive(),
        "max_rel_std": positive(), "forget_var": positive(), "max_depth": positive("m"),
    }


@dataclass(frozen=True)
class StereoConfig(Checked):
    """A second, right camera (``fpv_right`` in the MJCF) and OpenCV semi-global matching."""

    baseline: float = 0.12  # must match the MJCF camera offset [m]
    num_disparities: int = 48  # multiple of 16 (48 px: depth down to ~0.5 m)
    block_size: int = 5
    uniqueness: int = 25  # 10 (the usual) left false near matches in the canopy: below
    min_texture: float = 0.0  # no match where the block's mean |d/dx| is below (0: off)
    max_depth: float = 20.0  # [m]

    RANGES: ClassVar[dict[str, Range]] = {
        "baseline": positive("m"), "num_disparities": at_least(16),
        "block_size": at_least(1), "max_depth": positive("m"),
    }


@dataclass(frozen=True)
class FailureConfig(Checked):
    """Ground-truth perception failure per frame, against rendered true depth."""

    max_rel_error: float = 0.08  # fail when the median relative depth error exceeds this
    min_coverage: float = 0.35  # fail when fewer image cells with structure hold estimates
    min_points: int = 30  # fail with fewer valid points than this
    grid: tuple[int, int] = (6, 8)  # coverage cells (rows, cols)
    structure_depth: float = 20.0  # a cell has structure when its median true depth is below
    hold_frames: int = 0  # keep the flag raised this many frames after it clears
    # the depth-quality label above (the sparse GFTT + LK estimate against rendered depth;
    # maneuvers trigger on it). Off (with band_quality and trajectory_label off too), a
    # flight renders only what its planner needs: depth alone for the true source, colour
    # alone for the others (ForestFlight.render_needs)
    depth_label: bool = True
    band_quality: bool = True  # measure the planner's depth in its band each frame
    trajectory_label: bool = True  # the paper's label: plan on rendered depth too, compare

    RANGES: ClassVar[dict[str, Range]] = {
        "min_coverage": FRACTION, "grid": at_least(1), "structure_depth": positive("m"),
    }


@dataclass(frozen=True)
class PlannerConfig(Checked):
    """Receding-horizon selection among motion primitives (the paper's weighted cost)."""

    n_primitives: int = 78
    length: float = 6.0  # primitive length [m]
    max_turn_deg: float = 90.0  # end-heading change of the sharpest primitive [deg]
    samples: int = 24  # points checked per primitive
    w_collision: float = 10.0  # weight of collision probability
    w_heading: float = 0.5  # weight of |heading change| / pi
    w_goal: float = 3.0  # weight of |end heading - goal heading| / pi
    resolution: float = 0.1  # occupancy grid cell [m]
    extent: tuple[float, float] = (10.0, 8.0)  # grid forward range, half width [m]
    altitude_band: float = 1.0  # points within this of the flight altitude are obstacles [m]
    min_height: float = 0.8  # points lower than this are ground or undergrowth [m]
    min_hits: int = 3  # points in a 3x3-cell neighbourhood that make a cell occupied
    robot_radius: float = 0.6  # inflation [m]
    sigma: float = 0.1  # softness of the collision probability [m]
    # unused since every source fuses into the persistent map (kept: older configs load)
    memory_frames: int = 16
    # Where the planner's depth comes from (docs/forest.md, "Depth variants"): "semidense"
    # (monocular inverse-depth filter, the paper's), "stereo" (a second camera, SGBM: the
    # labelled upper bound), "true" (rendered depth: the oracle; the failure label then
    # judges the sparse estimate, as the failure table always has), "sparse" (GFTT+LK
    # two-view triangulation, the first version).
    depth_source: DepthSource = "semidense"  # one of constants.DEPTH_SOURCES
    # Collision term: "discounted" weighs each sample's collision probability by
    # exp(-t / tau) with t its time along the arc at the flight speed (near obstacles and
    # short times-to-collision dominate), "max" is the first version's plain max over the arc.
    collision: Literal["discounted", "max"] = "discounted"
    tau: float = 1.5  # time-to-collision scale of the discount [s]
    speed: float = 1.5  # speed at which the discount's times are reckoned [m/s]
    # Braking on time to collision: the chosen arc's free run (to its first sample with
    # p > 0.5) below brake_from slows the reference linearly, to a stop at stop_at [m]
    brake_from: float = 2.5
    stop_at: float = 1.0

    RANGES: ClassVar[dict[str, Range]] = {
        "n_primitives": at_least(2), "length": positive("m"),
        "max_turn_deg": between(0, 180, "deg"), "samples": at_least(2),
        "resolution": positive("m"), "extent": positive("m"), "robot_radius": positive("m"),
        "sigma": positive("m"), "memory_frames": at_least(1), "tau": positive("s"),
        "brake_from": positive("m"), "stop_at": at_least(0, "m"),
    }


@dataclass(frozen=True)
class MapConfig(Checked):
    """The planner's persistent world-frame obstacle map (``sim/forest/obstacle_map.py``)."""

    resolution: float = 0.1  # cell [m]
    stride: int = 3  # back-project every this many pixels of the depth map
    hit: float = 0.6  # log-odds added by an obstacle point in a cell (once per frame)
    free: float = 0.3  # log-odds removed by a ray passing through a cell (once per frame)
    clamp: float = 3.0  # log-odds bound
    occupied: float = 1.0  # occupied above this log-odds
    known: float = 0.25  # known free below minus this (one free observation)
    free_margin: float = 0.3  # rays carve free space up to this short of their point [m]
    max_free_range: float = 8.0  # and at most this far [m]
    max_free_rays: int = 1500  # rays carving free space per frame (an even subset)
    free_vote: float = 0.5  # a cell is hit this frame when its points >= this x its rays
    cone_deg: float = 8.0  # unobserved cone ahead: half-angle [deg] (0 range: off)
    cone_min: float = 1.0  # from this far ahead [m]
    cone_range: float = 3.5  # to this far [m]
    cone_speed: float = 0.3  # flying into it: at least this fraction of the flight speed
    window: float = 10.0  # half size of the planner's window [m]
    # How far the map reaches beyond the trees' band |y| <= forest.width / 2 [m]. Beyond
    # the map counts as occupied, so this is the flight area's fence: the first versions had
    # 2 m, a free strip beside the last trees that flights drifted into and followed
    # (docs/forest.md, "Inside the forest").
    beyond_edge: float = 0.0

    RANGES: ClassVar[dict[str, Range]] = {
        "resolution": positive("m"), "stride": at_least(1), "hit": positive(),
        "free": positive(), "clamp": positive(), "max_free_range": positive("m"),
        "cone_deg": between(0, 60, "deg"), "cone_range": at_least(0, "m"),
        "window": positive("m"), "beyond_edge": at_least(0, "m"),
    }


@dataclass(frozen=True)
class ControllerConfig(Checked):
    """Cascaded position -> thrust vector -> SO(3) attitude controller."""

    kp: tuple[float, float, float] = (6.0, 6.0, 8.0)  # position gains [1/s^2]
    kd: tuple[float, float, float] = (4.0, 4.0, 5.0)  # velocity gains [1/s]
    max_tilt_deg: float = 35.0
    kr: tuple[float, float, float] = (2.0, 2.0, 0.6)  # attitude gains [N m / rad]
    kw: tuple[float, float, float] = (0.25, 0.25, 0.12)  # rate gains [N m s / rad]

    RANGES: ClassVar[dict[str, Range]] = {"max_tilt_deg": between(0, 90, "deg",
                                                                  low_open=True)}


@dataclass(frozen=True)
class ManeuverConfig(Checked):
    """The paper's recovery maneuvers, sandwiched between hovers."""

    hover_before: float = 1.0  # [s]
    duration: float = 5.0  # [s]
    hover_after: float = 1.0  # [s]
    translate_speed: float = 0.1  # [m/s]
    rotate_deg: float = 45.0  # [deg] over `duration`
    probe_baseline: float = 0.3  # forward baseline of the probe view that judges recovery [m]
    probe_every: int = 2  # judge recovery every this many frames
    # the hover point is pulled back by speed * overshoot_s (the position controller's
    # measured overshoot stopping from 1.5 m/s: 0.26 m), then away from mapped obstacles
    overshoot_s: float = 0.17

    RANGES: ClassVar[dict[str, Range]] = {
        "duration": positive("s"), "rotate_deg": ANY, "probe_every": at_least(1),
    }


@dataclass(frozen=True)
class FlightConfig(Checked):
    speed: float = 1.5  # [m/s] (the paper)
    altitude: float = 1.5  # [m]
    # "Dangerously close": a rotor tip closer than this to a trunk surface (the tips are
    # 0.23 m from the centre, so the body centre within 0.33 m) [m]. The first version
    # used 0.25 m from the body centre: 2 cm from the tips.
    tip_clearance: float = 0.10
    stall_s: float = 20.0  # intervention "stuck": no 1 m of progress in this long [s]
    max_failed_recoveries: int = 3  # intervention after this many successive failures
    trigger_frames: int = 3  # successive failed frames that trigger a recovery maneuver
    yaw_weave_deg: float = 0.0  # camera yaw weave amplitude (fast_yaw condition) [deg]
    yaw_weave_period: float = 1.5  # [s]
    warmup_frames: int = 16  # frames flown before failures may trigger (speed ramp)
    # The goal the planner steers for: a point this far ahead of the vehicle on the forest's
    # centre line y = 0 [m]. 0: the first versions' goal, (route + 50 m, 0), which pulls a
    # vehicle at the forest's edge back by ~1 deg, so flights drifted out of the trees
    # (|y| > width / 2) and flew along the edge (docs/forest.md, "Inside the forest").
    goal_lookahead: float = 30.0
    # Distance counts as flown *in the forest* (what distance between interventions uses)
    # only while the body centre is at least this far inside the trees' band,
    # |y| <= forest.width / 2 - edge_margin [m]; the rest is logged as outside_distance.
    edge_margin: float = 1.0

    RANGES: ClassVar[dict[str, Range]] = {
        "speed": positive("m/s"), "altitude": positive("m"), "trigger_frames": at_least(1),
        "yaw_weave_period": positive("s"), "goal_lookahead": at_least(0.0, "m"),
        "edge_margin": at_least(0.0, "m"),
    }


@dataclass(frozen=True)
class FaultConfig(Checked):
    """A camera fault from ``faults/`` scheduled on the camera stream ("" for none)."""

    name: str = ""
    severity: int = 3  # faults.params_for(name, severity): 1 (mild) .. 5 (severe)

    RANGES: ClassVar[dict[str, Range]] = {"severity": between(1, 5)}


@dataclass(frozen=True)
class SimConfig(Checked):
    forest: ForestConfig = field(default_factory=ForestConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    illumination: IlluminationConfig = field(default_factory=IlluminationConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    semidense: SemiDenseConfig = field(default_factory=SemiDenseConfig)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    failure: FailureConfig = field(default_factory=FailureConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    map: MapConfig = field(default_factory=MapConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    maneuver: ManeuverConfig = field(default_factory=ManeuverConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)

    def validate(self) -> SimConfig:
        """The config itself (every section checked its values when it was built)."""
        return self


def _glare(cfg: SimConfig) -> SimConfig:
    # Low sun straight ahead, with bloom and veiling glare whenever it is in view.
    f = dataclasses.replace(cfg.forest, sun_azimuth=0.0, sun_elevation=12.0, sun_strength=0.9)
    il = dataclasses.replace(cfg.illumination, bloom=1.0, veil=0.8)
    return dataclasses.replace(cfg, forest=f, illumination=il)


def condition(name: str, base: SimConfig | None = None) -> SimConfig:
    """The configuration of a named condition (``CONDITIONS`` or ``fault:<family>``).

    ``fault:<family>[@severity]`` schedules that ``faults/`` family on the camera stream at
    the given severity (1..5, default 3).
    """
    cfg = base or SimConfig()
    if name.startswith("fault:"):
        family, _, sev = name.removeprefix("fault:").partition("@")
        try:
            severity = int(sev) if sev else 3
        except ValueError:
            severity = -1
        if not family or not 1 <= severity <= 5:
            raise InvalidParameterError(
                f"condition {name!r}: use 'fault:<family>' or 'fault:<family>@<severity>' "
                "with a severity 1..5, e.g. 'fault:motion_blur@3'"
            )
        return dataclasses.replace(cfg, fault=FaultConfig(name=family, severity=severity))
    if name == "good":
        return cfg
    if name == "gain":  # over-exposure: 8x the normal exposure clips most of the scene
        il = dataclasses.replace(cfg.illumination, gain=8.0 * cfg.illumination.gain)
        return dataclasses.replace(cfg, illumination=il)
    if name == "glare":
        return _glare(cfg)
    if name == "low_light":  # 1.5% of the light; digital gain brings it back with the noise
        il = dataclasses.replace(cfg.illumination, light_scale=0.015, exposure_s=0.03)
        return dataclasses.replace(cfg, illumination=il)
    if name == "dark_shadows":  # shadows, strong low sun, no ambient light; the exposure
        # (1.6x) is set by the sunlit patches, so the shadows fall into the sensor's noise
        f = dataclasses.replace(
            cfg.forest,
            shadows=True,
            ambient=0.0,
            sun_strength=1.0,
            sun_elevation=38.0,
            sun_azimuth=25.0,
        )  # backlit, out of view
        il = dataclasses.replace(cfg.illumination, gain=1.6 * cfg.illumination.gain, read_noise=3.0)
        return dataclasses.replace(cfg, forest=f, illumination=il)
    if name == "textureless":
        return dataclasses.replace(cfg, forest=dataclasses.replace(cfg.forest, textured=False))
    if name == "fast_yaw":  # +-40 deg yaw weave at 1.6 s (peak ~160 deg/s), 15 ms exposure
        fl = dataclasses.replace(cfg.flight, yaw_weave_deg=40.0, yaw_weave_period=1.6)
        il = dataclasses.replace(cfg.illumination, exposure_s=0.015)
        return dataclasses.replace(cfg, flight=fl, illumination=il)
    raise InvalidNameError(
        f"unknown condition {name!r}; use one of {list(CONDITIONS)} or 'fault:<family>' with a "
        "family from faults.names()"
    )


def peak_yaw_rate(cfg: FlightConfig) -> float:
    """Peak yaw rate of the weave [rad/s]."""
    return math.radians(cfg.yaw_weave_deg) * 2.0 * math.pi / cfg.yaw_weave_period
