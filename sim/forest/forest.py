"""Procedural forests built with ``mujoco.MjSpec`` from a seed.

:func:`build_forest` loads the quadrotor MJCF (``assets/forest/quadrotor.xml``) as a spec and
adds the floor, trees (trunk cylinder, canopy ellipsoid, branch capsules), undergrowth,
bark and ground textures (or their flat, textureless twins), a sky, and one directional sun.
Trunks are placed by Poisson-disc (dart-throwing) sampling at ``ForestConfig.density``.
Every random draw comes from the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

import assets
import sim  # noqa: F401  (selects the GL backend before mujoco is imported)
from sim._mujoco import mujoco
from sim.forest import constants as C
from sim.forest.config import ForestConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Forest:
    """A compiled forest with its quadrotor, and where its obstacles are."""

    model: mujoco.MjModel
    trunks: np.ndarray  # (n, 3) trunk x, y [m] and radius [m]
    obstacle_xy: np.ndarray  # (g,) ... (g, 2) xy of every forest geom (for culling)
    obstacle_geoms: np.ndarray  # (g,) geom ids of every forest geom (not the floor)
    config: ForestConfig
    stands: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (k, 3) x, y, r [m]


def patch(cfg: ForestConfig) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) x, y corners [m] of the patch the trees and stands of ``cfg`` are drawn on."""
    return (np.array([-4.0, -cfg.width / 2.0]), np.array([cfg.length + 10.0, cfg.width / 2.0]))


def stand_discs(cfg: ForestConfig, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(k, 3) centre x, y and radius [m] of the stands of ``cfg`` over the patch ``lo``..``hi``
    (``ForestConfig.stands``; empty for "none"): from their own generator, so the trees do
    not depend on them."""
    if cfg.stands == "none":
        return np.zeros((0, 3))
    rng = np.random.default_rng([cfg.stand_seed, 5712])
    r_lo, r_hi = cfg.stand_radius
    mean_area = math.pi * (r_lo * r_lo + r_lo * r_hi + r_hi * r_hi) / 3.0  # E[pi r^2], r=U
    k = int(round(cfg.stand_cover * float(np.prod(hi - lo)) / mean_area))
    xy = lo + rng.random((k, 2)) * (hi - lo)  # centres =U(patch)
    r = rng.uniform(r_lo, r_hi, k)  # radii =U(stand_radius) [m]
    return np.column_stack([xy, r]).reshape(-1, 3)


def in_stands(xy: np.ndarray, stands: np.ndarray) -> np.ndarray:
    """(n,) bool: the points ``xy`` (n, 2) [m] lie inside one of ``stands`` (k, 3)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(stands) == 0:
        return np.zeros(len(xy), bool)
    d2 = ((xy[:, None, :] - stands[None, :, :2]) ** 2).sum(-1)
    return np.asarray((d2 <= stands[None, :, 2] ** 2).any(1))


def poisson_disc(
    rng: np.random.Generator,
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
    min_dist: float,
    max_tries: int = 30,
) -> np.ndarray:
    """Up to ``n`` points in the box [lo, hi] no two closer than ``min_dist`` (dart throwing).

    Uses a background grid of cell ``min_dist / sqrt(2)`` so each dart checks a few neighbours.
    Returns (m, 2) points, m <= n.
    """
    cell = min_dist / math.sqrt(2.0)
    shape = np.ceil((hi - lo) / cell).astype(int) + 1
    grid = -np.ones(shape, dtype=int)
    pts: list[np.ndarray] = []
    tries = 0
    while len(pts) < n and tries < max_tries * n:
        tries += 1
        p = lo + rng.random(2) * (hi - lo)  # =U(box)
        gi = ((p - lo) / cell).astype(int)
        i0, j0 = np.maximum(gi - 2, 0)
        i1, j1 = np.minimum(gi + 3, shape)
        near = grid[i0:i1, j0:j1]
        ok = True
        for k in near[near >= 0]:
            if np.sum((pts[k] - p) ** 2) < min_dist**2:
                ok = False
                break
        if ok:
            grid[gi[0], gi[1]] = len(pts)
            pts.append(p)
    return np.array(pts).reshape(-1, 2)


def _noise(rng: np.random.Generator, h: int, w: int, scales: tuple[int, ...]) -> np.ndarray:
    """Multi-scale value noise in [0, 1], (h, w), tileable."""
    import cv2

    out = np.zeros((h, w), np.float32)
    amp = 1.0
    for s in scales:
        small = rng.random((max(h // s, 1), max(w // s, 1))).astype(np.float32)  # =U(0,1)
        small = np.concatenate([small, small[:1]], axis=0)
        small = np.concatenate([small, small[:, :1]], axis=1)
        big = cv2.resize(small, (w + s, h + s), interpolation=cv2.INTER_CUBIC)[:h, :w]
        out += amp * big
        amp *= 0.6
    out -= out.min()
    return out / max(float(out.max()), 1e-6)


def bark_texture(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """A bark-like RGB texture (size, size, 3) uint8: vertical furrows plus fine grain."""
    import cv2

    streaks = _noise(rng, size, size // 8, (4, 2))
    streaks = cv2.resize(streaks, (size, size), interpolation=cv2.INTER_CUBIC)
    grain = _noise(rng, size, size, (16, 4, 2))
    v = np.clip(0.55 * streaks + 0.45 * grain, 0, 1) ** 1.4
    base = np.array([0.42, 0.30, 0.20], np.float32)
    img = (0.25 + 0.95 * v)[..., None] * base[None, None, :]
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def ground_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Leaf-litter RGB texture (size, size, 3) uint8: blotches of brown and green."""
    n1 = _noise(rng, size, size, (32, 8, 4, 2))
    n2 = _noise(rng, size, size, (16, 4))
    brown = np.array([0.40, 0.30, 0.18], np.float32)
    green = np.array([0.25, 0.35, 0.15], np.float32)
    mix = np.clip((n2 - 0.3) * 2.0, 0, 1)[..., None]
    col = (1 - mix) * brown + mix * green
    img = col * (0.35 + 0.9 * n1[..., None])
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def _add_texture(spec: mujoco.MjSpec, name: str, img: np.ndarray) -> None:
    tex = spec.add_texture()
    tex.name = name
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.width = img.shape[1]
    tex.height = img.shape[0]
    tex.nchannel = 3
    tex.data = np.ascontiguousarray(img).tobytes()


def _add_material(
    spec: mujoco.MjSpec,
    name: str,
    rgba: tuple[float, float, float, float],
    texture: str | None,
    texrepeat: tuple[float, float] = (1.0, 1.0),
    texuniform: bool = False,
) -> None:
    mat = spec.add_material()
    mat.name = name
    mat.rgba = [1.0, 1.0, 1.0, 1.0] if texture is not None else list(rgba)
    mat.specular = 0.05
    mat.shininess = 0.1
    mat.reflectance = 0.0
    if texture is not None:
        textures = [""] * len(mat.textures)
        textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture
        mat.textures = textures
        mat.texrepeat = list(texrepeat)
        mat.texuniform = texuniform


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Unit vector pointing *from* the sun into the scene (MuJoCo light ``dir``)."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    to_sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return -to_sun


def build_forest(cfg: ForestConfig, rng: np.random.Generator) -> Forest:
    """Compile a forest patch with the quadrotor at the start (x=0, y=0).

    Trees fill x in [-4, length + 10], |y| <= width / 2, none within ``clear_radius`` of the
    start. Returns the compiled model and the trunk table used for safety distances.
    """
    spec = mujoco.MjSpec.from_file(str(assets.path(*C.QUAD_XML)))
    spec.visual.quality.numslices = 12
    spec.visual.quality.numstacks = 6
    spec.visual.map.shadowclip = 30.0  # the shadow map covers +-30 m (stat.extent is 1 m)

    # Textures and materials; the flat twins have the textures' mean colours.
    bark = bark_texture(rng)
    ground = ground_texture(rng)
    leaves = ground_texture(rng, 128)
    if cfg.textured:
        _add_texture(spec, "bark", bark)
        _add_texture(spec, "ground", ground)
        _add_texture(spec, "leaves", leaves)
    mean = lambda img: (*(img.reshape(-1, 3).mean(0) / 255.0), 1.0)  # noqa: E731
    tex = (lambda n: n) if cfg.textured else (lambda n: None)
    _add_material(spec, "bark", mean(bark), tex("bark"), (1.5, 1.5), texuniform=True)
    _add_material(spec, "ground", mean(ground), tex("ground"), (0.25, 0.25), texuniform=True)
    _add_material(spec, "leaves", mean(leaves), tex("leaves"), (1.0, 1.0), texuniform=True)
    _add_material(spec, "bush", (0.22, 0.32, 0.14, 1.0), tex("leaves"), (2.0, 2.0), texuniform=True)
    flat_stands = cfg.stands == "flat"
    if flat_stands:  # the flat twins, for what stands in a flat stand
        for name, img in (("bark", bark), ("ground", ground), ("leaves", leaves)):
            _add_material(spec, f"{name}_flat", mean(img), None)
        _add_material(spec, "bush_flat", (0.22, 0.32, 0.14, 1.0), None)
    sky = spec.add_texture()
    sky.name = "sky"
    sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
    sky.rgb1 = [0.75, 0.85, 0.95]
    sky.rgb2 = [0.35, 0.5, 0.7]
    sky.width = 64
    sky.height = 64

    wb = spec.worldbody
    floor = wb.add_geom()
    floor.name = C.FLOOR
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0.0, 0.0, 0.05]  # infinite plane
    floor.material = "ground"
    floor.group = C.GROUP_FLOOR

    sun = wb.add_light()
    sun.name = C.SUN
    sun.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    sun.dir = list(sun_direction(cfg.sun_azimuth, cfg.sun_elevation))
    sun.pos = [0.0, 0.0, 30.0]
    sun.diffuse = [cfg.sun_strength] * 3
    sun.ambient = [cfg.ambient] * 3
    sun.specular = [0.05] * 3
    sun.castshadow = cfg.shadows

    lo, hi = patch(cfg)
    area = float(np.prod(hi - lo))
    pts = poisson_disc(rng, lo, hi, int(round(cfg.density * area)), cfg.min_spacing)
    pts = pts[np.linalg.norm(pts, axis=1) > cfg.clear_radius]
    stands = stand_discs(cfg, lo, hi)
    flat_tree = in_stands(pts, stands) if flat_stands else np.zeros(len(pts), bool)
    mat = lambda name, flat: f"{name}_flat" if flat else name  # noqa: E731
    for j, (sx, sy, sr) in enumerate(stands if flat_stands else ()):
        disc = wb.add_geom()  # the stand's flat ground, a hair above the floor, no contacts
        disc.name = f"stand{j}_ground"
        disc.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        disc.size = [sr, 0.001, 0.0]
        disc.pos = [sx, sy, 0.002 + 0.0005 * (j % 4)]  # staggered: no z-fighting in overlaps
        disc.material = "ground_flat"
        disc.contype = 0
        disc.conaffinity = 0
        disc.group = C.GROUP_FLOOR

    trunks = []
    obstacle_xy = []
    for i, (x, y) in enumerate(pts):
        r = rng.uniform(*cfg.trunk_radius)  # trunk radius =U(trunk_radius)
        h = rng.uniform(*cfg.trunk_height)  # trunk height =U(trunk_height)
        g = wb.add_geom()
        g.name = f"{C.TREE_PREFIX}{i}_trunk"
        g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        g.size = [r, h / 2.0, 0.0]
        g.pos = [x, y, h / 2.0]
        g.quat = list(_yaw_quat(rng.uniform(-math.pi, math.pi)))  # bark yaw =U(-pi, pi)
        g.material = mat("bark", flat_tree[i])
        g.group = C.GROUP_FOREST
        trunks.append((x, y, r))
        obstacle_xy.append((x, y))
        if rng.random() < cfg.canopy_prob:
            c = wb.add_geom()
            c.name = f"{C.TREE_PREFIX}{i}_canopy"
            c.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
            cr = rng.uniform(1.2, 2.2)  # canopy radius =U(1.2, 2.2) [m]
            c.size = [cr, cr, rng.uniform(1.5, 3.0)]  # canopy half height =U(1.5, 3)
            c.pos = [x, y, h - 0.5]
            c.material = mat("leaves", flat_tree[i])
            c.group = C.GROUP_FOREST
            obstacle_xy.append((x, y))
        for j in range(int(rng.integers(cfg.branches_per_tree[0], cfg.branches_per_tree[1] + 1))):
            b = wb.add_geom()
            b.name = f"{C.TREE_PREFIX}{i}_branch{j}"
            b.type = mujoco.mjtGeom.mjGEOM_CAPSULE
            z0 = rng.uniform(2.2, 0.8 * h)  # branch height =U(2.2, 0.8 h) [m]
            az = rng.uniform(-math.pi, math.pi)  # branch azimuth =U(-pi, pi)
            ln = rng.uniform(0.8, 1.8)  # branch length =U(0.8, 1.8) [m]
            d = np.array([math.cos(az), math.sin(az), 0.35])
            p0 = np.array([x, y, z0])
            b.fromto = [*p0, *(p0 + ln * d / np.linalg.norm(d))]
            b.size = [0.4 * r, 0.0, 0.0]
            b.material = mat("bark", flat_tree[i])
            b.group = C.GROUP_FOREST
            obstacle_xy.append((x, y))

    n_bush = int(round(cfg.bush_density * area))
    for i in range(n_bush):
        p = lo + rng.random(2) * (hi - lo)  # bush position =U(patch)
        if np.linalg.norm(p) < cfg.clear_radius:
            continue
        g = wb.add_geom()
        g.name = f"{C.BUSH_PREFIX}{i}"
        g.type = mujoco.mjtGeom.mjGEOM_ELLIPSOID
        s = rng.uniform(0.25, 0.6)  # bush radius =U(0.25, 0.6) [m]
        g.size = [s, s * rng.uniform(0.7, 1.3), s * rng.uniform(0.5, 0.9)]
        g.pos = [p[0], p[1], 0.0]
        g.material = mat("bush", flat_stands and bool(in_stands(p, stands)[0]))
        g.group = C.GROUP_FOREST
        obstacle_xy.append((p[0], p[1]))

    model = spec.compile()
    gid = np.array(
        [i for i in range(model.ngeom) if model.geom_group[i] == C.GROUP_FOREST], dtype=int
    )
    log.debug("forest: %d trees, %d geoms", len(trunks), model.ngeom)
    return Forest(
        model=model,
        trunks=np.array(trunks, dtype=float).reshape(-1, 3),
        obstacle_xy=np.array(obstacle_xy, dtype=float).reshape(-1, 2),
        obstacle_geoms=gid,
        config=cfg,
        stands=stands,
    )


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def cull(forest: Forest, model: mujoco.MjModel, cam_xy: np.ndarray,
         view: ViewCone | None = None, geom_xpos: np.ndarray | None = None) -> None:
    """Move forest geoms farther than ``cull_distance`` from the camera to the culled group,
    and, with a ``view`` (and the geoms' world positions ``geom_xpos``, (ngeom, 3) [m]),
    those whose bounding sphere lies wholly outside the camera's view.

    Rendering only: ``geom_group`` does not affect physics, and the culled group is switched
    off in the scene options used for rendering. A geom outside the view draws no pixel, so
    the view cull changes no image (on llvmpipe it saves the draw calls' vertex work and
    state changes); with the sun casting shadows (``shadows``) a geom out of view can shade
    one in view, so then only distance culls.
    """
    far = (
        np.linalg.norm(forest.obstacle_xy - cam_xy[None, :2], axis=1) > forest.config.cull_distance
    )
    if view is not None and geom_xpos is not None and not forest.config.shadows:
        far |= view.outside(geom_xpos[forest.obstacle_geoms],
                            model.geom_rbound[forest.obstacle_geoms])
    model.geom_group[forest.obstacle_geoms] = np.where(far, C.GROUP_CULLED, C.GROUP_FOREST)


@dataclass(frozen=True)
class ViewCone:
    """A pinhole camera's view: the pyramid of its four side planes (OpenCV axes, x right,
    y down, z forward), for culling geoms that cannot appear in its image."""

    R: np.ndarray  # (3, 3) camera-to-world rotation (OpenCV axes)
    t: np.ndarray  # (3,) camera position [m]
    tan_x: float  # tan of the horizontal half field of view
    tan_y: float  # tan of the vertical half field of view
    margin: float = 0.1  # [m] added to every bounding radius (a camera within it is covered)

    def outside(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(n,) bool: the spheres ``centres`` (n, 3) [m], ``radii`` (n,) [m] lie wholly
        outside the pyramid (beyond one of its side planes by more than radius + margin)."""
        p = (np.asarray(centres, float) - self.t) @ self.R  # (n, 3) camera frame
        r = np.asarray(radii, float) + self.margin
        out = np.zeros(len(p), bool)
        for tan, axis in ((self.tan_x, 0), (self.tan_y, 1)):
            n = math.hypot(1.0, tan)
            z = p[:, 2] * tan
            out |= (z - p[:, axis]) / n < -r  # beyond the +axis side plane
            out |= (z + p[:, axis]) / n < -r  # beyond the -axis side plane
        return out
