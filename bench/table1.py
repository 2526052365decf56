"""The paper's Table I from generated data: failure rate per fault-parameter bin.

Examples::

    f2f bench table1 data/blur.h5 data/noise.h5 --plot table1.png
    f2f bench table1 combination.h5 --check    # exit 1 unless the calibration targets hold

Each calibration target prints PASS (its point estimate holds), FAIL (it misses and the
sample shows it: a decrease between neighbouring bins significant at one-sided Fisher
p <= 0.05, or a target range outside the bin's 95 % Wilson interval) or TOO FEW (it misses,
but the bins are too small to tell: ``make demo``'s 40 samples are).

Blur rows are binned on the kernel size K ([50,55) [55,60) [60,65) [65,70]), noise rows
(``uint8_wrap`` mode, the paper's) on sigma ([1.5,2.0) [2.0,2.5) [2.5,3.0]); a file may hold
either or both (``combination``); rows of the ``motion`` preset (a uniform one-sided streak,
not the paper's) get their own rows, binned on the streak length L in quarters of
``datagen.presets.MOTION_LENGTH_RANGE``, without paper counts. Beside each bin: the paper's
counts, a 95% Wilson interval, and from the counterfactual the failure rate the same seeds
have with the clean image.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from datagen import layout as L
from datagen.errors import DatasetError
from datagen.presets import MOTION_LENGTH_RANGE

log = logging.getLogger(__name__)

BLUR, NOISE, MOTION = "blur", "gaussian_noise", "motion_blur"
# (fault, parameter, bins [lo, hi) with the last one closed)
BINS: dict[str, tuple[str, tuple[tuple[float, float], ...]]] = {
    BLUR: ("k", ((50, 55), (55, 60), (60, 65), (65, 70))),
    NOISE: ("sigma", ((1.5, 2.0), (2.0, 2.5), (2.5, 3.0))),
}
_M_LO, _M_HI = MOTION_LENGTH_RANGE
_M_STEP = (_M_HI - _M_LO) / 4
# Faults beyond the paper's Table I, shown only when a file has their rows (no paper counts,
# not in --check): the motion preset's streak length L [px], four equal bins.
EXTRA_BINS: dict[str, tuple[str, tuple[tuple[float, float], ...]]] = {
    MOTION: ("length", tuple((_M_LO + i * _M_STEP, _M_LO + (i + 1) * _M_STEP) for i in range(4))),
}
LABEL = {BLUR: "Blur, K", NOISE: "Noise, V", MOTION: "Motion, L"}
# Paper Table I: (#success, #failure) per bin.
PAPER: dict[str, tuple[tuple[int, int], ...]] = {
    BLUR: ((491, 0), (469, 3), (478, 24), (286, 249)),
    NOISE: ((564, 13), (541, 140), (214, 528)),
}
# Calibration targets of issue 4: (fault, bin index, lowest, highest failure rate).
TARGETS = ((BLUR, 0, 0.0, 0.02), (BLUR, 3, 0.25, 0.70), (NOISE, 0, 0.0, 0.10),
           (NOISE, 2, 0.40, 0.90))


@dataclass(frozen=True)
class BinRow:
    fault: str
    lo: float
    hi: float
    last: bool  # the bin is closed on the right
    n_success: int
    n_failure: int
    n_failure_clean: int  # failures of the same seeds with the clean image
    paper_success: int
    paper_failure: int

    @property
    def n(self) -> int:
        return self.n_success + self.n_failure

    @property
    def rate(self) -> float:
        return self.n_failure / self.n if self.n else math.nan

    @property
    def rate_clean(self) -> float:
        return self.n_failure_clean / self.n if self.n else math.nan

    @property
    def paper_rate(self) -> float:
        n = self.paper_success + self.paper_failure
        return self.paper_failure / n if n else math.nan

    def label(self) -> str:
        return f"[{self.lo:g}, {self.hi:g}{']' if self.last else ')'}"


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a binomial proportion k/n."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def load(files: list[Path]) -> dict[str, dict[str, np.ndarray]]:
    """Per fault: parameter values, failure and failure_clean flags over all files."""
    every = {**BINS, **EXTRA_BINS}
    acc: dict[str, dict[str, list[float]]] = {f: {"x": [], "y": [], "yc": [], "plan": []}
                                              for f in every}
    for path in files:
        try:
            with h5py.File(path, "r") as f:
                g = f[L.SAMPLES]
                types = g[L.FAULT_TYPE].asstr()[:]
                params = g[L.FAULT_PARAMS].asstr()[:]
                fail = g[L.FAILURE][:]
                fail_clean = g[L.FAILURE_CLEAN][:]
                planned = g[L.WAYPOINTS_LEN][:] > 0
        except (OSError, KeyError) as e:
            raise DatasetError(f"{path}: not a readable f2f dataset ({e}); check it with "
                               "`f2f validate`") from None
        for t, p, y, yc, w in zip(types, params, fail, fail_clean, planned):
            if t not in every:
                continue
            pd = json.loads(p)
            if t == NOISE and pd.get("mode") != "uint8_wrap":
                continue  # the paper's noise is the uint8_wrap mode
            if t == MOTION and pd.get("sigma") is not None:
                continue  # the motion preset's uniform streak, not the severity preset's
            acc[t]["x"].append(float(pd[every[t][0]]))
            acc[t]["y"].append(float(y))
            acc[t]["yc"].append(float(yc))
            acc[t]["plan"].append(float(w))
    return {f: {k: np.asarray(v) for k, v in d.items()} for f, d in acc.items()}


def table(files: list[Path], data: dict[str, dict[str, np.ndarray]] | None = None
          ) -> list[BinRow]:
    """Table I rows (every bin of every paper fault, empty bins included, then the
    :data:`EXTRA_BINS` faults the files hold); ``data``: ``load(files)`` when the caller
    already has it."""
    data = load(files) if data is None else data
    rows = []
    extra = {f: v for f, v in EXTRA_BINS.items() if len(data[f]["x"])}
    for fault, (_, bins) in {**BINS, **extra}.items():
        x, y, yc = data[fault]["x"], data[fault]["y"], data[fault]["yc"]
        for b, (lo, hi) in enumerate(bins):
            last = b == len(bins) - 1
            sel = (x >= lo) & ((x <= hi) if last else (x < hi))
            nf = int(y[sel].sum())
            ps, pf = PAPER[fault][b] if fault in PAPER else (0, 0)
            rows.append(BinRow(fault, lo, hi, last, int(sel.sum()) - nf, nf,
                               int(yc[sel].sum()), ps, pf))
    return rows


# A check's verdict: the point estimate holds (PASS); it does not and the data say so (FAIL:
# a decrease significant at ALPHA, a target range outside the 95 % Wilson interval); or it
# does not but the bins are too small to tell (TOO_FEW: ``make demo``'s n = 40 is).
PASS, FAIL, TOO_FEW = "PASS", "FAIL", "TOO FEW"
ALPHA = 0.05  # one-sided Fisher exact test of a decrease between neighbouring bins


def decrease_p(a: BinRow, b: BinRow) -> float:
    """One-sided p-value that bin ``b``'s failure rate is below bin ``a``'s (Fisher exact)."""
    from scipy.stats import fisher_exact

    res = fisher_exact([[a.n_failure, a.n_success], [b.n_failure, b.n_success]],
                       alternative="greater")
    return float(res.pvalue)


def verdicts(rows: list[BinRow]) -> list[tuple[str, str]]:
    """The calibration targets: (description, :data:`PASS` / :data:`FAIL` /
    :data:`TOO_FEW`). PASS is the point estimate's (as ``--check`` has always judged);
    a miss is FAIL only where the sample shows it: otherwise TOO_FEW, so a small file does
    not read as broken and a real failure is not hidden."""
    out = []
    for fault in BINS:
        fr = [r for r in rows if r.fault == fault]
        text = f"{LABEL[fault]}: failure rate rises monotonically with severity"
        if any(r.n == 0 for r in fr):
            out.append((text + " (a bin has no samples)", TOO_FEW))
            continue
        drops = [(a, b) for a, b in zip(fr, fr[1:]) if b.rate < a.rate]
        if not drops:
            out.append((text, PASS))
            continue
        a, b = min(drops, key=lambda d: decrease_p(*d))  # the most significant drop
        p = decrease_p(a, b)
        why = (f" ({b.label()} {b.n_failure}/{b.n} below {a.label()} {a.n_failure}/{a.n}, "
               f"one-sided Fisher p = {p:.2g}")
        if p <= ALPHA:
            out.append((text + why + ")", FAIL))
        else:
            out.append((text + why + f" > {ALPHA:g}: too few samples to judge)", TOO_FEW))
    for fault, i, lo, hi in TARGETS:
        r = [x for x in rows if x.fault == fault][i]
        text = (f"{LABEL[fault]} in {r.label()}: {100 * r.rate:.1f}% of {r.n} in "
                f"[{100 * lo:g}%, {100 * hi:g}%]")
        if r.n and lo <= r.rate <= hi:
            out.append((text, PASS))
            continue
        clo, chi = wilson(r.n_failure, r.n)
        if r.n and (chi < lo or clo > hi):
            out.append((text + f" (95% CI [{100 * clo:.1f}%, {100 * chi:.1f}%])", FAIL))
        else:
            ci = f"95% CI [{100 * clo:.1f}%, {100 * chi:.1f}%] reaches it" if r.n else "no samples"
            out.append((text + f" ({ci}: too few samples to judge)", TOO_FEW))
    return out


def checks(rows: list[BinRow]) -> list[tuple[str, bool]]:
    """The calibration targets: (description, holds): :func:`verdicts` PASS."""
    return [(text, v == PASS) for text, v in verdicts(rows)]


def plan_shares(data: dict[str, dict[str, np.ndarray]]) -> dict[str, tuple[int, int]]:
    """Per fault of ``load(files)``: (failures that had a plan, failures). A low share is a
    label leak: a predictor then tells failures from the empty waypoints alone
    (docs/dataset.md)."""
    return {f: (int((d["y"] * d["plan"]).sum()), int(d["y"].sum())) for f, d in data.items()}


def format_table(rows: list[BinRow]) -> str:
    head = (f"{'fault':<10} {'bin':<12} {'n':>5} {'#S / #F':>11} {'rate':>7} {'95% CI':>15} "
            f"{'clean-img':>9} | {'paper #S / #F':>13} {'paper':>7}")
    lines = [head, "-" * len(head)]
    for fault in dict.fromkeys(r.fault for r in rows):
        fr = [r for r in rows if r.fault == fault]
        for r in fr:
            lo, hi = wilson(r.n_failure, r.n)
            ci = f"[{100 * lo:5.1f},{100 * hi:5.1f}]" if r.n else "-"
            paper = (f"{r.paper_success:>5} / {r.paper_failure:<5} {100 * r.paper_rate:>6.2f}%"
                     if fault in PAPER else f"{'-':>13} {'-':>7}")
            lines.append(
                f"{LABEL[fault]:<10} {r.label():<12} {r.n:>5} {r.n_success:>5} / {r.n_failure:<5}"
                f"{100 * r.rate:>6.2f}% {ci:>15} {100 * r.rate_clean:>8.2f}% | {paper}"
            )
        ns, nf = sum(r.n_success for r in fr), sum(r.n_failure for r in fr)
        nc = sum(r.n_failure_clean for r in fr)
        ps, pf = sum(r.paper_success for r in fr), sum(r.paper_failure for r in fr)
        n = ns + nf
        rate = 100 * nf / n if n else math.nan
        rc = 100 * nc / n if n else math.nan
        paper = (f"{ps:>5} / {pf:<5} {100 * pf / (ps + pf):>6.2f}%" if ps + pf
                 else f"{'-':>13} {'-':>7}")
        lines.append(f"{'':<10} {'sum':<12} {n:>5} {ns:>5} / {nf:<5}{rate:>6.2f}% {'':>15} "
                     f"{rc:>8.2f}% | {paper}")
    return "\n".join(lines)


def plot(rows: list[BinRow], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, fault in zip(axes, BINS):
        fr = [r for r in rows if r.fault == fault]
        x = np.arange(len(fr))
        sim = np.asarray([100 * r.rate for r in fr])
        ci = np.asarray([wilson(r.n_failure, r.n) for r in fr]) * 100
        err = np.abs(np.stack([sim - ci[:, 0], ci[:, 1] - sim]))
        ax.bar(x - 0.2, sim, 0.4, yerr=err, capsize=3, label="f2f sim (95% CI)", color="C0")
        ax.bar(x + 0.2, [100 * r.paper_rate for r in fr], 0.4, label="paper (real robot)",
               color="C1")
        ax.plot(x - 0.2, [100 * r.rate_clean for r in fr], "k_", ms=14,
                label="same seeds, clean image")
        ax.set_xticks(x, [r.label() for r in fr])
        ax.set_xlabel("kernel size K [px]" if fault == BLUR else "noise sigma (uint8_wrap)")
        ax.set_ylabel("failure rate [%]")
        ax.set_ylim(0, 100)
        ax.set_title(f"{LABEL[fault].split(',')[0]} (n = {sum(r.n for r in fr)})")
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Table I: failure rate per fault-parameter bin")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", type=Path, help="generated dataset files")
    parser.add_argument("--plot", type=Path, default=None, help="save a bar plot (PNG)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 unless the calibration targets of issue 4 hold")


def main(args: argparse.Namespace) -> int:
    data = load(list(args.files))
    rows = table(list(args.files), data)
    print(format_table(rows))
    print()
    for fault, (k, n) in plan_shares(data).items():
        if n:
            print(f"{LABEL[fault].split(',')[0]}: {k} of {n} failures had a plan "
                  f"({100 * k / n:.1f}%; low = failures readable off empty waypoints)")
    results = verdicts(rows)
    print()
    for text, v in results:
        print(f"{v:<7}  {text}")
    if args.plot is not None:
        plot(rows, args.plot)
        print(f"plot: {args.plot}")
    # --check: every target must hold; too few samples to judge is not holding
    return 1 if args.check and not all(v == PASS for _, v in results) else 0
