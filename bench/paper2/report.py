"""``report.md`` from the ``results.json`` document: introspection on held-out forests,
Fig. 7 (recovery per policy, paired differences), Fig. 8 (distance between interventions),
the bandits' regret, the reactive controller's DAgger, and the issue's checks, each with
its uncertainty and the paper's numbers beside."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from bench.paper2.figures import FIGURES, fig7_rows
from bench.paper2.paper import FIG7, FIG8_LEARNED_M, FIG8_RATIO, FIG8_TEXT, LABELS
from bench.paper2.scales import (
    DAGGER_SEED,
    FAIL_TEST_SEED0,
    FAIL_TRAIN_SEED0,
    FIG8_SEED,
    FRAMES_SEEDS,
    Scale,
)


def pct(x: float | None) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def num(x: float | None, spec: str) -> str:
    """``x`` formatted by ``spec``; "-" where it is not measured (None: NaN or infinity in
    ``results.json``, which writes them as null; or NaN)."""
    return "-" if x is None or math.isnan(x) else f"{x:{spec}}"


def ci(m: dict[str, Any], scale: float = 100.0, digits: int = 1) -> str:
    def f(v: float | None) -> str:  # None: results.json's null for an unbounded end
        return "inf" if v is None or not math.isfinite(v) else f"{scale * v:.{digits}f}"

    return f"{f(m['mean'])} [{f(m['lo'])}, {f(m['hi'])}]"


def table(head: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """A markdown table: the header row, its rule, one line per row (cells as ``str``)."""
    return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def paper_pct(x: float | None) -> str:
    """The paper's rate beside ours, as a cell ("" where the paper has none)."""
    return "" if x is None else pct(x) + " %"


def header(doc: dict[str, Any]) -> list[str]:
    h = doc["header"]
    lines = [f"# f2f bench paper2 — scale `{h['scale']}`", "",
             "The second paper (learned failure response for a monocular quadrotor in a "
             "forest): introspection, Fig. 7 and Fig. 8, reproduced in simulation.", "",
             "| | |", "|---|---|",
             f"| command | `{h['command']}` |",
             f"| scale | {h['describe']} |",
             f"| commit | `{h['commit']}` |",
             f"| started (UTC) | {h['started_utc']} |",
             f"| wall time | {h['wall_s'] / 60:.1f} min (CPU {h['cpu_s'] / 60:.1f} min"
             + ("" if h.get("backend", "local") == "local" else ", this process only: the Ray "
                "workers' is not counted") + "); steps "
             + ", ".join(f"{k} {v / 60:.1f}" for k, v in h["steps_s"].items()) + " min |",
             f"| machine | {h['cpu_count']} cores, "
             f"{h.get('compute', str(h['workers']) + ' workers')}, "
             f"nice {h['nice']}; "
             f"load average at the start {h['load_average_start']}, at the end "
             f"{h['load_average_end']} (shared machine: wall time scales with the load) |",
             f"| data | `{h['data_dir']}` |"]
    for f in h["files"]:
        src = ("" if "source" not in f else f", source `{f['source']}`" if f["source"]
               else ", source not recorded")
        lines.append(f"| {f['role']} | `{f['path'].rsplit('/', 1)[-1]}`: {f['n']} samples, job "
                     f"seed {f['seed']}, {'reused' if f['reused'] else 'generated'}{src} |")
    return lines + [""]


def auc_ci(r: dict[str, Any]) -> str:
    ci = r.get("roc_auc_ci")
    return f" [{num(ci['lo'], '.3f')}, {num(ci['hi'], '.3f')}]" if ci else ""


def label_rows(intro: dict[str, Any]) -> dict[str, Any]:
    """The evaluated (label, score) rows: the trained labels, then the trajectory label
    scored by the model's failure score and by an fc7 SVM fitted to it (when measured)."""
    rows = dict(intro["eval"])
    tr = intro.get("trajectory") or {}
    if "trigger" in tr:
        rows["trajectory (failure score)"] = tr["trigger"]
    if "overall" in tr.get("svm", {}):
        rows["trajectory (fc7 SVM)"] = tr["svm"]
    if "overall" in tr.get("smoothed", {}):
        rows[smoothed_name(tr["smoothed"])] = tr["smoothed"]
    for name, r in (tr.get("joint") or {}).get("eval", {}).items():
        rows[f"{name} (net trained on both labels)"] = r
    return rows


def smoothed_name(r: dict[str, Any]) -> str:
    return f"trajectory (fc7 SVM, causal mean of {r['window']} frames)"


def trajectory_result(intro: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """(row name, row) of the trajectory label the issue's check reads: the declared
    candidate, the fc7 SVM's decision averaged causally over a window chosen on the
    calibration forests (declared before its held-out result was seen; the other rows had
    been seen when it was chosen), else the network trained on both labels, else the SVM
    fitted to it on the depth-trained network's features, else that network's failure
    score, else None (not measured)."""
    tr = intro.get("trajectory") or {}
    if "overall" in tr.get("smoothed", {}):
        return smoothed_name(tr["smoothed"]), tr["smoothed"]
    joint = (tr.get("joint") or {}).get("eval", {})
    if "trajectory" in joint:
        return "trajectory (net trained on both labels)", joint["trajectory"]
    if "overall" in tr.get("svm", {}):
        return "trajectory (fc7 SVM)", tr["svm"]
    if "trigger" in tr:
        return "trajectory (failure score)", tr["trigger"]
    return None


def introspection(doc: dict[str, Any]) -> list[str]:
    intro = doc["introspection"]
    fit, ev = intro["fit"], label_rows(intro)
    lines = ["## Introspection on held-out forests", "",
             f"Two-stream ConvNet trained from scratch on {fit['train_frames']} frames of "
             f"{fit['train_forests']} training forests, its fc7 features into a linear SVM, "
             f"Platt-scaled and thresholded (best F1) on {fit['calibration_frames']} frames of "
             f"{fit['calibration_forests']} calibration forests (model "
             f"`{intro['model_sha256']}`); evaluated once on the held-out flights.", ""]
    lines += table(
        ("label", "frames", "failure rate", "precision", "recall", "ROC-AUC [95 % CI]",
         "PR-AUC", "threshold", "onsets", "detected", "fired before onset",
         "median lead [frames (s)]"),
        ((name, o["n"], f"{pct(o['n_positive'] / max(o['n'], 1))} %", pct(o["precision"]),
          pct(o["recall"]), num(o["roc_auc"], ".3f") + auc_ci(r), num(o["pr_auc"], ".3f"),
          f"{o['threshold']:.3f}", ld["onsets"], ld["detected"], ld["before_onset"],
          f"{num(ld['median_frames'], '.1f')} ({num(ld['median_s'], '.2f')})")
         for name, r, o, ld in ((n, r, r["overall"], r["lead"]) for n, r in ev.items())))
    lines += ["", "ROC-AUC intervals: percentile bootstrap over held-out forests (1,000 "
              "resamples); the median lead counts detected onsets only, and an alarm that is on "
              "most of the time (low precision) leads trivially."]
    lines += ["", "Per condition (held-out frames):", ""]
    lines += table(
        ("label", "condition", "frames", "failure rate", "precision", "recall", "ROC-AUC"),
        ((name, c, m["n"], f"{pct(m['failure_rate'])} %", pct(m["precision"]),
          pct(m["recall"]), _auc(m.get("roc_auc", float("nan"))))
         for name, r in ev.items() for c, m in r["per_condition"].items()))
    tr = intro.get("trajectory")
    if tr:
        fa = tr.get("flown_again", {})
        lines += ["", "The network is trained on the depth-quality label. The trajectory "
                  "label (the paper's definition: the chosen or the best primitive misjudged, "
                  "judged on rendered depth) comes from flying every recorded flight again "
                  "with it on (byte-identical frames, checked); it fires on "
                  f"{pct(tr['trigger']['failure_rate'])} % of held-out and "
                  f"{pct(tr['train_failure_rate'])} % of training frames. 'failure score' is "
                  "the model's own alarm score; 'fc7 SVM' a linear SVM on the same fc7 "
                  "features fitted to the trajectory label on the training flights "
                  f"(flown again in this run: {fa.get('flights', 0)} flights, the rest reused "
                  "from the data directory); 'net trained on "
                  "both labels' a second network of the same size and protocol with a head "
                  "and an SVM per label."]
        sm = tr.get("smoothed", {})
        if "overall" in sm:
            sel = ", ".join(f"{k}: {v:.3f}" for k, v in sm["selection"].items())
            lines += ["", f"'{smoothed_name(sm)}' is the fc7 SVM's decision averaged over "
                      f"the last {sm['window']} frames of the same flight segment (no later "
                      "frame), Platt-scaled and thresholded on the calibration forests; the "
                      "window was chosen there from a fixed grid (calibration ROC-AUC per "
                      f"window: {sel}). The issue's check reads this row: it is the "
                      "candidate declared before its held-out result was seen (the other "
                      "trajectory rows' held-out results were known when it was chosen)."]
        else:
            lines += ["", "The issue's check reads the trajectory row of the net trained on "
                      "both labels."]
    else:
        lines += ["", "The trajectory label was not measured in this run."]
    lines += [""]
    return lines


def _auc(auc: float | None) -> str:
    return "-" if auc is None or math.isnan(auc) else f"{auc:.3f}"


def data_section(doc: dict[str, Any]) -> list[str]:
    c = doc["fig7"]["counts"]
    lines = ["## Counterfactual failures", "",
             "Each failure is an introspection alarm in flight, replayed from the saved state "
             "with all four maneuvers (bit-exact, tested); frames recorded during each maneuver "
             "until recovery or its end, thinned greedily in L1 in the response-feature space "
             "to 10 % per maneuver (Eq. 1).", ""]
    lines += table(("forests", "samples", "failures", "maneuver frames", "kept by L1 thinning"),
                   ((name, r["samples"], r["failures"], r["maneuver_frames"], r["kept_frames"])
                    for name, r in (("training", c["train"]), ("held-out", c["test"]))))
    tot = c["train"]["failures"] + c["test"]["failures"]
    lines += ["", f"{tot} counterfactual failures in total (the issue asks for >= 1,000). "
              "Training, held-out, DAgger and Fig. 8 forests are disjoint (checked: "
              f"{doc['disjoint']}).", ""]
    return lines


def fig7(doc: dict[str, Any]) -> list[str]:
    f7 = doc["fig7"]
    lines = ["## Fig. 7(a): recovery on held-out counterfactual failures (hand-flown analogue)",
             "",
             f"Policies fitted on {f7['n_train']} training failures ({f7['train_frames']} kept "
             f"maneuver frames), evaluated once on {f7['n_test']} held-out failures: the "
             "recovery rate is the share of held-out failures the chosen maneuver recovers "
             "(random: in expectation), 95 % bootstrap CIs over forests. The learned policy is "
             f"`{f7['learned']}`, the candidate with the best forest-grouped cross-validated "
             "recovery on the training failures (chosen before the held-out ones are read). "
             f"Best constant maneuver (training): `{f7['best_constant']}`.", ""]
    lines += table(("policy", "recovery [%] (95 % CI)", "paper (hand-flown)"),
                   ((LABELS.get(n, n), f"{100 * m:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]",
                     paper_pct(FIG7["hand_flown"].get(n))) for n, m, lo, hi in fig7_rows(doc)))
    lines += ["", "Paired differences on the same held-out failures (percentage points, 95 % "
              "bootstrap CI):", ""]
    lines += table(("difference", "mean [95 % CI]", "verdict"),
                   ((k, ci(v), "learned better" if v["lo"] > 0 else "learned worse"
                     if v["hi"] < 0 else "not distinguishable") for k, v in f7["paired"].items()))
    gap = f7["paired"]["learned-oracle"]
    lines += ["", f"Distance to the oracle: {100 * gap['mean']:.1f} points "
              f"[{100 * gap['lo']:.1f}, {100 * gap['hi']:.1f}].", "",
              "Candidates (forest-grouped CV on training failures):", ""]
    lines += table(("candidate", "C", "CV recovery [%]", "note"),
                   ((LABELS.get(n, n), f"{c['C']:g}",
                     "-" if c["cv_recovery"] < 0 else pct(c["cv_recovery"]),
                     f"not fitted: {c['error']}" if "error" in c else "")
                    for n, c in f7["cv"].items()))
    lines += ["", "Recovery by maneuver [%]: training "
              + ", ".join(f"{k} {pct(v)}" for k, v in f7["train_recovery_by_maneuver"].items())
              + "; held-out " + ", ".join(f"{k} {pct(v)}" for k, v in
                                          f7["test_recovery_by_maneuver"].items()) + ".", "",
              "Per condition (held-out, recovery [%]):", ""]
    lines += table(("condition", "n", "learned", "random", "best constant", "oracle"),
                   ((c, r["n"], pct(r["learned"]), pct(r["random"]), pct(r["best_constant"]),
                     pct(r["oracle"])) for c, r in f7["per_condition"].items()))
    fr = doc["fig8"]["flight_recovery"]
    lines += ["", "## Fig. 7(b): recovery in flight", "",
              "Responses flown in the Fig. 8 flights (a response that fails is followed by "
              "another, as in the paper), 95 % bootstrap CI over forests.", ""]
    flown = {"learned_response": FIG7["flight"]["learned"],
             "random_response": FIG7["flight"]["random"]}
    lines += table(("system", "responses", "recovered [%] (95 % CI)", "paper (flight)"),
                   ((LABELS.get(n, n), r["n"], ci(r), paper_pct(flown.get(n)))
                    for n, r in fr.items()))
    return lines + [""] + simulator_note(doc, short=True)


def simulator_note(doc: dict[str, Any], short: bool = False) -> list[str]:
    """Whether the Fig. 8 flights (and so Fig. 7(b)'s responses) were flown under this
    checkout's forest simulator: a flight is cached by the models it flies with, so a rerun
    reuses one flown before a simulator change (``fig8.simulator``; none in a results.json
    written before it was recorded)."""
    sim = doc["fig8"].get("simulator")
    if not sim:
        return []
    old = sim["older"] + sim["unknown"]
    if short:  # Fig. 7(b): a pointer to Fig. 8's note, only when there is something to say
        return ([f"Flown under an older simulator: {old} of {sim['flights']} flights (see "
                 "Fig. 8).", ""] if old else [])
    if not old:
        return [f"Every one of the {sim['flights']} flights was flown under this checkout's "
                f"simulator (fingerprint `{sim['fingerprint']}` of the flight's source, "
                "`datagen.provenance.FOREST_SOURCES`).", ""]
    command = doc["header"].get("command") or "f2f bench paper2 ..."
    return [f"**Flown under an older simulator: {old} of {sim['flights']} flights** "
            f"({sim['older']} under another fingerprint, {sim['unknown']} unknown: cached "
            "before the fingerprint was recorded; this checkout's is "
            f"`{sim['fingerprint']}`): their rows are the older simulator's. Re-fly them with "
            f"`{command} --refly-stale`.", ""]


SOURCE_NAMES = {"frames": "recorded-flight files", "failures": "failure chunks",
                "trajectory": "trajectory-label files", "reactive": "reactive controller",
                "flight": "Fig. 8 flights"}


def sources_note(doc: dict[str, Any]) -> list[str]:
    """Which caches were made by this checkout's source and which by other (or unrecorded)
    source (``sources``; none in a results.json written before it was recorded): loud when
    any is stale, since their numbers are then the other source's."""
    src = {k: v for k, v in (doc.get("sources") or {}).items() if v}
    if not src:
        return []
    bad = {k: v["older"] + v["unknown"] for k, v in src.items()}
    lines = ["## The source each cache was made by", ""]
    if any(bad.values()):
        command = doc["header"].get("command") or "f2f bench paper2 ..."
        lines += ["**Stale caches: " + ", ".join(f"{n} of {src[k]['n']} {SOURCE_NAMES[k]}"
                                                  for k, n in bad.items() if n)
                  + " were made by other source than this checkout's** (or before the source "
                  "was recorded): their numbers are that source's. Fig. 8 flights and the "
                  f"reactive controller are made again by `{command} --refly-stale` (the old "
                  "files kept under `stale/`); datasets and trajectory labels are kept by their "
                  "job keys: move the files listed in results.json's `sources` aside to make "
                  "them again.", ""]
    else:
        lines += ["Every cache was made by this checkout's source.", ""]
    lines += table(("cache", "this checkout's", "other source", "none recorded", "fingerprint"),
                   ((SOURCE_NAMES.get(k, k), v["current"], v["older"], v["unknown"],
                     f"`{v['fingerprint']}`") for k, v in src.items()))
    return lines + ["", "Fingerprint: SHA-256 of the source files each kind is made by "
                    "(`datagen.provenance.FOREST_SOURCES`; docs/paper2.md).", ""]


def fig8(doc: dict[str, Any]) -> list[str]:
    s = doc["fig8"]["systems"]
    paper = {"learned_response": f"> {FIG8_LEARNED_M:.0f}",
             "reactive": f"< {FIG8_LEARNED_M / FIG8_RATIO['reactive']:.0f} (1/6 of ours)",
             "deliberative": f"< {FIG8_LEARNED_M / FIG8_RATIO['deliberative']:.0f} (1/2)"}
    lines = ["## Fig. 8: distance between interventions", "",
             "Every system flies the same held-out forests under the same drawn situation. "
             "Censored-aware: total distance flown over total interventions (the distance "
             "after a flight's last intervention counts, with no intervention), 95 % "
             "percentile bootstrap over forests (inf: resamples without interventions). "
             "Interventions: a crash, closer than the safety distance to a trunk, or 3 "
             "successive failed responses.", ""]
    lines += table(
        ("system", "forests", "reached the end", "distance [m]",
         "interventions (crash / too close / failed responses)", "alarms", "alarms per km",
         "distance per intervention [m] (95 % CI)", "paper [m]"),
        ((LABELS.get(n, n), r["n"], r["completed"], f"{r['distance']:.0f}",
          f"{r['interventions']} ({r['crashes']} / {r['too_close']} / "
          f"{r['failed_recoveries']})", r["alarms"],
          f"{1000 * r['alarms'] / r['distance']:.0f}" if r["distance"] else "-",
          f"≥ {r['mean']:.0f} (no intervention)" if r["lower_bound"] else ci(r, 1.0, 0),
          paper.get(n, "")) for n, r in s.items()))
    lines += ["", f"The paper: {FIG8_TEXT}.", ""]
    lines += simulator_note(doc)
    lines += trigger_note(doc)
    pr = doc["fig8"]["paired"]
    if pr:
        lines += ["Paired on the same forests: ratio of distance per intervention, system A "
                  "over system B (distance / (interventions + 1) per system, so that a "
                  "resample without interventions stays finite), 95 % bootstrap CI over "
                  "forests:", ""]
        lines += table(("A / B", "mean [95 % CI]"),
                       ((" / ".join(LABELS.get(x, x) for x in k.split("/")), ci(v, 1.0, 2))
                        for k, v in pr.items()))
        lines.append("")
    order = sorted(s, key=lambda n: -s[n]["mean"])
    lines += ["Ordering by the estimate: " + " > ".join(LABELS.get(n, n) for n in order) + ".",
              ""]
    return lines


def trigger_note(doc: dict[str, Any]) -> list[str]:
    """What the trajectory-triggered systems respond to, when they were flown."""
    from learn.forest.systems import TRIGGERED

    s = doc["fig8"]["systems"]
    flown = [n for n in TRIGGERED if n in s]
    tr = doc["introspection"].get("trajectory") or {}
    if not flown or "score" not in tr.get("svm", {}):
        return []
    depth = doc["introspection"]["fit"].get("thresholds", {})
    dth = ", ".join(f"{k} {v:.3f}" for k, v in depth.items())
    return [f"{', '.join(LABELS.get(n, n) for n in flown)}: the same response, policy, "
            "trigger length, intervention rule and forests as the model-triggered version, "
            "but the alarm is the per-frame fc7 SVM fitted to the trajectory label on the "
            "training forests (the 'trajectory (fc7 SVM)' row above), its threshold "
            f"{tr['svm']['score']['threshold']:.3f} the best F1 on the calibration forests "
            f"(the model's own trigger: threshold {dth}, chosen by the same rule; file "
            f"`{tr.get('trigger_file', '').rsplit('/', 1)[-1]}`). The rule was declared "
            "before these flights were flown (docs/paper2.md).", ""]


def bandits(doc: dict[str, Any]) -> list[str]:
    from learn.forest.bandit import regret_exponent

    bd = doc["fig7"]["bandit"]
    lines = ["## Contextual bandits: learning from one outcome per failure", "",
             "LinUCB and linear Thompson sampling on the trigger frame's response features "
             "(standardized, PCA 16, bias), over the training failures then the held-out ones "
             "in random orders; only the pulled maneuver's outcome is observed. Regret counts "
             "failures the oracle would have recovered and the bandit did not.", ""]
    rr = doc["fig7"]["random_regret_per_step"]
    rows = []
    for n, r in bd.items():
        m = np.asarray(r["regret_oracle_mean"])
        T = len(m)
        slope = regret_exponent(m, start=min(20, T // 4))
        rows.append((LABELS.get(n, n), T, f"{m[-1]:.1f} ({r['regret_oracle_lo'][-1]:.1f}-"
                     f"{r['regret_oracle_hi'][-1]:.1f})", f"{r['regret_constant_mean'][-1]:.1f}",
                     f"{slope:.2f}", pct(r["heldout_recovery"]), f"{rr * T:.1f}"))
    lines += table(("bandit", "stream", "final regret vs oracle (5-95 %)",
                    "regret vs best constant", "log-log slope", "held-out recovery [%]",
                    "uniform random's regret"), rows)
    return lines + ["", "A slope below 1 is sublinear regret; on the synthetic problem of the "
                    "tests both bandits reach < 0.6.", ""]


def dagger(doc: dict[str, Any]) -> list[str]:
    d = doc["dagger"]
    lines = ["## Reactive controller (DAgger)", "",
             "Image (thumbnail + optical flow) in, heading change out (15 classes); the expert "
             "is the primitive planner on rendered true depth. Iteration 0 is behaviour "
             "cloning; later iterations fly the learner with probability 1 - 0.5^i per frame "
             f"and the expert labels every frame ({d['seconds'] / 60:.1f} min).", ""]
    lines += table(("iteration", "beta", "frames so far", "interventions while collecting",
                    "distance [m]"),
                   ((h["iteration"], f"{h['beta']:.2f}", h["frames"], h["interventions"],
                     f"{h['distance']:.0f}") for h in d["history"]))
    return lines + [""]


def checks(doc: dict[str, Any]) -> list[str]:
    f7 = doc["fig7"]
    c = f7["counts"]
    tot = c["train"]["failures"] + c["test"]["failures"]
    p = f7["paired"]
    beat = p["learned-random"]["lo"] > 0 and p["learned-best_constant"]["lo"] > 0
    ev = doc["introspection"]["eval"]
    traj = trajectory_result(doc["introspection"])
    s8 = doc["fig8"]["systems"]
    four = all(n in s8 for n in ("reactive", "deliberative", "introspection_hover",
                                 "learned_response"))
    same = len({s8[n]["n"] for n in s8}) == 1 if s8 else False

    def mark(ok: bool) -> str:
        return "holds" if ok else "does not hold"

    lines = ["## The issue's checks (measured in this run)", "",
             f"- >= 1,000 counterfactual failures on disjoint training / held-out forests: "
             f"{mark(tot >= 1000)} ({tot}; training {c['train']['failures']}, held-out "
             f"{c['test']['failures']}; disjoint: checked).",
             f"- Learned beats random and the best constant by more than the paired 95 % CI: "
             f"{mark(beat)} (learned - random {ci(p['learned-random'])}, learned - best "
             f"constant {ci(p['learned-best_constant'])}, learned - oracle "
             f"{ci(p['learned-oracle'])} points).",
             "- Introspection ROC-AUC >= 0.85 on held-out forests for the trajectory label: "
             + ("not measured in this run (depth label ROC-AUC "
                f"{num(ev[next(iter(ev))]['overall']['roc_auc'], '.3f')}, median lead "
                f"{num(ev[next(iter(ev))]['lead']['median_frames'], '.1f')} frames)"
                if traj is None
                else f"{mark((traj[1]['overall']['roc_auc'] or 0.0) >= 0.85)} (row '{traj[0]}': "
                f"ROC-AUC {num(traj[1]['overall']['roc_auc'], '.3f')}{auc_ci(traj[1])}, "
                f"median lead {num(traj[1]['lead']['median_frames'], '.1f')} frames)") + ".",
             f"- Fig. 8 has all four systems on the same held-out forests with CIs: "
             f"{mark(four and same)}.", ""]
    return lines


def commands(doc: dict[str, Any]) -> list[str]:
    h = doc["header"]
    sc = Scale.from_dict(h["scale_config"])  # the jobs' own overrides (bench.paper2.data)

    def sets(over: Sequence[str]) -> str:  # one --set per override (one value each)
        return " ".join(f"--set {o}" for o in over)

    frames_sets = sets(sc.frames_overrides())
    fail_sets = sets(sc.failures_overrides())
    where = ("" if sc.situations == "flight"
             else f", low light and low texture in {sc.situations}")
    return ["## Commands and seeds", "",
            f"- This report: `{h['command']}`",
            "- The datasets, alone (the names above carry each job's key): `f2f generate "
            f"--scene forest --preset introspection --n {sc.frames_train} --seed "
            f"{FRAMES_SEEDS[0]} {frames_sets} --out OUT.h5` (held out: --n "
            f"{sc.frames_test} --seed {FRAMES_SEEDS[1]}), `f2f generate --scene forest "
            f"--preset failures --introspection MODEL --n {sc.chunk} --seed S {fail_sets} "
            f"--out OUT.h5` for S = {FAIL_TRAIN_SEED0}.."
            f"{FAIL_TRAIN_SEED0 + sc.train_chunks - 1} (training) and {FAIL_TEST_SEED0}.."
            f"{FAIL_TEST_SEED0 + sc.test_chunks - 1} (held out)",
            f"- DAgger forests: job seed {DAGGER_SEED}; Fig. 8 forests: job seed {FIG8_SEED} "
            "(forest seed i = SeedSequence([job seed, i]), situation from the 'flight' "
            f"mixture{where}); policy seeds 0.", ""]


def render(doc: dict[str, Any]) -> str:
    lines = header(doc)
    lines += sources_note(doc)
    lines += checks(doc)
    lines += introspection(doc) + data_section(doc) + fig7(doc) + fig8(doc) + bandits(doc)
    lines += dagger(doc)
    lines += ["## Figures", ""] + [f"- `{k}`: {v}\n\n  ![{k}]({k})" for k, v in
                                    FIGURES.items()] + [""]
    lines += commands(doc)
    return "\n".join(lines) + "\n"
