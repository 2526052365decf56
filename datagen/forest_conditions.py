"""Situations the forest datasets are flown in: a condition with randomized parameters.

The paper's failures were situational (low sun and glare, strong shadows, open areas,
over-exposure); one fixed setting per condition would let a learner read the condition off
a constant. Each sample therefore draws a *situation* from its own generator: a condition
family, its parameters (sun direction relative to the route, exposure, light level), and for
camera faults a family from ``faults/``, a severity and a time window, so faults start
(and end) mid-flight and the introspection's lead time is measurable.

:func:`draw` is a pure function of (mixture, generator). Every parameter's distribution is
stated where it is drawn.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from f2f.errors import InvalidNameError
from sim.forest.config import SimConfig, condition

# Camera-fault families whose frames fail depth from motion at these severities
# (docs/forest.md failure table: >= 0.60 at severity 3, or at 5 where 3 is mild).
FAULTS: Mapping[str, tuple[int, ...]] = {
    "blur": (3, 4, 5), "gaussian_noise": (3, 4, 5), "shot_noise": (3, 4, 5),
    "speckle_noise": (3, 4, 5), "impulse_noise": (3, 4, 5), "defocus_blur": (3, 4, 5),
    "motion_blur": (3, 4, 5), "zoom_blur": (3, 4, 5), "contrast": (3, 4, 5),
    "pixelate": (3, 4, 5), "lens_occlusion": (3, 4, 5), "frozen_frame": (3,),
    "dropped_frame": (3,), "gaussian_blur": (5,), "jpeg_compression": (5,),
    "dead_pixels": (5,), "vignetting": (5,),
}

# Mixtures: condition family -> weight. "introspection" needs good frames as negatives;
# "failures" is what a flight meets when it fails (mostly situational light, as the paper).
MIXTURES: Mapping[str, Mapping[str, float]] = {
    "introspection": {"good": 0.25, "glare": 0.15, "dark_shadows": 0.08, "gain": 0.08,
                      "low_light": 0.08, "textureless": 0.1, "fast_yaw": 0.06, "fault": 0.2},
    "failures": {"good": 0.05, "glare": 0.3, "dark_shadows": 0.1, "gain": 0.1,
                 "low_light": 0.1, "textureless": 0.12, "fast_yaw": 0.05, "fault": 0.18},
    # Closed-loop flights (Fig. 8): long routes in mostly good light with situational trouble.
    "flight": {"good": 0.3, "glare": 0.25, "dark_shadows": 0.08, "gain": 0.08,
               "low_light": 0.06, "textureless": 0.1, "fast_yaw": 0.03, "fault": 0.1},
    "good": {"good": 1.0},
    # The two families stands make local (``f2f bench situations``: each flown with both
    # extents on the same seeds).
    "local": {"low_light": 0.5, "textureless": 0.5},
}


@dataclass(frozen=True)
class FaultWindow:
    """A camera fault acting from ``onset`` for ``duration`` seconds of stream time."""

    name: str
    severity: int
    onset: float  # [s]
    duration: float  # [s]


@dataclass(frozen=True)
class Situation:
    family: str  # the condition family reported per condition ("glare", "fault:blur", ...)
    cfg: SimConfig
    fault: FaultWindow | None
    params: dict[str, Any]  # every drawn value, for the dataset

    def frame_transform(self, seed: int) -> Any:
        """The camera-fault stream of this situation (None without a fault)."""
        if self.fault is None:
            return None
        import faults

        w = self.fault
        params = faults.scale_pixel_params(
            w.name, dict(faults.params_for(w.name, w.severity)), self.cfg.camera.width / 640.0)
        event = faults.FaultEvent(fault=w.name, params=params, onset=w.onset,
                                  duration=w.duration)
        return faults.FaultSchedule([event], seed=seed)


EXTENTS = ("flight", "stands")


def draw(mixture: str, rng: np.random.Generator, base: SimConfig | None = None,
         fault_start: float = 1.0, extent: str = "flight") -> Situation:
    """A situation of ``mixture`` (a key of :data:`MIXTURES`); camera faults start at
    ``fault_start`` s or later.

    ``extent`` "flight": every condition holds over the whole flight. "stands": low light
    and low texture hold in stands (``ForestConfig.stands``: discs of forest, dark or flat)
    and the rest of the forest is in good light, so what the camera sees depends on where
    it looks; every other family is unchanged (the same draws, then the stand's)."""
    if mixture not in MIXTURES:
        raise InvalidNameError(f"unknown situation mixture {mixture!r}; use one of "
                               f"{sorted(MIXTURES)}")
    if extent not in EXTENTS:
        raise InvalidNameError(f"unknown situation extent {extent!r}; use one of {EXTENTS}")
    cfg = base or SimConfig()
    fams = list(MIXTURES[mixture])
    w = np.array([MIXTURES[mixture][f] for f in fams])
    fam = fams[int(rng.choice(len(fams), p=w / w.sum()))]
    p: dict[str, Any] = {}
    f, il = cfg.forest, cfg.illumination
    # Sun azimuth relative to the route (+x): =U(-180, 180) deg unless the family fixes it.
    p["sun_azimuth"] = float(rng.uniform(-180.0, 180.0))
    fault = None
    if fam == "good":
        p["sun_elevation"] = float(rng.uniform(25.0, 65.0))  # =U(25, 65) deg
        cfg = dataclasses.replace(cfg, forest=dataclasses.replace(
            f, sun_azimuth=p["sun_azimuth"], sun_elevation=p["sun_elevation"]))
    elif fam == "glare":
        cfg = condition("glare", cfg)
        p["sun_azimuth"] = float(rng.uniform(-50.0, 50.0))  # ahead of the route: =U(-50, 50)
        p["sun_elevation"] = float(rng.uniform(6.0, 22.0))  # low: =U(6, 22) deg
        p["bloom"] = float(rng.uniform(0.6, 1.0))  # =U(0.6, 1.0)
        p["veil"] = float(rng.uniform(0.4, 0.9))  # =U(0.4, 0.9)
        cfg = dataclasses.replace(
            cfg, forest=dataclasses.replace(cfg.forest, sun_azimuth=p["sun_azimuth"],
                                            sun_elevation=p["sun_elevation"]),
            illumination=dataclasses.replace(cfg.illumination, bloom=p["bloom"], veil=p["veil"]))
    elif fam == "dark_shadows":
        cfg = condition("dark_shadows", cfg)
        p["sun_elevation"] = float(rng.uniform(25.0, 50.0))  # =U(25, 50) deg
        cfg = dataclasses.replace(cfg, forest=dataclasses.replace(
            cfg.forest, sun_azimuth=p["sun_azimuth"], sun_elevation=p["sun_elevation"]))
    elif fam == "gain":
        p["gain_factor"] = float(math.exp(rng.uniform(math.log(4.0), math.log(10.0))))  # logU
        cfg = dataclasses.replace(cfg, illumination=dataclasses.replace(
            il, gain=p["gain_factor"] * il.gain), forest=dataclasses.replace(
            f, sun_azimuth=p["sun_azimuth"]))
    elif fam == "low_light":
        p["light_scale"] = float(math.exp(rng.uniform(math.log(0.008), math.log(0.03))))  # logU
        if extent == "stands":
            cfg = dataclasses.replace(cfg, forest=_stands(
                cfg.forest, "dark", rng, p, sun_azimuth=p["sun_azimuth"],
                stand_irradiance=p["light_scale"]))
        else:
            cfg = condition("low_light", cfg)
            cfg = dataclasses.replace(cfg, illumination=dataclasses.replace(
                cfg.illumination, light_scale=p["light_scale"]), forest=dataclasses.replace(
                cfg.forest, sun_azimuth=p["sun_azimuth"]))
    elif fam == "textureless":
        if extent == "stands":
            cfg = dataclasses.replace(cfg, forest=_stands(
                cfg.forest, "flat", rng, p, sun_azimuth=p["sun_azimuth"]))
        else:
            cfg = condition("textureless", cfg)
            cfg = dataclasses.replace(cfg, forest=dataclasses.replace(
                cfg.forest, sun_azimuth=p["sun_azimuth"]))
    elif fam == "fast_yaw":
        cfg = condition("fast_yaw", cfg)
        p["yaw_weave_deg"] = float(rng.uniform(25.0, 45.0))  # =U(25, 45) deg
        cfg = dataclasses.replace(cfg, flight=dataclasses.replace(
            cfg.flight, yaw_weave_deg=p["yaw_weave_deg"]))
    elif fam == "fault":
        names = sorted(FAULTS)
        name = names[int(rng.integers(len(names)))]  # =U over FAULTS
        sev = int(rng.choice(FAULTS[name]))  # =U over the family's failing severities
        onset = fault_start + float(rng.uniform(0.0, 4.0))  # [s] =U(0, 4) after fault_start
        dur = float(rng.uniform(3.0, 12.0))  # [s] =U(3, 12)
        fault = FaultWindow(name, sev, onset, dur)
        p.update(fault=name, severity=sev, onset=onset, duration=dur)
        fam = f"fault:{name}"
        cfg = dataclasses.replace(cfg, forest=dataclasses.replace(
            f, sun_azimuth=p["sun_azimuth"]))
    return Situation(fam, cfg, fault, p)


def _stands(f: Any, kind: str, rng: np.random.Generator, p: dict[str, Any],
            **fields: Any) -> Any:
    """``f`` (a ForestConfig) with stands of ``kind``: cover =U(0.3, 0.5) of the patch, their
    own layout seed =U{0..2^31-1}; both recorded in ``p``."""
    p["stands"] = kind
    p["stand_cover"] = float(rng.uniform(0.3, 0.5))  # =U(0.3, 0.5)
    p["stand_seed"] = int(rng.integers(2**31))  # =U{0, .., 2^31 - 1}
    return dataclasses.replace(f, stands=kind, stand_cover=p["stand_cover"],
                               stand_seed=p["stand_seed"], **fields)
