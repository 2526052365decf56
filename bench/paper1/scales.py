"""The benchmark's scales: one protocol each, the same for every model.

- ``small``: a smoke run that finishes in <= 10 min on 2 CPU cores (CI can run it); its
  numbers say nothing about the models.
- ``medium``: the CPU protocol. 120x160 input, the smallest size the issue allows for
  MFP's design: each branch's three [conv 3x3 stride 2, max-pool 2] blocks give maps of
  8x30x40, 16x7x10 and 32x2x2 (128 features; 32x4x5 = 640 at the paper's 240x320, 32x1x1
  at 60x80, ``learn.models.mfp.cnn_output_hw``), so the last map still says in which
  quadrant a Waypoints2Img dot lies, and the 10x10 px square (at 480x640) is 2.5 px wide.
  1000 samples per fault, 3 of 5 folds, 1 init seed, 8 epochs, Adam lr 1e-3, bf16 autocast
  of the training passes for every model, every model and ablation. By the per-image
  training costs measured on 2 cores (docs/benchmark.md, Run times: FINO-Net 48 CPU ms per
  image, PAAD 15, Cui et al. 14, MFP 1.3) its training is ~7,200 core-seconds, ~2.5
  core-hours with data, inference and analysis: ~1.3 h on 2 quiet cores (2 workers x 1
  thread).
- ``full``: the paper's protocol (240x320, 50 epochs, Adam lr 5e-5, weight decay 1.5e-4,
  batch 32, 2000 samples per fault, 80/20) for every model, over all 5 folds and 3 init
  seeds: a GPU machine's job (docs/benchmark.md gives the command and its expected time).

Every scale trains with the same optimiser, schedule, input size, selection rule
(validation F1 at p = 0.5, ties: lower validation loss) and split for every model; the
checkpoints record it and a test reads it back.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from f2f.errors import InvalidNameError, InvalidParameterError

DATASETS = ("blur", "noise", "combination")  # bench.paper1.paper.DATASETS, the paper's order
# The Blur dataset's preset: the paper's box blur, or the motion streak whose failures keep
# their plan under the default pipeline (issue 12; docs/dataset.md, "Motion blur").
BLUR_PRESETS = ("blur", "motion")
SINGLE = ("mfp", "fino", "paad", "paad_frozen", "cui")  # Table II models, every dataset
ABLATIONS = ("mfp_rgb", "mfp_rgb_mask", "mfp_rgb_point", "mfp_no_w2i")  # Table III


@dataclasses.dataclass(frozen=True)
class Scale:
    """Everything that sets a benchmark's numbers (written into the report's header)."""

    name: str
    n_per_fault: int  # samples in each of the Blur and Noise files
    height: int  # model input [px]
    width: int
    epochs: int
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1.5e-4
    n_folds: int = 5  # stratified k-fold split: each fold's test set is 1 / n_folds
    folds: tuple[int, ...] = (0, 1, 2)  # folds run (their test sets are disjoint)
    seeds: tuple[int, ...] = (0,)  # initialisation seeds per fold
    val_frac: float = 0.1  # of each fold's training part, for selection and thresholds
    amp: Literal["off", "bf16"] = "off"  # autocast in training and evaluation (CPU bf16)
    models: tuple[str, ...] = SINGLE  # on Blur, Noise and Combination
    ablations: tuple[str, ...] = ABLATIONS  # on Combination only (Table III)
    datasets: tuple[str, ...] = DATASETS  # run (a subset: a partial run, e.g. a timing check)
    aead_epochs: int = 5  # the anomaly detector (clean frames only)
    data_seeds: tuple[int, int] = (1301, 1302)  # job seeds of Blur, Noise (never calibrated on)
    profile: str = ""  # Panda scene profile; "" = the default pipeline
    blur_preset: str = "blur"  # the Blur dataset's preset (BLUR_PRESETS)
    n_resamples: int = 2000  # bootstrap replicates
    infer_batches: int = 20  # inference benchmark: batches per row at 240x320
    infer_batch_size: int = 64  # ... of this many images (the paper's 64)
    infer_budget_s: float = 30.0  # ... and seconds per row
    infer_warmup: int = 1  # untimed batches per row after the equivalence check's batch
    infer_compile: bool = False  # also torch.compile every model

    def protocol(self) -> str:
        """One line that names every training setting."""
        return (f"{self.height}x{self.width} input, {self.epochs} epochs, batch "
                f"{self.batch_size}, Adam lr {self.lr:g} weight decay {self.weight_decay:g}, "
                f"stratified {self.n_folds}-fold split (folds {list(self.folds)} run, test = "
                f"one fold), validation {self.val_frac:g} of the rest, selection on "
                f"validation F1 at p = 0.5, init seeds {list(self.seeds)}, autocast "
                f"{self.amp}, {self.n_per_fault} samples per fault"
                + ("" if self.blur_preset == "blur" else
                   f"; Blur dataset from preset {self.blur_preset}")
                + ("" if self.datasets == DATASETS else
                   f"; partial run: datasets {list(self.datasets)} only"))


SCALES: dict[str, Scale] = {
    "small": Scale("small", n_per_fault=200, height=48, width=64, epochs=3, folds=(0, 1),
                   aead_epochs=2, n_resamples=500, infer_batches=1, infer_batch_size=16,
                   infer_budget_s=5.0, infer_warmup=0),
    "medium": Scale("medium", n_per_fault=1000, height=120, width=160, epochs=8,
                    amp="bf16", aead_epochs=5),
    "full": Scale("full", n_per_fault=2000, height=240, width=320, epochs=50, lr=5e-5,
                  folds=(0, 1, 2, 3, 4), seeds=(0, 1, 2), models=(*SINGLE, "cui_flatten"),
                  aead_epochs=50, n_resamples=5000, infer_batches=100,
                  infer_budget_s=600.0, infer_compile=True),
}


def get_scale(name: str) -> Scale:
    if name not in SCALES:
        raise InvalidNameError(f"unknown scale {name!r}; available: {list(SCALES)}")
    return SCALES[name]


def restrict(scale: Scale, datasets: tuple[str, ...] = (), folds: tuple[int, ...] = (),
             blur_preset: str | None = None) -> Scale:
    """``scale`` on a subset of its datasets and folds (a partial run: its report says so),
    with its Blur dataset from ``blur_preset``; every training setting stays the scale's."""
    if blur_preset is not None:
        if blur_preset not in BLUR_PRESETS:
            raise InvalidNameError(f"unknown blur preset {blur_preset!r}; available: "
                                   f"{list(BLUR_PRESETS)}")
        scale = dataclasses.replace(scale, blur_preset=blur_preset)
    bad = [d for d in datasets if d not in DATASETS]
    if bad:
        raise InvalidNameError(f"unknown dataset(s) {bad}; available: {list(DATASETS)}")
    wrong = [f for f in folds if not 0 <= f < scale.n_folds]
    if wrong:
        raise InvalidParameterError(f"fold(s) {wrong} out of range 0..{scale.n_folds - 1}")
    if datasets:
        scale = dataclasses.replace(scale, datasets=tuple(d for d in DATASETS
                                                          if d in datasets))
    if folds:
        scale = dataclasses.replace(scale, folds=tuple(sorted(set(folds))))
    return scale
