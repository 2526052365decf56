"""Per-seed appearance: the table's texture and tint, the light, and the wrist RGB sensor.

The paper's D435e met a real room: its own sensor noise, auto-exposure and white-balance
drift, a table with grain, light that is not the same every round. f2f draws all of it per
seed from ``np.random.default_rng([seed, 4])`` (ranges: ``SceneConfig`` and
``CameraConfig``), in a fixed order (table tint, light intensity, light direction, exposure,
white balance, then the sensor noise image), so a seed's clean image is one fixed image
whatever fault is applied on top of it: the counterfactual clean run sees the same frame.

Render-side parts (tint, light) change the compiled model's ``mat_rgba``, ``light_diffuse``
and ``light_dir`` before the wrist render; sensor-side parts are applied to the rendered
uint8 frame. With the defaults nothing is drawn or changed: the images are the ones the
scene always rendered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim._mujoco import mujoco
from sim.panda.config import CameraConfig, PandaConfig, SceneConfig

APPEARANCE_STREAM = 4  # np.random.default_rng([seed, APPEARANCE_STREAM])
TOP_LIGHT = "top"
TABLE_MATERIAL = "table"


def active(cfg: PandaConfig) -> bool:
    """True when any appearance option differs from the plain, ideal scene."""
    sc, cc = cfg.scene, cfg.camera
    return bool(sc.table_tint or sc.light_tilt_deg or sc.light_diffuse[0] != sc.light_diffuse[1]
                or sc.light_diffuse[0] != 0.55 or sc.light_scale != 1.0 or cc.exposure != 1.0
                or cc.white_balance or cc.read_noise or cc.shot_noise)


@dataclass(frozen=True)
class Draw:
    """One seed's appearance (what :func:`draw` drew)."""

    tint: np.ndarray  # (3,) table color gain
    light: float  # top light diffuse intensity
    light_dir: np.ndarray  # (3,) unit direction
    exposure: float  # sensor gain
    white_balance: np.ndarray  # (3,) per-channel gain
    rng: np.random.Generator  # the stream, positioned for the sensor noise

    def as_dict(self) -> dict[str, object]:
        return {"table_tint": [float(x) for x in self.tint], "light": float(self.light),
                "light_dir": [float(x) for x in self.light_dir],
                "exposure": float(self.exposure),
                "white_balance": [float(x) for x in self.white_balance]}


def draw(seed: int, sc: SceneConfig, cc: CameraConfig) -> Draw:
    rng = np.random.default_rng([int(seed), APPEARANCE_STREAM])
    tint = rng.uniform(1 - sc.table_tint, 1 + sc.table_tint, 3)
    light = float(rng.uniform(*sc.light_diffuse))
    tilt = np.deg2rad(rng.uniform(0.0, sc.light_tilt_deg))
    az = rng.uniform(-np.pi, np.pi)
    light_dir = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
    e = float(np.exp(rng.uniform(-np.log(cc.exposure), np.log(cc.exposure))))
    wb = rng.uniform(1 - cc.white_balance, 1 + cc.white_balance, 3)
    return Draw(tint, light, light_dir, e, wb, rng)


class Appearance:
    """Applies a seed's draw to one compiled scene model (build once per model)."""

    def __init__(self, model: mujoco.MjModel, cfg: PandaConfig) -> None:
        self.model, self.cfg = model, cfg
        self.light = int(model.light(TOP_LIGHT).id)
        self.mat = int(model.material(TABLE_MATERIAL).id)
        self.base_rgba = model.mat_rgba[self.mat].copy()
        self.base_dir = model.light_dir[self.light].copy()
        self.base_diffuse = model.light_diffuse[self.light].copy()
        self.enabled = active(cfg)

    def apply(self, seed: int) -> Draw | None:
        """Set the seed's table tint and light on the model; None when appearance is off."""
        m = self.model
        if not self.enabled:
            return None
        d = draw(seed, self.cfg.scene, self.cfg.camera)
        m.mat_rgba[self.mat, :3] = np.clip(self.base_rgba[:3] * d.tint, 0.0, 1.0)
        m.light_diffuse[self.light] = d.light * self.cfg.scene.light_scale
        m.light_dir[self.light] = d.light_dir
        return d

    def sensor(self, rgb: np.ndarray, d: Draw | None) -> np.ndarray:
        """The wrist sensor's image of a rendered frame (exposure, white balance, noise)."""
        if d is None:
            return rgb
        cc = self.cfg.camera
        x = rgb.astype(np.float32) * np.float32(d.exposure) * d.white_balance.astype(np.float32)
        if cc.read_noise or cc.shot_noise:
            var = np.float32(cc.read_noise ** 2) + np.float32(cc.shot_noise) * np.clip(x, 0, 255)
            x = x + np.sqrt(var) * d.rng.standard_normal(x.shape, dtype=np.float32)
        return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def texture_spec(spec: mujoco.MjSpec, sc: SceneConfig) -> None:
    """Give the table material a procedural texture (``scene.table_texture``) and scale the
    headlight by ``scene.light_scale`` (the top light is scaled per seed in ``apply``)."""
    if sc.light_scale != 1.0:
        hl = spec.visual.headlight
        hl.ambient = [float(v) * sc.light_scale for v in hl.ambient]
        hl.diffuse = [float(v) * sc.light_scale for v in hl.diffuse]
    if not sc.table_texture:
        return
    mat = spec.material(TABLE_MATERIAL)
    rgba = np.asarray(mat.rgba, dtype=float)
    tex = spec.add_texture(
        name="table_grain", type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
        rgb1=list(np.clip(rgba[:3] * 1.06, 0, 1)), rgb2=list(np.clip(rgba[:3] * 0.9, 0, 1)),
        mark=mujoco.mjtMark.mjMARK_RANDOM, random=0.08,
        markrgb=list(np.clip(rgba[:3] * 0.75, 0, 1)),
    )
    del tex
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table_grain"
    mat.texrepeat = [6.0, 6.0]
    mat.texuniform = True
    mat.rgba = [1.0, 1.0, 1.0, 1.0]
