"""Dataset presets: which fault each sample gets, and with which parameters.

A preset is a pure function of one ``np.random.Generator`` (made from the sample's own
seed, see :func:`datagen.jobs.sample_seed`) to a :class:`FaultDraw`. The paper's three
datasets (Section IV, Table I), a clean one, ``motion`` (a wrist motion blur whose
failures keep a plan, issue 12; :func:`motion_draw`) and ``combination_motion`` (half
``motion``, half the paper's noise) are fixed; every other fault registered in
``faults/`` gets a preset of the same name that draws a severity level in {1..5} and maps it
to parameters with ``faults.params_for`` (the paper's own faults get ``<name>_severity``).

The scene is the same for every preset (``PandaConfig``'s calibrated defaults, then the
user's ``--set`` overrides), so the failure rates of different presets are comparable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from f2f.errors import InvalidNameError, InvalidParameterError

NO_FAULT = "none"  # fault_type of a clean sample
BLUR = "blur"  # faults/ name of the paper's box blur (parameter KERNEL_PARAM)
NOISE = "gaussian_noise"  # faults/ name of the paper's noise (parameters SIGMA_PARAM, MODE_PARAM)
KERNEL_PARAM = "k"  # box-blur kernel size K [px]
SIGMA_PARAM = "sigma"  # noise standard deviation [intensity units]
MODE_PARAM = "mode"  # noise mode: "uint8_wrap" (paper code) or "clip"
PAPER_NOISE_MODE = "uint8_wrap"

# Paper ranges (Section IV): K from 50 to 70, V from 1.5 to 3.0.
BLUR_K_RANGE = (50, 70)  # inclusive integer range
NOISE_SIGMA_RANGE = (1.5, 3.0)
SEVERITY_RANGE = (1, 5)  # inclusive: the severity levels of faults.params_for
MOTION = "motion_blur"  # faults/ name of the one-sided streak (parameters length, sigma, angle)
# Beyond the paper (issue 12): the `motion` preset's streak length [px of the 480x640 frame],
# chosen on calibration sample seeds 20000-21199 (docs/dataset.md, "Motion blur").
MOTION_LENGTH_RANGE = (8.0, 40.0)

@dataclass(frozen=True)
class FaultDraw:
    """The fault one sample gets: a ``faults/`` name (or ``none``) and its parameters."""

    fault: str
    params: dict[str, Any] = field(default_factory=dict)
    severity: float = float("nan")  # level 1-5 for severity-sampled presets, NaN otherwise


@dataclass(frozen=True)
class Preset:
    """A named way to draw one sample's fault from that sample's generator."""

    name: str
    description: str
    draw: Callable[[np.random.Generator], FaultDraw]


def draw_blur(rng: np.random.Generator) -> FaultDraw:
    """The paper's blur: box filter, K x K kernel."""
    # Kernel size K [px]: =U-int[50, 70].
    k = int(rng.integers(BLUR_K_RANGE[0], BLUR_K_RANGE[1] + 1))
    return FaultDraw(BLUR, {KERNEL_PARAM: k})


def draw_noise(rng: np.random.Generator) -> FaultDraw:
    """The paper's noise: N(0, sigma) cast to uint8 (wrapping) and added with saturation."""
    # Sigma: =U(1.5, 3.0).
    sigma = float(rng.uniform(NOISE_SIGMA_RANGE[0], NOISE_SIGMA_RANGE[1]))
    return FaultDraw(NOISE, {SIGMA_PARAM: sigma, MODE_PARAM: PAPER_NOISE_MODE})


def draw_combination(rng: np.random.Generator) -> FaultDraw:
    """Half blur, half noise, chosen per sample."""
    # Fault type: blur with probability 0.5, else noise.
    return draw_blur(rng) if rng.random() < 0.5 else draw_noise(rng)


def draw_clean(rng: np.random.Generator) -> FaultDraw:
    """No fault: the faulty image is the clean image."""
    return FaultDraw(NO_FAULT, {})


def motion_draw(length_range: tuple[float, float] = MOTION_LENGTH_RANGE
                ) -> Callable[[np.random.Generator], FaultDraw]:
    """The wrist camera moving during the exposure, its pose stamped at the exposure start.

    ``faults.motion_blur`` with uniform taps (``sigma=None``: constant velocity over the
    exposure): the scene's image slides ``length`` px along ``-angle`` while the shutter is
    open, so each blob is smeared from its true (start) position back along ``-angle``; its
    centroid lands ~length/2 from the object and its mask stretches by ``length`` (a wrong
    grasp point, yaw and depth, each read from the faulty image). The direction is drawn per
    sample, uniform: the simulated arm is at rest at the look pose, so the direction a real
    arm would still move in (the approach from its previous pose, residual vibration) is not
    modelled, and no direction is preferred. ``length_range`` [px]: the streak length's
    uniform range; the one-line error names the valid bounds.
    """
    lo, hi = (float(v) for v in length_range)
    if not 1.0 <= lo < hi <= 256.0:
        raise InvalidParameterError(
            f"motion blur length range must satisfy 1 <= lo < hi <= 256 px, got ({lo:g}, "
            f"{hi:g}); pass e.g. {MOTION_LENGTH_RANGE}")

    def draw(rng: np.random.Generator) -> FaultDraw:
        # Streak length L [px]: =U(lo, hi) (MOTION_LENGTH_RANGE for the preset).
        length = float(rng.uniform(lo, hi))
        # Streak direction [deg, counter-clockwise from image +x]: =U(-180, 180).
        angle = float(rng.uniform(-180.0, 180.0))
        return FaultDraw(MOTION, {"length": length, "sigma": None, "angle": angle})

    return draw


_MOTION_DRAW = motion_draw()


def draw_combination_motion(rng: np.random.Generator) -> FaultDraw:
    """Combination with motion blur as its blur family: half motion blur (the `motion`
    preset's streak), half the paper's noise, chosen per sample (issue 12)."""
    # Fault type: motion blur with probability 0.5, else the paper's noise.
    return _MOTION_DRAW(rng) if rng.random() < 0.5 else draw_noise(rng)


def _severity_draw(fault: str) -> Callable[[np.random.Generator], FaultDraw]:
    def draw(rng: np.random.Generator) -> FaultDraw:
        import faults

        # Severity: =U-int{1..5} (ImageNet-C's levels), mapped to parameters by faults.params_for.
        severity = int(rng.integers(SEVERITY_RANGE[0], SEVERITY_RANGE[1] + 1))
        params = dict(faults.params_for(fault, severity))
        return FaultDraw(fault, params, float(severity))

    return draw


PAPER_PRESETS: dict[str, Preset] = {
    "blur": Preset("blur", "paper Blur dataset: box blur, K ~ U-int[50, 70]", draw_blur),
    "noise": Preset(
        "noise", "paper Noise dataset: uint8_wrap Gaussian noise, sigma ~ U[1.5, 3.0]", draw_noise
    ),
    "combination": Preset(
        "combination", "paper Combination dataset: half blur, half noise, per sample",
        draw_combination,
    ),
    "clean": Preset("clean", "no fault (faulty_rgb == clean_rgb)", draw_clean),
    # Not the paper's: a blur that moves blobs (issue 12), Table I-binned on its length.
    "motion": Preset(
        "motion", f"wrist motion blur: one-sided uniform streak, length ~ U"
        f"{list(MOTION_LENGTH_RANGE)} px, direction ~ U[-180, 180) deg", _MOTION_DRAW,
    ),
    "combination_motion": Preset(
        "combination_motion", "Combination with motion blur as its blur family: half the "
        "`motion` preset's streak, half the paper's noise, per sample",
        draw_combination_motion,
    ),
}


def _fault_names() -> list[str]:
    try:
        import faults

        return list(faults.names())
    except (ImportError, AttributeError):  # the fault library is not installed yet
        return []


def presets() -> dict[str, Preset]:
    """Every preset: the paper's, then one per further fault of ``faults/``."""
    out = dict(PAPER_PRESETS)
    for name in _fault_names():
        key = name if name not in out else f"{name}_severity"
        out[key] = Preset(key, f"fault {name!r}, severity ~ U-int{{1..5}} via faults.params_for",
                          _severity_draw(name))
    return out


def get_preset(name: str) -> Preset:
    """The preset called ``name``; the error lists the valid names."""
    if name in PAPER_PRESETS:  # without importing the fault library
        return PAPER_PRESETS[name]
    table = presets()
    if name not in table:
        raise InvalidNameError(f"unknown preset {name!r}; available presets: {sorted(table)}")
    return table[name]
