"""Can a maneuver recover the failure? Low light and low texture over the whole flight
against the same conditions in stands, on the same seeds.

Examples::

    f2f bench situations --out runs/situations                  # 60 seeds x 2 + 40 good
    f2f bench situations --n 10 --good 0 --workers 2 --out runs/s10
    f2f bench situations --out runs/situations --backend ray --ray-address HEAD:6379

Each seed ``SEED..SEED+N-1`` is one failure sample of the collector
(``datagen.forest_failures.collect_failure``: fly until the ground-truth depth-quality
label fails on ``trigger_frames`` frames in a row, then fly all four maneuvers from the
saved state), drawn from the mixture ``local`` (low light, textureless; 0.5 each) twice:
``failures.situations=flight`` and ``=stands``. The same seed draws the same family, light
scale, sun and forest in both (the stands' layout comes from its own generator), so the
two are paired. ``--good`` seeds of good light (no stands to place) are the reference:
failures of the monocular depth itself. The simulator is the ``full`` scale's of ``f2f
bench paper2`` (the paper's 1 s / 5 s / 1 s maneuvers, a probe every 4th frame).

Writes ``DIR/samples.jsonl`` as each sample lands (a rerun resumes; samples of other
options are kept and not read), then ``report.md``, ``results.json`` and
``recovery.png``: per family and extent the oracle (any maneuver recovers), a random
maneuver (mean of the four), each maneuver, crashes, the alarm's time and where it came
(inside a stand, or with one within 6 m straight ahead), with 95 % bootstrap intervals, and
the paired stands - flight differences on the same seeds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from f2f.errors import InvalidParameterError

OUTPUT_DIRS = ("out",)
MIXTURE = "local"
SCALE = "full"  # the f2f bench paper2 scale whose simulator the samples fly
AHEAD = np.linspace(0.5, 6.0, 12)  # [m] points straight ahead checked for a stand


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=60, help="paired seeds (each flown twice)")
    parser.add_argument("--seed", type=int, default=900000, help="first seed")
    parser.add_argument("--good", type=int, default=40,
                        help="good-light reference seeds, from --seed (0: none)")
    parser.add_argument("--max-seconds", type=float, default=40.0,
                        help="flight before a sample gives up looking for a failure [s]")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--ray-address", default=None)
    parser.add_argument("--out", required=True, help="run directory (a rerun resumes)")
    parser.add_argument("--no-progress", action="store_true")


def sim_overrides() -> tuple[str, ...]:
    from bench.paper2.scales import get_scale

    return get_scale(SCALE).sim


def sample(job: tuple[int, str, str, float]) -> dict[str, Any]:
    """One failure sample's summary (a task: picklable in, JSON-able out)."""
    from bench.paper2.pipeline import base_config
    from bench.paper2.scales import get_scale
    from datagen import forest_layout as FL
    from datagen.forest_conditions import draw
    from datagen.forest_failures import collect_failure
    from datagen.forest_layout import FailuresConfig
    from sim.forest.forest import in_stands, patch, stand_discs

    seed, mixture, extent, max_seconds = job
    base = base_config(get_scale(SCALE))
    fc = FailuresConfig(mixture=mixture, situations=extent,  # type: ignore[arg-type]
                        max_seconds=max_seconds)
    row = collect_failure(seed, 0, fc, base)
    forest = draw(mixture, np.random.default_rng([seed, 5]), base, extent=extent).cfg.forest
    stands = stand_discs(forest, *patch(forest))
    x, y, _, yaw = (float(v) for v in row[FL.TRIGGER_POSE])
    ahead = np.column_stack([x + AHEAD * math.cos(yaw), y + AHEAD * math.sin(yaw)])
    has = bool(row[FL.HAS_FAILURE])
    return {"seed": seed, "mixture": mixture, "extent": extent, "max_seconds": max_seconds,
            "family": str(row[FL.FAMILY]), "has_failure": has,
            "recovered": [bool(v) for v in row[FL.RECOVERED]],
            "crashed": [bool(v) for v in row[FL.CRASHED]],
            "alarm_s": float(row[FL.FLIGHT_S]) if has else None,
            "in_stand": bool(in_stands(np.array([[x, y]]), stands)[0]) if has else None,
            "stand_ahead": bool(in_stands(ahead, stands).any()) if has else None,
            "cpu_s": float(row[FL.TIME_SAMPLE])}


def jobs_of(args: argparse.Namespace) -> list[tuple[int, str, str, float]]:
    seeds = range(args.seed, args.seed + args.n)
    out = [(s, MIXTURE, e, args.max_seconds) for s in seeds for e in ("flight", "stands")]
    return out + [(s, "good", "flight", args.max_seconds)
                  for s in range(args.seed, args.seed + args.good)]


def _key(d: dict[str, Any]) -> tuple[int, str, str, float]:
    return (int(d["seed"]), str(d["mixture"]), str(d["extent"]), float(d["max_seconds"]))


def read_samples(path: Path) -> dict[tuple[int, str, str, float], dict[str, Any]]:
    """The samples already in ``path`` (a line cut short by a kill is skipped)."""
    out: dict[tuple[int, str, str, float], dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                d = json.loads(line)
                out[_key(d)] = d
            except (ValueError, KeyError):
                continue
    return out


def summarize(rows: list[dict[str, Any]], seed: int = 0) -> dict[str, Any]:
    """Per (family, extent): recovery rates with 95 % bootstrap intervals, and the paired
    stands - flight differences of the oracle and the random maneuver on the same seeds."""
    from learn.forest.stats import bootstrap_mean, paired_difference
    from sim.forest.constants import MANEUVERS

    rng = np.random.default_rng(seed)
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["family"], r["extent"]), []).append(r)
    cells: list[dict[str, Any]] = []
    for (fam, ext), rs in sorted(groups.items()):
        fr = [r for r in rs if r["has_failure"]]
        cell: dict[str, Any] = {"family": fam, "extent": ext, "flights": len(rs),
                                "failures": len(fr)}
        if fr:
            rec = np.array([r["recovered"] for r in fr], float)
            cell.update(
                oracle=bootstrap_mean(rec.max(1), rng).as_dict(),
                random=bootstrap_mean(rec.mean(1), rng).as_dict(),
                maneuvers={m: float(rec[:, i].mean()) for i, m in enumerate(MANEUVERS)},
                best=bootstrap_mean(rec[:, int(np.argmax(rec.mean(0)))], rng).as_dict(),
                crashed=float(np.mean([r["crashed"] for r in fr])),
                alarm_s_median=float(np.median([r["alarm_s"] for r in fr])))
            if ext == "stands":
                cell["in_stand"] = bootstrap_mean([r["in_stand"] for r in fr], rng).as_dict()
                cell["in_or_ahead"] = bootstrap_mean(
                    [r["in_stand"] or r["stand_ahead"] for r in fr], rng).as_dict()
        cells.append(cell)
    by = {(r["seed"], r["extent"]): r for r in rows if r["mixture"] == MIXTURE}
    paired: list[dict[str, Any]] = []
    for fam in sorted({r["family"] for r in rows if r["mixture"] == MIXTURE}):
        pairs = [(a, by[(s, "stands")]) for (s, e), a in sorted(by.items())
                 if e == "flight" and a["family"] == fam and (s, "stands") in by
                 and a["has_failure"] and by[(s, "stands")]["has_failure"]]
        if pairs:
            paired.append({
                "family": fam, "seeds": len(pairs),
                "oracle": paired_difference([max(b["recovered"]) for _, b in pairs],
                                            [max(a["recovered"]) for a, _ in pairs],
                                            rng).as_dict(),
                "random": paired_difference([np.mean(b["recovered"]) for _, b in pairs],
                                            [np.mean(a["recovered"]) for a, _ in pairs],
                                            rng).as_dict()})
    return {"cells": cells, "paired": paired}


def _pct(iv: dict[str, float]) -> str:
    return f"{100 * iv['mean']:.0f} % [{100 * iv['lo']:.0f}, {100 * iv['hi']:.0f}]"


def report(summary: dict[str, Any], args: argparse.Namespace) -> str:
    from sim.forest.constants import MANEUVERS

    lines = ["# Recovery by situation extent (`f2f bench situations`)", "",
             f"Seeds {args.seed}..{args.seed + args.n - 1} (mixture `{MIXTURE}`, each flown "
             f"with whole-flight situations and with stands), good light on "
             f"{args.good} seeds from {args.seed}; ground-truth trigger, "
             f"{args.max_seconds:g} s cap, simulator overrides {list(sim_overrides())}. "
             "Rates over failures with 95 % bootstrap intervals.", "",
             "| family | situations | failures / flights | oracle | best single maneuver "
             "(in-sample) | random | "
             + " / ".join(MANEUVERS) + " | crashed | median alarm [s] | alarm in a stand "
             "| in or one ahead (6 m) |", "|---" * 11 + "|"]
    for c in summary["cells"]:
        if not c["failures"]:
            lines.append(f"| {c['family']} | {c['extent']} | 0 / {c['flights']} |" + " |" * 8)
            continue
        man = " / ".join(f"{100 * c['maneuvers'][m]:.0f}" for m in MANEUVERS)
        where = (f"{_pct(c['in_stand'])} | {_pct(c['in_or_ahead'])}" if "in_stand" in c
                 else "- | -")
        ext = "-" if c["family"] == "good" else c["extent"]
        lines.append(f"| {c['family']} | {ext} | {c['failures']} / {c['flights']} | "
                     f"{_pct(c['oracle'])} | {_pct(c['best'])} | {_pct(c['random'])} | {man} | "
                     f"{100 * c['crashed']:.0f} % | {c['alarm_s_median']:.1f} | {where} |")
    lines += ["", "Paired on the same seeds, stands - whole flight [points, 95 % CI]:", "",
              "| family | seeds | oracle | random |", "|---|---|---|---|"]
    for p in summary["paired"]:
        lines.append(f"| {p['family']} | {p['seeds']} | {_pct(p['oracle'])} | "
                     f"{_pct(p['random'])} |")
    lines += ["", "![recovery](recovery.png)", "",
              f"Command: `f2f bench situations --n {args.n} --seed {args.seed} --good "
              f"{args.good} --max-seconds {args.max_seconds:g} --out DIR`", ""]
    return "\n".join(lines)


def figure(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = [c for c in summary["cells"] if c["failures"]]
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    x, w = np.arange(len(cells)), 0.27
    bars = (("oracle", "oracle (any maneuver)", "tab:green"),
            ("best", "best single maneuver (in-sample)", "tab:blue"),
            ("random", "random maneuver", "tab:gray"))
    for k, (name, label, color) in enumerate(bars):
        m = np.array([c[name]["mean"] for c in cells])
        err = np.array([[c[name]["mean"] - c[name]["lo"], c[name]["hi"] - c[name]["mean"]]
                        for c in cells]).T
        ax.bar(x + (k - 1) * w, 100 * m, w, yerr=100 * err, color=color, capsize=3,
               label=label)
    ax.set_xticks(x, [("good light" if c["family"] == "good" else
                       f"{c['family'].replace('_', ' ')}\n{c['extent']}") for c in cells])
    ax.set_ylabel("failures recovered [%]")
    ax.set_ylim(0, 122)
    ax.set_yticks(range(0, 101, 20))
    ax.legend(fontsize=8, loc="upper center", ncol=3, frameon=False)
    ax.set_title("Recovery: whole-flight situations vs stands (same seeds, 95 % CI)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    from datagen.tasks import pool_map
    from f2f import jsonio

    for name in ("n", "workers"):
        if getattr(args, name) < 1:
            raise InvalidParameterError(f"--{name.replace('_', '-')} must be at least 1, "
                                        f"got {getattr(args, name)}")
    if args.good < 0 or args.seed < 0 or not args.max_seconds > 0:
        raise InvalidParameterError("--good and --seed must be non-negative and "
                                    "--max-seconds positive")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "samples.jsonl"
    have = read_samples(path)
    todo = [j for j in jobs_of(args) if j not in have]
    if have and path.read_bytes()[-1:] not in (b"", b"\n"):  # a line cut short by a kill
        with path.open("a") as f:
            f.write("\n")
    print(f"{len(have)} samples kept, {len(todo)} to fly", file=sys.stderr)
    with path.open("a") as f:
        def keep(_job: Any, row: dict[str, Any]) -> None:
            f.write(json.dumps(row, sort_keys=True) + "\n")
            f.flush()
            have[_key(row)] = row

        pool_map(sample, todo, workers=args.workers, backend=args.backend,
                 ray_address=args.ray_address, progress=not args.no_progress,
                 desc="failure samples", unit="sample", on_result=keep)
    rows = [have[j] for j in jobs_of(args)]
    summary = summarize(rows)
    with (out / "results.json").open("w") as f:
        jsonio.dump({"options": vars(args), "sim": list(sim_overrides()), **summary}, f,
                    indent=1, sort_keys=True)
    figure(summary, out / "recovery.png")
    (out / "report.md").write_text(report(summary, args))
    print(f"wrote {out / 'report.md'}", file=sys.stderr)
    return 0
