"""Reference rules of Panda datasets: F1 of each trivial cue's best threshold, per fault.

Examples::

    f2f bench rules blur.h5 noise.h5
    f2f bench rules combination.h5 --json rules.json --resamples 2000

For every fault type in the files (and all rows together), the F1 of the best threshold
(``learn.metrics.best_f1_threshold``, fitted on those same rows: an in-sample upper bound of
what the cue explains) of (a) fault severity, (b) target-mask blob count, (c) pick-place
pixel distance, (d) missing detection / empty plan, and the geometric oracle (true poses
and planned grasp / place points). The 95 % CI is a percentile bootstrap over rows at the
fitted threshold (``learn.stats``). Rules are defined in ``bench.reference_rules``; the
oracle's per-margin shares of its flagged failures are printed below the table.

``fitted_oracle``: the geometric oracle fitted on calibration seeds
(:mod:`bench.fitted_oracle`: per fault family a logistic regression on geometry features,
stored in ``bench/fitted_oracle.json``; rows of a fault type without a model get "-"). It is
scored at the threshold chosen on its calibration rows, not refitted on these rows, so its
F1 is an out-of-sample one (the in-sample best-threshold F1 is printed below the table for
comparison with the other rules).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from f2f import jsonio

RULE_ORDER = ("severity", "blob_count", "pick_place_px", "missing", "empty_plan", "oracle",
              "fitted_oracle")
FITTED_LABEL = "geometric oracle (fitted on calibration seeds)"


def _f1(y: np.ndarray, pred: np.ndarray) -> float:
    """F1 of boolean predictions ``pred`` for boolean labels ``y`` (0 when neither has a
    positive)."""
    tp = float(np.sum(pred & y))
    den = 2 * tp + np.sum(pred & ~y) + np.sum(~pred & y)
    return float(2 * tp / den) if den else 0.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", type=Path, help="generated Panda dataset files")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap replicates")
    parser.add_argument("--json", default="", help="also write the results to this JSON file")
    parser.add_argument("--fitted-oracle", default="paper", metavar="NAME",
                        help="model of the fitted geometric oracle to score with ('none': "
                             "skip it; default: paper)")
    parser.add_argument("--fitted-oracle-file", type=Path, default=None, metavar="JSON",
                        help="models file (default: bench/fitted_oracle.json)")


def evaluate(files: list[Path], resamples: int = 2000, seed: int = 0,  # noqa: PLR0912, PLR0915
             fitted: str = "paper", fitted_file: Path | None = None) -> dict[str, dict]:
    """fault -> {"n", "failures", rule -> {"f1", "lo", "hi", "threshold"}} (fault "all":
    every row, severity thresholded per fault type). ``fitted``: the name of the fitted
    oracle's model in ``fitted_file`` (``"none"``: skip it); it keeps its own threshold."""
    from bench.paper1.references import RULES, Columns
    from bench.reference_rules import EXTRA_RULES, load
    from learn.metrics import best_f1_threshold
    from learn.stats import bootstrap, percentile_ci

    base, extra = Columns(files), load(files)
    y = extra.failure
    scores: dict[str, np.ndarray] = {}
    for name, fn in RULES.items():
        s = fn(base)
        if s is not None:
            scores[name] = np.asarray(s, dtype=np.float64)
    for name, fn2 in EXTRA_RULES.items():
        s = fn2(extra)
        if s is not None:
            scores[name] = np.asarray(s, dtype=np.float64)
    fixed: dict[str, float] = {}
    physics_note = ""
    if fitted != "none":
        from bench import fitted_oracle as fo

        models = fo.load_models(fitted_file or fo.DEFAULT_MODEL)
        fs = fo.score(extra, models[fitted]) if fitted in models else None
        if fs is not None and np.isfinite(fs).any():
            scores["fitted_oracle"] = fs
            fixed["fitted_oracle"] = 0.0  # the score is probability minus its threshold
            used = [m for f, m in models[fitted].items() if np.any(extra.fault_type == f)]
            physics_note = fo.physics_note(used, files)
        elif fitted not in models and models:
            from f2f.errors import InvalidParameterError

            raise InvalidParameterError(f"no fitted oracle named {fitted!r}; the models file "
                                        f"has {sorted(models)} (or pass 'none')")
    faults = sorted(set(extra.fault_type.tolist()))
    out: dict[str, dict] = {}
    for fault in [*faults, "all"] if len(faults) > 1 else faults:
        rows = np.ones(len(y), bool) if fault == "all" else extra.fault_type == fault
        yr = y[rows]
        res: dict = {"n": int(rows.sum()), "failures": int(yr.sum())}
        preds: dict[str, np.ndarray] = {}
        for name in RULE_ORDER:
            if name not in scores:
                continue
            s = scores[name][rows]
            if not np.all(np.isfinite(s)):
                continue  # rows without a model (the fitted oracle)
            if fault == "all" and name == "severity":
                pred = np.zeros(len(s), bool)
                for ft in faults:
                    sub = extra.fault_type[rows] == ft
                    thr = best_f1_threshold(yr[sub], s[sub])
                    pred[sub] = s[sub] >= thr
                res[name] = {"threshold": None}
            else:
                thr = fixed.get(name, best_f1_threshold(yr, s))
                pred = s >= thr
                res[name] = {"threshold": float(thr)}
                if name in fixed:
                    res[name]["f1_best_in_sample"] = _f1(yr, s >= best_f1_threshold(yr, s))
                    if physics_note:
                        res[name]["note"] = physics_note
            preds[name] = pred
        if preds and len(yr):
            reps = bootstrap(yr, preds, n_resamples=resamples, rng=np.random.default_rng(seed))
            for name, pred in preds.items():
                lo, hi = percentile_ci(reps[name]["f1"])
                res[name].update(f1=_f1(yr, pred), lo=lo, hi=hi)
        if "oracle" in scores:
            from bench.reference_rules import MARGINS, oracle_margins

            m = oracle_margins(extra)
            assert m is not None
            thr = res["oracle"]["threshold"]
            flagged = rows & (scores["oracle"] >= thr) & y
            arg = np.argmax(np.stack([m[k] for k in MARGINS]), axis=0)
            no_plan = extra.waypoints_len == 0
            share = {"no_plan": int(np.sum(flagged & no_plan))}
            share |= {k: int(np.sum(flagged & ~no_plan & (arg == j)))
                      for j, k in enumerate(MARGINS)}
            res["oracle_margin_share"] = share
        from bench.reference_rules import mechanisms

        mech = mechanisms(extra)
        if mech is not None:
            fails = rows & y
            res["mechanisms"] = {k: int(np.sum(mech[fails] == k)) for k in dict.fromkeys(
                mech[fails].tolist())}
        res["outcomes"] = outcome_counts(files, rows)
        phys = physical_steps(files)
        if phys:
            res["physics"] = {k: int(np.sum(v[rows & y])) for k, v in phys.items()}
        out[fault] = res
    return out


TURN_MIN_DEG = 15.0  # [deg] a cube that turned this far in the hand while carried


def physical_steps(files: list[Path]) -> dict[str, np.ndarray]:
    """Per row, the physical steps between the plan and the outcome (ground truth, each on
    its own, not exclusive): ``turned_in_hand`` (the cube turned > 15 deg in the hand while
    carried; files with ``hand_rotation_deg``), ``fell_off_rim`` (a place failure whose cube
    ended beside its cylinder, within the radius plus half a cube diagonal of the axis: it
    landed partly on the rim and fell), ``finger_hit_table`` (a finger pad touched the
    table: the grasp height was too low)."""
    import h5py

    from datagen import layout as L

    parts: dict[str, list[np.ndarray]] = {"turned_in_hand": [], "fell_off_rim": [],
                                          "finger_hit_table": []}
    for path in files:
        with h5py.File(path, "r") as f:
            g = f[L.SAMPLES]
            if not all(k in g for k in (L.OUTCOME, L.OFFSET_XY, L.CONTACT_PAIRS)):
                return {}
            try:
                cfg = json.loads(str(f.attrs[L.ATTR_CONFIG]))["panda"]["scene"]
            except (KeyError, TypeError, ValueError):
                cfg = {}
            radius = float(cfg.get("cylinder_radius", 0.05))
            size = float(cfg.get("cube_size", 0.04))
            ds = g[L.OUTCOME]
            lut = [str(x) for x in ds.attrs[L.ATTR_NAMES]]
            outcome = np.asarray([lut[int(v)] for v in ds[:]], dtype=object)
            n = len(outcome)
            rot = np.asarray(g[L.HAND_ROTATION_DEG][:], dtype=np.float64) \
                if L.HAND_ROTATION_DEG in g else np.zeros(n)
            parts["turned_in_hand"].append(np.nan_to_num(rot) > TURN_MIN_DEG)
            off = np.nan_to_num(np.asarray(g[L.OFFSET_XY][:], dtype=np.float64), nan=1.0)
            parts["fell_off_rim"].append((outcome == "place_failure")
                                         & (off < radius + size / np.sqrt(2)))
            pairs = g[L.CONTACT_PAIRS].asstr()[:]
            parts["finger_hit_table"].append(np.array(
                ["finger" in p and "table" in p for p in pairs], dtype=bool))
    return {k: np.concatenate(v) for k, v in parts.items()}


def outcome_counts(files: list[Path], rows: np.ndarray) -> dict[str, int]:
    """Outcome name -> count over ``rows`` of the files' rows concatenated."""
    import h5py

    from datagen import layout as L

    names: list[str] = []
    for path in files:
        with h5py.File(path, "r") as f:
            ds = f[L.SAMPLES][L.OUTCOME]
            lut = [str(x) for x in ds.attrs[L.ATTR_NAMES]]
            names.extend(lut[int(v)] for v in ds[:])
    arr = np.asarray(names, dtype=object)[rows]
    return {k: int(np.sum(arr == k)) for k in sorted(set(arr.tolist()))}


def format_results(res: dict[str, dict]) -> str:
    from bench.paper1.references import LABELS

    head = f"{'fault':<16} {'n':>5} {'fail':>5}  " + "  ".join(
        f"{n:>17}" for n in RULE_ORDER)
    lines = [head, "-" * len(head)]
    for fault, r in res.items():
        cells = []
        for name in RULE_ORDER:
            v = r.get(name)
            cells.append(f"{'-':>17}" if v is None or "f1" not in v else
                         f"{v['f1']:.2f} [{v['lo']:.2f},{v['hi']:.2f}]".rjust(17))
        lines.append(f"{fault:<16} {r['n']:>5} {r['failures']:>5}  " + "  ".join(cells))
    lines.append("")
    labels = {**LABELS, "fitted_oracle": FITTED_LABEL}
    lines.append("rules: " + "; ".join(f"{n} = {labels.get(n, n)}" for n in RULE_ORDER))
    for fault, r in res.items():
        v = r.get("fitted_oracle")
        if v is not None and "f1" in v:
            lines.append(f"fitted oracle, {fault}: F1 {v['f1']:.2f} at its calibration "
                         "threshold (in-sample best threshold: "
                         f"{v['f1_best_in_sample']:.2f}){'; ' + v['note'] if 'note' in v else ''}")
    for fault, r in res.items():
        if "oracle_margin_share" in r:
            lines.append(f"oracle, {fault}: flagged failures by largest margin "
                         f"{r['oracle_margin_share']}")
    for fault, r in res.items():
        lines.append(f"outcomes, {fault}: {r['outcomes']}")
        if "mechanisms" in r:
            lines.append(f"mechanisms of failures, {fault}: {r['mechanisms']}")
        if "physics" in r:
            lines.append(f"physical steps of failures, {fault}: {r['physics']}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from f2f.errors import InvalidParameterError

    if args.resamples < 1:
        raise InvalidParameterError(f"--resamples must be >= 1, got {args.resamples}")
    res = evaluate(list(args.files), args.resamples, fitted=args.fitted_oracle,
                   fitted_file=args.fitted_oracle_file)
    print(format_results(res))
    if args.json:
        Path(args.json).write_text(jsonio.dumps(res, indent=2, sort_keys=True))
        print(f"json: {args.json}")
    return 0
