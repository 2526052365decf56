"""f2f's ImageNet-C corruptions against the reference ``imagecorruptions`` package.

Examples::

    f2f bench imagenet_c                              # 4 Panda + 2 forest frames, 8 draws
    f2f bench imagenet_c --panda 6 --forest 0 --reps 20 --json out/imagenet_c.json
    f2f bench imagenet_c --names frost spatter --reps 40

Both run on the same 224x224 images (wrist frames of the Panda scene and forward frames of
the forest, center-cropped to a square and area-resized to 224): f2f with
``faults.corrupt(..., scale="imagenet224")`` and ``rng=default_rng([image, draw])``, the
reference with ``np.random.seed`` per draw. For every corruption and severity it prints the
mean PSNR against the clean image of each, the difference, and whether it lies within the
tolerance ``TOLERANCE_DB + 3 x`` the standard error of the difference (the random
corruptions' PSNR varies from draw to draw: frost and spatter by ~2 dB).

The reference needs ``pip install --no-deps imagecorruptions==1.1.2`` and scikit-image
(``make setup`` installs both). It was written for older numpy/scikit-image/setuptools;
:func:`load_reference` runs it unchanged under the pinned versions by supplying what they
removed (``pkg_resources.resource_filename``, ``np.float_``, the ``multichannel`` argument of
``skimage.filters.gaussian``, translated to ``channel_axis=-1``), without editing its code.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import math
import sys
import types
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from f2f import jsonio

log = logging.getLogger(__name__)

TOLERANCE_DB = 0.5  # |mean PSNR difference| allowed beyond 3 standard errors [dB]


def load_reference() -> Any | None:
    """The reference ``imagecorruptions`` module, runnable under today's pins, or None."""
    try:
        importlib.import_module("skimage")
        spec = importlib.util.find_spec("imagecorruptions")
    except ImportError:
        return None
    if spec is None:
        return None
    if "pkg_resources" not in sys.modules:
        try:
            importlib.import_module("pkg_resources")
        except ImportError:  # setuptools >= 81 dropped it; the reference needs one function
            import importlib.resources as resources

            shim = types.ModuleType("pkg_resources")

            def resource_filename(package: str, name: str) -> str:
                try:
                    root = resources.files(package)
                except TypeError:  # a module, not a package: its package's files
                    root = resources.files(package.rpartition(".")[0])
                return str(root.joinpath(name.removeprefix("./")))

            shim.resource_filename = resource_filename  # type: ignore[attr-defined]
            sys.modules["pkg_resources"] = shim
    if not hasattr(np, "float_"):
        np.float_ = np.float64  # type: ignore[attr-defined]  # numpy 2 removed the alias
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corruptions = importlib.import_module("imagecorruptions.corruptions")
        ref = importlib.import_module("imagecorruptions")
    import skimage.filters

    gaussian = skimage.filters.gaussian  # type: ignore[attr-defined]
    if getattr(corruptions.gaussian, "__name__", "") != "_gaussian_multichannel":

        def _gaussian_multichannel(*a: Any, multichannel: bool | None = None, **k: Any) -> Any:
            if multichannel:
                k["channel_axis"] = -1
            return gaussian(*a, **k)

        setattr(corruptions, "gaussian", _gaussian_multichannel)  # noqa: B010
    return ref


def psnr(clean: np.ndarray, out: np.ndarray) -> float:
    """Peak signal-to-noise ratio of ``out`` against ``clean`` [dB] (uint8 peak 255)."""
    mse = float(np.mean((clean.astype(np.float64) - out.astype(np.float64)) ** 2))
    return 10.0 * math.log10(255.0**2 / max(mse, 1e-10))


def to_224(img: np.ndarray) -> np.ndarray:
    """Center square crop, area-resized to 224x224."""
    h, w = img.shape[:2]
    s = min(h, w)
    y0, x0 = (h - s) // 2, (w - s) // 2
    return cv2.resize(img[y0 : y0 + s, x0 : x0 + s], (224, 224), interpolation=cv2.INTER_AREA)


def panda_images(n: int, seed0: int = 0) -> list[np.ndarray]:
    """``n`` clean wrist frames of the Panda scene (layouts of seeds seed0..), at 224."""
    from sim.panda.episode import PandaSim

    sim = PandaSim()
    out: list[np.ndarray] = []
    for s in range(seed0, seed0 + n):
        sim.reset(s)
        out.append(to_224(sim.cameras.wrist_rgb(sim.data)))
    return out


def forest_images(n: int, seed: int = 3) -> list[np.ndarray]:
    """``n`` forward camera frames of a forest flight (every 15th frame), at 224."""
    if n <= 0:
        return []
    from sim.forest.config import SimConfig
    from sim.forest.flight import ForestFlight

    flight = ForestFlight(SimConfig(), seed=seed, distance=40.0 + 10.0 * n)
    out: list[np.ndarray] = []
    try:
        k = 0
        while len(out) < n:
            obs = flight.step(None)
            k += 1
            if k % 15 == 0:
                out.append(to_224(obs.image))
    finally:
        flight.close()
    return out


@dataclass(frozen=True)
class Row:
    name: str
    severity: int
    f2f_db: float  # mean PSNR of f2f's corruption [dB]
    ref_db: float  # mean PSNR of the reference's [dB]
    se_db: float  # standard error of the difference of the means [dB]
    n: int  # draws per implementation (images x repetitions)

    @property
    def diff_db(self) -> float:
        return self.f2f_db - self.ref_db

    @property
    def tolerance_db(self) -> float:
        return TOLERANCE_DB + 3.0 * self.se_db

    @property
    def ok(self) -> bool:
        return abs(self.diff_db) <= self.tolerance_db


def _se(values: np.ndarray) -> float:
    """Standard error of the mean over images x draws, from the spread within each image."""
    if values.shape[1] < 2:
        return 0.0
    var = float(np.mean(np.var(values, axis=1, ddof=1)))
    return math.sqrt(var / values.size)


def compare(
    ref: Any, images: Sequence[np.ndarray], names: Sequence[str], reps: Callable[[str], int],
    severities: Sequence[int] = (1, 2, 3, 4, 5),
) -> list[Row]:
    """One :class:`Row` per corruption and severity; ``reps(name)`` draws per image."""
    import faults

    rows = []
    for name in names:
        k = 1 if not faults.spec(name).random else max(1, reps(name))
        for s in severities:
            ours = np.zeros((len(images), k))
            theirs = np.zeros((len(images), k))
            for i, img in enumerate(images):
                for r in range(k):
                    out = faults.corrupt(img, s, name, rng=np.random.default_rng([i, r]),
                                         scale="imagenet224")
                    ours[i, r] = psnr(img, out)
                    np.random.seed(1000 * i + r)  # the reference draws from the global RNG
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        theirs[i, r] = psnr(img, ref.corrupt(img, severity=s,
                                                             corruption_name=name))
            se = math.sqrt(_se(ours) ** 2 + _se(theirs) ** 2)
            rows.append(Row(name, s, float(ours.mean()), float(theirs.mean()), se, ours.size))
    return rows


def table(rows: Sequence[Row]) -> str:
    """Markdown: one line per corruption, f2f / reference PSNR per severity."""
    names = list(dict.fromkeys(r.name for r in rows))
    sev = sorted({r.severity for r in rows})
    head = "| corruption | " + " | ".join(f"sev {s}: f2f / ref (diff)" for s in sev) + " |"
    lines = [head, "|---|" + "---|" * len(sev)]
    for n in names:
        cells = []
        for s in sev:
            r = next(x for x in rows if x.name == n and x.severity == s)
            mark = "" if r.ok else " **X**"
            cells.append(f"{r.f2f_db:.2f} / {r.ref_db:.2f} ({r.diff_db:+.2f}){mark}")
        lines.append(f"| `{n}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--panda", type=int, default=4, help="Panda wrist frames")
    parser.add_argument("--forest", type=int, default=2, help="forest frames")
    parser.add_argument("--reps", type=int, default=8, help="draws per image (random ones)")
    parser.add_argument("--names", nargs="*", default=None, help="corruptions (default: all 19)")
    parser.add_argument("--json", type=Path, default=None, help="write the rows as JSON")


def main(args: argparse.Namespace) -> int:
    import faults
    from f2f.errors import InvalidParameterError

    ref = load_reference()
    if ref is None:
        raise InvalidParameterError(
            "the reference is not installed: pip install scikit-image and "
            "pip install --no-deps imagecorruptions==1.1.2 (make setup does both)"
        )
    names = args.names or list(faults.CORRUPTIONS)
    for n in names:
        if n not in faults.CORRUPTIONS:
            raise InvalidParameterError(f"unknown corruption {n!r}; valid: "
                                        f"{list(faults.CORRUPTIONS)}")
    images = panda_images(args.panda) + forest_images(args.forest)
    # The reference's glass blur is a per-pixel Python loop (~1.5 s per 224 image).
    rows = compare(ref, images, names, lambda n: min(2, args.reps) if n == "glass_blur"
                   else args.reps)
    print(f"{len(images)} images (224x224: {args.panda} Panda, {args.forest} forest), "
          f"tolerance |diff| <= {TOLERANCE_DB} dB + 3 SE")
    print(table(rows))
    bad = [r for r in rows if not r.ok]
    print(f"{len(rows) - len(bad)} of {len(rows)} within tolerance")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(jsonio.dumps([{**r.__dict__, "diff_db": r.diff_db,
                                          "tolerance_db": r.tolerance_db, "ok": r.ok}
                                         for r in rows], indent=1))
    return 0 if not bad else 1
