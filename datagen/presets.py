"""Dataset presets: which fault each sample gets, and with which parameters.

A preset is a pure function of one ``np.random.Generator`` (made from the sample's own
seed, see :func:`datagen.jobs.sample_seed`) to a :class:`FaultDraw`. The paper's three
datasets (Section IV, Table I) and a clean one are fixed; every other fault registered in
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

from f2f.errors import InvalidNameError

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
