"""What the color-match environments share: the scene of a dataset job, the fault a sample
seed gets, reset options, and observation helpers. No Gymnasium or dm_control here.

The environments live in ``datagen`` (above ``sim`` and ``faults``) because they combine the
two as ``f2f generate`` does: the simulator takes an image transform, and the fault is a
pure function of the preset and the sample seed (``datagen.sample.draw_fault``, stream 3).
So ``reset(seed=s)`` with the dataset's preset replays the row whose ``seed`` column is ``s``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from datagen.presets import NO_FAULT, FaultDraw
from datagen.sample import draw_fault, make_spec
from f2f.errors import InvalidParameterError
from sim.panda.config import DEFAULT_PROFILE, PandaConfig
from sim.panda.env import DecisionReward  # one reward rule for the dm_env and Gymnasium games

ImageTransform = Any  # (rgb, rng) -> rgb
OPTION_KEYS = ("fault", "params", "severity")
SEED_HIGH = 2**32  # sample seeds are uint32 (datagen.sample.sample_seed)
DOT_SIZE_PX = 10  # side of the pick/place point squares at 480x640 (the paper's code)
JOINT_LIMIT = 2 * np.pi  # [rad] bound of every joint-angle observation


DEFAULT_REWARD = DecisionReward()


@dataclass(frozen=True)
class Scene:
    """The Panda configuration and fault preset of a dataset job (``f2f generate`` options)."""

    preset: str = "combination"
    profile: str = DEFAULT_PROFILE
    overrides: tuple[str, ...] = ()
    panda: PandaConfig = field(default_factory=PandaConfig)

    @classmethod
    def of(cls, preset: str = "combination", profile: str = DEFAULT_PROFILE,
           overrides: tuple[str, ...] = ()) -> Scene:
        spec = make_spec(scene="panda", preset=preset, n=1, seed=0, overrides=tuple(overrides),
                         profile=profile)
        return cls(preset, profile, tuple(overrides), spec.panda)

    @classmethod
    def of_dataset(cls, config_json: str | bytes) -> Scene:
        """The scene a dataset file's ``config`` attribute describes (its resolved config)."""
        from sim.config import from_dict

        raw = config_json.decode() if isinstance(config_json, bytes) else str(config_json)
        cfg = json.loads(raw)
        return cls(str(cfg["job"]["preset"]), "as stored", (), from_dict(PandaConfig,
                                                                          cfg["panda"]))


def fault_for(preset: str, seed: int, options: Mapping[str, Any] | None) -> FaultDraw:
    """The fault of sample ``seed``: the preset's draw, or what ``options`` ask for.

    ``{"fault": name, "params": {...}}`` (a dataset row's ``fault_type`` / ``fault_params``),
    ``{"fault": name, "severity": k}``, ``{"severity": k}`` (the preset's fault at level k) or
    ``{"fault": "none"}``; nothing: the preset's draw, as ``f2f generate`` makes it.
    """
    import faults

    opts = dict(options or {})
    unknown = sorted(set(opts) - set(OPTION_KEYS))
    if unknown:
        raise InvalidParameterError(
            f"unknown reset option(s) {unknown}; valid: {list(OPTION_KEYS)} (e.g. "
            "options={'fault': 'blur', 'params': {'k': 60}} or {'severity': 3})"
        )
    if "params" in opts and "severity" in opts:
        raise InvalidParameterError("pass either options['params'] or options['severity']")
    drawn = draw_fault(preset, seed)
    name = str(opts.get("fault", drawn.fault))
    if name == NO_FAULT:
        return FaultDraw(NO_FAULT, {})
    if "params" in opts:
        params = opts["params"]
        if isinstance(params, str):
            params = json.loads(params)
        return FaultDraw(name, faults.spec(name).validate(dict(params or {})))
    if "severity" in opts:
        sev = opts["severity"]
        keep: dict[str, Any] = {}
        s = faults.spec(name)
        if s.severity_by is not None and name == drawn.fault:  # keep the preset's noise mode
            keep = {s.severity_by[0]: drawn.params.get(s.severity_by[0])}
        return FaultDraw(name, faults.params_for(name, sev, **keep), float(sev))
    if name != drawn.fault:
        return FaultDraw(name, faults.spec(name).validate({}))
    return drawn


def fault_info(draw: FaultDraw) -> dict[str, Any]:
    """The fault as info: name, parameters, severity (an int, or None for the paper presets)."""
    sev = None if not np.isfinite(draw.severity) else int(draw.severity)
    return {"fault": draw.fault, "params": dict(draw.params), "severity": sev}


def transform_of(draw: FaultDraw) -> ImageTransform | None:
    if draw.fault == NO_FAULT:
        return None
    import faults

    return faults.make_transform(draw.fault, **draw.params)


def sample_seed_of(seed: int | None, np_random: np.random.Generator) -> int:
    """The round's sample seed: ``seed`` itself (a dataset row's ``seed``), else a draw."""
    if seed is None:
        return int(np_random.integers(0, SEED_HIGH))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(f"seed={seed!r} is not valid; valid: an integer >= 0")
    return int(seed)


def point_image(uv: np.ndarray, h: int, w: int, raw_h: int = 480) -> np.ndarray:
    """(h, w) uint8: 255 on a square of ``DOT_SIZE_PX`` (at 480 rows) centered at ``uv``;
    all 0 when ``uv`` is NaN (no detection)."""
    img = np.zeros((h, w), np.uint8)
    if not np.all(np.isfinite(uv)):
        return img
    s = h / raw_h
    half = DOT_SIZE_PX * s / 2.0
    u0 = int(np.floor(float(uv[0]) * s - half + 0.5))
    v0 = int(np.floor(float(uv[1]) * s - half + 0.5))
    side = max(1, int(round(DOT_SIZE_PX * s)))
    img[max(0, v0): max(0, v0 + side), max(0, u0): max(0, u0 + side)] = 255
    return img


def finite_or_zero(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x`` with NaN rows zeroed, and the per-row validity flags (int8 0/1)."""
    a = np.asarray(x, dtype=np.float32)
    ok = np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1) if a.ndim > 1 else \
        np.array([bool(np.all(np.isfinite(a)))])
    out = np.where(np.isfinite(a), a, 0.0).astype(np.float32)
    return out, ok.astype(np.int8)
