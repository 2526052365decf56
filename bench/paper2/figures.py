"""The benchmark's figures (matplotlib, Agg) from the ``results.json`` document: Fig. 7
(recovery rate per policy, hand-flown analogue and in flight), Fig. 8 (distance between
interventions per system) and the bandits' regret curves."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from bench.paper2.paper import FIG7, FIG8_LEARNED_M, FIG8_RATIO, LABELS

FIGURES = {
    "fig7.png": "Fig. 7: recovery rate per policy, 95 % CIs; (a) held-out counterfactual "
                "failures (hand-flown analogue), (b) in flight; the paper's as diamonds",
    "fig8.png": "Fig. 8: distance between interventions per system on the same held-out "
                "forests, 95 % bootstrap CIs over forests; the paper's as diamonds",
    "regret.png": "Cumulative regret of the bandits against the oracle (mean, 5-95 % band "
                  "over stream orders); a uniformly random choice for reference",
}

FIG8_ORDER = ("reactive", "deliberative", "introspection_hover", "learned_response",
              "random_response", "introspection_hover_trajectory", "learned_response_trajectory")
FIG8_COLOURS = {"reactive": "C0", "deliberative": "C1", "introspection_hover": "C2",
                "learned_response": "C3", "random_response": "C4"}

FIG7_ORDER = ("learned", "svm_pair_paper", "svm_pair", "svm_pair_trigger", "per_maneuver",
              "svm_pair_side", "linucb", "thompson", "random", "best_constant", "oracle")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig7_rows(doc: dict[str, Any]) -> list[tuple[str, float, float, float]]:
    """(name, mean, lo, hi) of each policy on the held-out failures (bandits: mean over
    orders, interval = 2.5-97.5 % over orders)."""
    f7 = doc["fig7"]
    rows = []
    for n in FIG7_ORDER:
        if n in f7["rates"]:
            r = f7["rates"][n]
            rows.append((n, r["mean"], r["lo"], r["hi"]))
        elif n in f7.get("bandit", {}):
            reps = np.asarray(f7["bandit"][n]["heldout_recovery_reps"])
            rows.append((n, float(reps.mean()), float(np.quantile(reps, 0.025)),
                         float(np.quantile(reps, 0.975))))
    return rows


def fig7(doc: dict[str, Any], path: Path) -> None:
    plt = _plt()
    from matplotlib.colors import to_rgba
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [3, 1]})
    rows = fig7_rows(doc)
    for i, (n, m, lo, hi) in enumerate(rows):
        col = "C3" if n == "learned" else "0.6" if n in ("random", "best_constant") else (
            "0.85" if n == "oracle" else "C0")
        a.bar(i, 100 * m, 0.7, color=col, edgecolor="0.3")
        a.errorbar(i, 100 * m, yerr=[[100 * (m - lo)], [100 * (hi - m)]], color="k",
                   capsize=3, lw=1)
    for key in ("learned", "random"):
        names = [r[0] for r in rows]
        if key in names:
            a.plot(names.index(key), 100 * FIG7["hand_flown"][key], "kd", ms=7)
    a.set_xticks(range(len(rows)), [LABELS.get(r[0], r[0]) for r in rows], rotation=35,
                 ha="right", fontsize=8)
    f7 = doc["fig7"]
    a.set_ylabel("recovered failures [%]")
    a.set_ylim(0, 105)
    a.set_title(f"(a) held-out counterfactual failures (n = {f7['n_test']}; "
                f"trained on {f7['n_train']})", fontsize=10)
    fr = doc["fig8"]["flight_recovery"]
    names = [n for n in ("learned_response", "random_response", "introspection_hover",
                         "learned_response_trajectory", "introspection_hover_trajectory")
             if n in fr]
    for i, n in enumerate(names):
        r = fr[n]
        b.bar(i, 100 * r["mean"], 0.7, edgecolor="0.3",
              color=to_rgba("C3" if n.startswith("learned_response") else "0.6",
                            0.45 if n.endswith("_trajectory") else 1.0),
              hatch=".." if n.endswith("_trajectory") else None)
        b.errorbar(i, 100 * r["mean"], yerr=[[100 * (r["mean"] - r["lo"])],
                                              [100 * (r["hi"] - r["mean"])]], color="k",
                   capsize=3, lw=1)
        paper = {"learned_response": FIG7["flight"]["learned"],
                 "random_response": FIG7["flight"]["random"]}.get(n)
        if paper is not None:
            b.plot(i, 100 * paper, "kd", ms=7)
    b.set_xticks(range(len(names)), [n.replace("_", "\n") + f"\n(n={fr[n]['n']})"
                                     for n in names], fontsize=8 if len(names) < 4 else 6)
    b.set_ylim(0, 105)
    b.set_title("(b) in flight: responses that recovered", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _finite(x: float | None) -> bool:
    """A finite number (``results.json`` holds null for NaN and infinity: an interval open
    upwards, read back by ``--render``)."""
    return x is not None and math.isfinite(x)


def fig8(doc: dict[str, Any], path: Path) -> None:
    plt = _plt()
    from matplotlib.colors import to_rgba
    s = doc["fig8"]["systems"]
    names = [n for n in FIG8_ORDER if n in s]
    fig, ax = plt.subplots(figsize=(8.5 if len(names) < 6 else 10.5, 4.8))
    top = 1.0
    for i, n in enumerate(names):
        r = s[n]
        finite = _finite(r["hi"])
        top = max(top, r["hi"] if finite else r["mean"], r["mean"])
        # a trajectory-triggered system: its model-triggered version's colour, lighter
        colour = to_rgba(FIG8_COLOURS[n.removesuffix("_trajectory")],
                         0.45 if n.endswith("_trajectory") else 1.0)
        ax.bar(i, r["mean"], 0.7, color=colour, edgecolor="0.3",
               hatch="//" if r["lower_bound"] else None)
        lo = r["lo"] if _finite(r["lo"]) else r["mean"]
        ax.errorbar(i, r["mean"], yerr=[[r["mean"] - lo], [r["hi"] - r["mean"] if finite
                                                           else 0.0]], color="k", capsize=3,
                    lw=1)
        if not finite:  # resamples without interventions: the interval is open upwards
            ax.annotate("", (i, r["mean"] * 2.5), (i, r["mean"]),
                        arrowprops={"arrowstyle": "->", "lw": 1})
            top = max(top, r["mean"] * 2.5)
        # at the bar's left edge, clear of the error bar through its centre
        ax.annotate(f"{r['interventions']} int.\n{r['distance']:.0f} m", (i - 0.33, 0),
                    xycoords=("data", "axes fraction"), xytext=(0, 3),
                    textcoords="offset points", ha="left", fontsize=7)
    paper = {"learned_response": FIG8_LEARNED_M,
             "reactive": FIG8_LEARNED_M / FIG8_RATIO["reactive"],
             "deliberative": FIG8_LEARNED_M / FIG8_RATIO["deliberative"]}
    for i, n in enumerate(names):
        if n in paper:  # filled: the paper's number; hollow: an upper bound from its ratios
            ax.plot(i, paper[n], "kd", ms=7, mfc="k" if n == "learned_response" else "none")
    ax.set_yscale("log")
    los = [s[n]["lo"] for n in names if _finite(s[n]["lo"]) and s[n]["lo"] > 0]
    ax.set_ylim(min([1.0, *(0.7 * lo for lo in los)]), max(top, FIG8_LEARNED_M) * 2)
    ax.set_xticks(range(len(names)), [LABELS.get(n, n) for n in names], rotation=20,
                  ha="right", fontsize=8)
    ax.set_ylabel("distance per intervention [m] (log)")
    n_forests = s[names[0]]["n"] if names else 0
    ax.set_title(f"Fig. 8: {n_forests} held-out forests, the same for every system; hatched: "
                 "no intervention (a lower bound)\npaper (real forest): filled diamond, hollow "
                 "= upper bound from its ratios", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def regret(doc: dict[str, Any], path: Path) -> None:
    plt = _plt()
    bd = doc["fig7"].get("bandit", {})
    fig, ax = plt.subplots(figsize=(7, 4.4))
    T = 0
    for i, (name, r) in enumerate(bd.items()):
        m = np.asarray(r["regret_oracle_mean"])
        T = len(m)
        t = np.arange(1, T + 1)
        ax.plot(t, m, color=f"C{i}", label=LABELS.get(name, name))
        ax.fill_between(t, r["regret_oracle_lo"], r["regret_oracle_hi"], color=f"C{i}",
                        alpha=0.2)
        ax.axvline(r["n_train"], color="0.5", ls=":", lw=1)
    if T:
        rr = doc["fig7"]["random_regret_per_step"]
        ax.plot(np.arange(1, T + 1), rr * np.arange(1, T + 1), "k--", lw=1,
                label="uniform random (expected)")
    ax.set_xlabel("failures seen (training stream, then held-out after the dotted line)")
    ax.set_ylabel("cumulative regret vs oracle [failures]")
    ax.legend(fontsize=8)
    ax.set_title("Bandits learning from one observed outcome per failure", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def all_figures(doc: dict[str, Any], out: Path) -> None:
    fig7(doc, out / "fig7.png")
    fig8(doc, out / "fig8.png")
    regret(doc, out / "regret.png")
