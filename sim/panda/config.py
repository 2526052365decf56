"""Configuration of the Panda color-match simulator (frozen dataclasses, SI units).

Change with ``dataclasses.replace`` or dotted CLI overrides (``--set perception.s_min=80``,
see :mod:`sim.config`). Every threshold states its unit. The camera look height, object
sizes, HSV bounds and morphology are the knobs a calibration to the paper's Table I turns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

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
from sim.errors import InvalidNameError

# Image sizes [px]: below 64 px a 4 cm cube at the look height covers fewer pixels than the
# detector's smallest blob; 4096 bounds the offscreen buffer (and 36 MB per RGB frame).
IMAGE_PX = between(64, 4096, "px")

# An HSV hue interval on OpenCV's 0..179 scale; lo > hi wraps through 0 (red).
HueRange = tuple[int, int]


TABLE_TEXTURES = ("", "grain")


@dataclass(frozen=True)
class SceneConfig(Checked):
    table_height: float = 0.4  # [m] world z of the table top (the arm base stands on it)
    cube_size: float = 0.04  # [m] cube edge length
    cube_density: float = 800.0  # [kg/m^3] (a 4 cm cube weighs 51 g)
    cube_friction: float = 1.0  # [-] sliding friction coefficient of cubes
    # [m] static cylinder radius (its top is the place target). Calibrated (was 0.04): a
    # blurred cube blob still shifts the grasp ~1.5 cm at low K; 5 cm tolerates that.
    cylinder_radius: float = 0.05
    cylinder_height: float = 0.03  # [m] static cylinder height; must differ from cube_size
    area_x: tuple[float, float] = (0.36, 0.64)  # [m] world x range of object centers
    area_y: tuple[float, float] = (-0.22, 0.22)  # [m] world y range of object centers
    min_spacing: float = 0.105  # [m] minimum center-to-center distance of any two objects
    layout_max_tries: int = 5000  # rejection-sampling draws before giving up (then raise)
    # Object colors (RGB, 0..1), the same for a color's cube and cylinder.
    rgb: tuple[tuple[str, tuple[float, float, float]], ...] = (
        ("red", (0.85, 0.08, 0.08)),
        ("green", (0.10, 0.65, 0.15)),
        ("blue", (0.10, 0.20, 0.85)),
        ("yellow", (0.90, 0.80, 0.08)),
    )

    # Appearance (sim/panda/appearance.py), drawn per seed from stream [seed, 4]; the
    # defaults leave the scene as it always rendered. table_texture: "" (plain grey) or
    # "grain" (a procedural laminate texture of the table top, fixed); table_tint: each RGB
    # channel of the table's color scaled by U(1 - t, 1 + t) per seed [-].
    table_texture: str = ""
    table_tint: float = 0.0
    # The top light's diffuse intensity per seed: U(lo, hi) [-] (0.55 is the fixed default);
    # its direction tilted from vertical by U(0, light_tilt_deg) at a uniform azimuth [deg].
    light_diffuse: tuple[float, float] = (0.55, 0.55)
    light_tilt_deg: float = 0.0
    # Every light's intensity (the headlight's ambient and diffuse, the top light's diffuse,
    # after its per-seed draw) times this [-]: the sensor's exposure, applied to the scene's
    # radiance before the render clips it. MuJoCo's fixed-function lighting clamps the lit
    # color at 1 before a texture multiplies it (the table) but an untextured object's lit
    # color is its final color: with a light sum above 1 (0.35 + 0.45 + the top light's
    # 0.45-0.7 here) the table saturates at its texture's color while every object's dominant
    # channels clip at 255, so objects look brighter against the table than their colors
    # say and a yellow face is (255, 255, B). At or below 1 / (light sum) nothing clamps and
    # this is a plain exposure. 1.0: the scene as it always rendered.
    light_scale: float = 1.0

    RANGES: ClassVar[dict[str, Range]] = {
        "table_tint": between(0.0, 0.5), "light_diffuse": between(0.0, 2.0),
        "light_tilt_deg": between(0.0, 80.0, "deg"),
        "light_scale": between(0.0, 4.0, low_open=True),
        "table_height": between(0.0, 2.0, "m"), "cube_size": between(0.0, 0.08, "m",
                                                                      low_open=True),
        "cube_density": positive("kg/m^3"), "cylinder_radius": positive("m"),
        "cylinder_height": positive("m"), "area_x": ANY, "area_y": ANY,
        "min_spacing": positive("m"), "layout_max_tries": at_least(1), "rgb": FRACTION,
    }

    def check(self) -> None:
        if self.cylinder_height == self.cube_size:
            raise ConfigValueError("cylinder_height", self.cylinder_height,
                                   f"!= scene.cube_size ({self.cube_size}): depth tells a cube "
                                   "from a cylinder by height", owner="SceneConfig")
        if self.table_texture not in TABLE_TEXTURES:
            raise InvalidNameError(f"unknown scene.table_texture {self.table_texture!r}; use "
                                   f"one of {TABLE_TEXTURES}")
        if self.light_diffuse[0] > self.light_diffuse[1]:
            raise ConfigValueError("light_diffuse", self.light_diffuse,
                                   "(low, high) with low <= high", owner="SceneConfig")
        for name, (lo, hi) in (("area_x", self.area_x), ("area_y", self.area_y)):
            if not lo < hi:
                raise ConfigValueError(name, (lo, hi), "(low, high) with low < high [m]",
                                       owner="SceneConfig")


@dataclass(frozen=True)
class CameraConfig(Checked):
    height: int = 480  # [px] wrist image rows
    width: int = 640  # [px] wrist image columns
    fovy: float = 45.0  # [deg] wrist camera vertical field of view
    look_xy: tuple[float, float] = (0.5, 0.0)  # [m] world xy the look pose centers on
    # [m] wrist camera height above the table top at the look pose. Calibrated (was 0.60):
    # the cube's top face is ~4% larger in pixels, so box blur wipes its saturation out at
    # K ~ 64-70 (the paper's Table I) instead of ~60-66.
    look_height: float = 0.58
    overview_height: int = 480  # [px] overview camera image rows
    overview_width: int = 640  # [px]
    # The wrist RGB sensor (sim/panda/appearance.py), per seed from stream [seed, 4], applied
    # to the rendered frame before any fault (it is the clean image): exposure gain
    # log-uniform in [1/e, e] for exposure = e; white balance: each channel's gain U(1 - w,
    # 1 + w); noise: Gaussian with variance read_noise^2 + shot_noise * level [levels^2].
    # The defaults are the ideal sensor the scene always had.
    exposure: float = 1.0
    white_balance: float = 0.0
    read_noise: float = 0.0  # [uint8 levels]
    shot_noise: float = 0.0  # [uint8 levels per level]

    RANGES: ClassVar[dict[str, Range]] = {
        "exposure": between(1.0, 4.0), "white_balance": between(0.0, 0.5),
        "read_noise": between(0.0, 64.0, "levels"), "shot_noise": between(0.0, 16.0),
        "height": IMAGE_PX, "width": IMAGE_PX, "overview_height": IMAGE_PX,
        "overview_width": IMAGE_PX, "fovy": between(0, 180, "deg", low_open=True,
                                                    high_open=True),
        "look_xy": ANY, "look_height": between(0.0, 1.5, "m", low_open=True),
    }


PERCEPTION_METHODS = ("depth_band", "blob_centroid", "contours")
PAD_CONTACTS = ("box", "tip")


@dataclass(frozen=True)
class PerceptionConfig(Checked):
    # How cube and cylinder are found in a color mask (sim/panda/perception.py):
    # "depth_band": top-face pixels of the clean-depth height bands, shape-checked (a fault
    #   removes detections, rarely moves them);
    # "blob_centroid": the paper's naive RGB pipeline: connected blobs of the color mask,
    #   each named cube or cylinder by the clean depth at its centroid, the largest of each
    #   kind kept (a fault moves detections: merged, eroded or spurious blobs).
    # "contours": the paper's detector (the "paper" profile): external contours of the
    #   color mask, image point = contour centroid, extent = the longest side of its
    #   min-area rectangle in meters at the centroid's depth; the cube is the contour whose
    #   extent is nearest the cube's size, the cylinder the one nearest its diameter (a
    #   color's two roles go to two different contours; one contour takes the role it fits
    #   better and the other is missed); 3D = the depth at the centroid pixel; yaw = the
    #   cube contour's min-area rectangle (yaw_from_depth=False).
    method: str = "depth_band"
    # Hue interval per color [OpenCV hue units, 0..179]; lo > hi wraps (red).
    hue: tuple[tuple[str, HueRange], ...] = (
        ("red", (170, 8)),
        ("green", (45, 80)),
        ("blue", (105, 130)),
        ("yellow", (20, 35)),
    )
    s_min: int = 120  # [0..255] minimum HSV saturation of an object pixel
    v_min: int = 50  # [0..255] minimum HSV value of an object pixel
    # [px] median-filter aperture on the RGB before HSV (odd; 0: off). Calibrated: 3, and no
    # opening: the paper code's uint8_wrap noise saturates 25-37% of channel values, which a
    # 5x5 opening turns into no mask at any sigma; after a 3x3 median the cylinder's mask
    # density falls below min_fill / (pi/4) near sigma 2.35 (docs/dataset.md, Calibration).
    median_px: int = 3
    open_kernel_px: int = 0  # [px] side of the square kernel of the morphological opening (0: off)
    close_kernel_px: int = 0  # [px] side of the kernel of a closing after the opening (0: off)
    height_tol: float = 0.006  # [m] a pixel is on a top face if within this of its height
    min_cube_area_px: int = 250  # [px] smallest accepted cube top-face blob
    min_cylinder_area_px: int = 600  # [px] smallest accepted cylinder top-face blob
    min_fill: float = 0.58  # [-] blob area / min-area-rectangle area (shape check; calibrated)
    max_aspect: float = 2.0  # [-] longer / shorter side of the min-area rectangle
    # Cube yaw from the clean-depth top face under the RGB blob (a depth camera sees the
    # square outline whatever the RGB fault) instead of from the RGB blob's rectangle,
    # which a blur rounds (yaw then 30-45 deg off). Position stays the RGB blob's.
    yaw_from_depth: bool = True
    # [px] blob_centroid: smallest connected blob that counts as an object
    min_blob_px: int = 30
    blob_connectivity: int = 8  # [-] blob_centroid: pixel connectivity of blobs (4 or 8)
    # [0..255] contours: a color whose cube or cylinder the mask at s_min misses is searched
    # again, once, in its mask at this lower saturation bound (the same contour and role
    # rule); the retry fills only the missed roles, and its contour's pixels join the color's
    # mask. A low-confidence estimate as a detector that relaxes its thresholds before giving
    # up keeps it: a blurred cube whose saturation fell under s_min is found, enlarged and
    # rounded, at a lower bound. 0: off; no retry either unless retry_s_min < s_min (it is
    # not checked against s_min, so overrides may set the two in either order).
    retry_s_min: int = 0

    RANGES: ClassVar[dict[str, Range]] = {
        "hue": between(0, 179, "(OpenCV hue)"), "s_min": between(0, 255),
        "v_min": between(0, 255), "median_px": between(0, 255, "px"),
        "retry_s_min": between(0, 255),
        "height_tol": positive("m"), "min_fill": FRACTION, "max_aspect": at_least(1.0),
    }

    def check(self) -> None:
        if self.median_px not in (0, 1) and self.median_px % 2 == 0:
            raise ConfigValueError("median_px", self.median_px,
                                   "0 (off) or an odd aperture in [3, 255] px",
                                   owner="PerceptionConfig")
        if self.blob_connectivity not in (4, 8):
            raise ConfigValueError("blob_connectivity", self.blob_connectivity, "4 or 8",
                                   owner="PerceptionConfig")
        if self.method not in PERCEPTION_METHODS:
            raise InvalidNameError(
                f"unknown perception.method {self.method!r}; use one of {PERCEPTION_METHODS}"
            )


@dataclass(frozen=True)
class PlannerConfig(Checked):
    name: str = "RRTConnect"  # OMPL geometric planner, by class name (RRTConnect, RRT, ...)
    # One solve's outcome is decided by its validity-check budget alone (no path within it
    # -> plan_failure; 200,000 checks take 1.6-2.0 s on the 2-core CI machine, docs/panda.md).
    # The wall clock is a safety net for a hung or stalled process: a solve it ends raises
    # PlanningTimeoutError (no sample is written; a resumed job makes it again).
    solve_time: float = 60.0  # [s] wall-clock safety net of one solve (raises, never decides)
    max_validity_checks: int = 200_000  # [checks] the bound that decides one solve
    range: float = 0.0  # [rad] planner step; 0 lets OMPL choose
    validity_resolution: float = 0.005  # [-] edge checking step, fraction of space extent
    simplify: bool = True  # shortcut and smooth the path
    collision_margin: float = 0.008  # [m] obstacle proxies are inflated by this
    # The straight approach to the grasp and the lift trust the detection: no detected object
    # is an obstacle there (as a planning scene holding only the table). A wrong grasp point
    # is then executed and fails in physics (collision, grasp failure) instead of being
    # refused as collision_in_straight. Off by default; on in the "naive_rgb" profile.
    approach_ignores_objects: bool = False
    # With approach_ignores_objects: first try the grasp yaws (the cube's 90-degree
    # symmetry) against the other detected objects as obstacles, as a planning scene with
    # the target allowed would; execute a yaw that trusts the grasp point only when none
    # is free. Off by default and in "naive_rgb"; on in "paper".
    approach_prefers_free_yaw: bool = False
    # IK (mink)
    ik_max_iters: int = 300  # iterations per pose
    ik_dt: float = 0.1  # [s] mink integration step
    ik_pos_tol: float = 5e-4  # [m] converged when position error is below this
    ik_ori_tol: float = 5e-3  # [rad] and orientation error below this
    ik_posture_cost: float = 1e-4  # [-] weight of the posture (nullspace) task
    # Grasp and place geometry
    grasp_depth: float = 0.018  # [m] TCP below the detected cube top face when grasping
    pregrasp_height: float = 0.10  # [m] TCP above the grasp point at pre-grasp
    lift_height: float = 0.12  # [m] TCP rise from grasp to lift
    preplace_height: float = 0.10  # [m] TCP above the place point at pre-place
    place_clearance: float = 0.004  # [m] cube bottom above detected cylinder top at release
    # Time parameterization
    max_joint_speed: float = 2.0  # [rad/s] per joint, free-space segments
    max_joint_accel: float = 8.0  # [rad/s^2]
    approach_speed_scale: float = 0.5  # [-] speed factor of the straight approach/lift/place
    waypoint_step: float = 0.04  # [rad] max joint step between stored waypoints

    RANGES: ClassVar[dict[str, Range]] = {
        "solve_time": positive("s"), "max_validity_checks": at_least(1),
        "validity_resolution": between(0, 1, low_open=True), "ik_max_iters": at_least(1),
        "ik_dt": positive("s"), "ik_pos_tol": positive("m"), "ik_ori_tol": positive("rad"),
        "grasp_depth": between(0.0, 0.08, "m"), "max_joint_speed": positive("rad/s"),
        "max_joint_accel": positive("rad/s^2"),
        "approach_speed_scale": between(0, 1, low_open=True), "waypoint_step": positive("rad"),
    }


@dataclass(frozen=True)
class ExecutorConfig(Checked):
    control_dt: float = 0.01  # [s] joint targets are updated at this period
    settle_time: float = 0.12  # [s] hold the last target after each arm segment
    gripper_close_time: float = 0.25  # [s] time given to close the fingers
    gripper_open_time: float = 0.2  # [s] time given to open the fingers
    final_settle_time: float = 0.3  # [s] after the retreat, before labeling
    gripper_open: float = 0.04  # [m] finger joint target when open (per finger)
    gripper_closed: float = 0.0  # [m] finger joint target when closed
    # [N] force limit of each finger's position servo (the grasp force; the asset's 30 N by
    # default). A lower force lets a cube gripped off-centre turn between the pads under its
    # own weight and the arm's accelerations (friction x force, not a script).
    grip_force: float = 30.0
    # How the finger pads touch the cube they grasp (sim/panda/scene.py, PAD_CONTACTS):
    # "box": the asset's flat rigid 22 x 55 mm pad boxes (several contact points spread over
    #   the overlap: a 51 g cube gripped 18 mm off-centre does not turn at 8 or 30 N);
    # "tip": a compliant rubber fingertip, modelled as one soft contact per pad: a sphere of
    #   pad_tip_radius at the pad's inner face, level with the TCP, takes the contact with
    #   the round's target cube (the box pads still touch everything else), with sliding and
    #   torsional friction pad_tip_friction and condim pad_tip_condim. A cube gripped
    #   off-centre along the pads turns about the grasp axis when gravity's (and the arm's
    #   accelerations') torque exceeds 2 x torsional friction x grip force.
    pad_contact: str = "box"
    pad_tip_radius: float = 0.008  # [m] fingertip sphere radius (its surface at the pad face)
    # (sliding [-], torsional [m], rolling [m]) of the fingertip contact; the torsional
    # coefficient of a soft patch of radius a is ~ (2/3) mu a (uniform pressure).
    pad_tip_friction: tuple[float, float, float] = (1.0, 0.001, 0.0001)
    pad_tip_condim: int = 4  # 4: sliding + torsional friction; 6: also rolling
    # MuJoCo's noslip iterations (mjOption.noslip_iterations): 0 keeps the soft friction,
    # under which a two-point grasp creeps about the grasp axis at any load (measured: 8-34
    # deg per transport at 10 N, centred grasps, pad_contact="tip"); a few iterations make
    # static friction hold up to its Coulomb limit.
    noslip_iterations: int = 0

    # The Panda hand's finger joints travel 0..0.04 m each.
    RANGES: ClassVar[dict[str, Range]] = {
        "control_dt": positive("s"), "gripper_open": between(0.0, 0.04, "m"),
        "grip_force": between(0.0, 200.0, "N", low_open=True),
        "gripper_closed": between(0.0, 0.04, "m"),
        "pad_tip_radius": between(0.001, 0.008, "m"), "pad_tip_friction": between(0.0, 5.0),
    }

    def check(self) -> None:
        if self.pad_contact not in PAD_CONTACTS:
            raise InvalidNameError(
                f"unknown executor.pad_contact {self.pad_contact!r}; use one of {PAD_CONTACTS}"
            )
        if self.pad_tip_condim not in (3, 4, 6):
            raise ConfigValueError("pad_tip_condim", self.pad_tip_condim, "3, 4 or 6",
                                   owner="ExecutorConfig")


@dataclass(frozen=True)
class LabelConfig(Checked):
    lift_min: float = 0.02  # [m] cube counts as lifted when it rose at least this while grasped
    on_top_tol: float = 0.008  # [m] |cube bottom - cylinder top| for "resting on the cylinder"
    tilt_max_deg: float = 12.0  # [deg] a resting cube tilts less than this
    collision_force_min: float = 2.0  # [N] unexpected contacts weaker than this are ignored

    RANGES: ClassVar[dict[str, Range]] = {
        "on_top_tol": positive("m"), "tilt_max_deg": between(0, 90, "deg"),
    }


@dataclass(frozen=True)
class PandaConfig(Checked):
    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)


# Named scene profiles: dotted overrides of the base values above (applied before any
# ``--set``). Every f2f entry point (``f2f generate``, the Gymnasium / dm_control envs,
# ``f2f view``, the regress suite, ``run_episode(None, ...)``) runs DEFAULT_PROFILE unless a
# profile is named; ``PandaConfig()`` alone is the base, i.e. profile "calibrated".
# "calibrated" (the base values) reproduces the paper's Table I with the depth-band detector;
# its faults remove detections (no plan), which a predictor reads off the empty point
# images: kept by name for comparison with earlier datasets, not the default (issue 12).
# "naive_rgb" is the paper's own pipeline as its robot ran it: blob centroids of an
# unfiltered HSV mask, a planning scene that trusts the grasp point, and the 4 cm
# cylinder; there a fault moves the grasp and place points and the round fails in physics
# (collision, inaccurate placing, grasp failure) with a plan. Calibration: docs/dataset.md.
PROFILES: dict[str, tuple[str, ...]] = {
    "calibrated": (),
    "naive_rgb": (
        "perception.method=blob_centroid",
        "perception.median_px=0",
        "planner.approach_ignores_objects=true",
        "scene.cylinder_radius=0.04",
        "perception.s_min=125",
    ),
    # The paper's pipeline end to end (docs/dataset.md, "Profile paper"): the camera image
    # of a real room (grain and tint on the table, a light that varies per seed, the
    # sensor's exposure, white balance and noise), the paper's contour detector on the
    # unfiltered HSV mask with the yaw from the faulty mask, 3D from the depth at the
    # contour centroid, and the planning scene built from the detections (the straight
    # approach and lift trust the grasp point, as naive_rgb: the paper's robot collided).
    "paper": (
        "scene.table_texture=grain",
        "scene.table_tint=0.06",
        "scene.light_diffuse=[0.45,0.7]",
        "scene.light_tilt_deg=25",
        "camera.exposure=1.12",
        "camera.white_balance=0.04",
        "camera.read_noise=1.5",
        "camera.shot_noise=0.2",
        # scene.light_scale stays 1.0 (objects' dominant channels clip in the render): the
        # variant below the clip (0.55, s_min 135) meets Noise's top bin but moves rules (b),
        # (c), the Combination mix and the noise CPU (docs/dataset.md, "Light below the
        # clip"); a decision for the issue, not taken here.
        "perception.method=contours",
        "perception.median_px=0",
        "perception.yaw_from_depth=false",
        "perception.s_min=140",
        "planner.approach_ignores_objects=true",
        "planner.approach_prefers_free_yaw=true",
        # A 4.5 cm cylinder (the default is 5 cm): off-centre places become inaccurate places
        # rather than collisions with a neighbour; blur unchanged (docs/dataset.md sweep).
        "scene.cylinder_radius=0.045",
        # The fingertip contact (one soft contact per pad, torsional friction of a ~1 mm
        # patch), a gentle 5 N grasp and noslip: a cube gripped off-centre or at a yaw error
        # can turn in the hand (sweep: docs/dataset.md, "Profile paper").
        "executor.pad_contact=tip",
        "executor.grip_force=5",
        "executor.pad_tip_friction=[1.5,0.0007,0.0001]",
        "executor.noslip_iterations=5",
    ),
}
# "paper" whose contour detector retries a color it missed at s >= 100 (issue 12: does a
# blurred cube that a detector keeps fail downstream? On calibration seeds it is found
# within a few mm and picked; docs/dataset.md, "A detector that keeps a low-confidence
# cube"). For comparison, not a default.
PROFILES["paper_retry"] = (*PROFILES["paper"], "perception.retry_s_min=100")
# "paper" with every light x 0.55 so no object's colour clips in the render, and s_min 135
# (issue 12: Noise's top bin in Table I's range, rules (b) / (c) and the Combination mix
# worse; docs/dataset.md, "Light below the clip"). For comparison, not a default.
PROFILES["paper_unclipped"] = (*PROFILES["paper"], "scene.light_scale=0.55",
                               "perception.s_min=135")


# The one default pipeline (issue 12): the paper's, end to end.
DEFAULT_PROFILE = "paper"


def default_config() -> PandaConfig:
    """The default pipeline's config: the base values with DEFAULT_PROFILE's overrides."""
    from sim.config import apply_overrides

    return apply_overrides(PandaConfig(), profile_overrides(DEFAULT_PROFILE))


def profile_overrides(name: str) -> tuple[str, ...]:
    """The dotted overrides of profile ``name``; the error lists the profiles."""
    if name not in PROFILES:
        raise InvalidNameError(f"unknown profile {name!r}; available profiles: {sorted(PROFILES)}")
    return PROFILES[name]
