"""Compare a run with a baseline: the four checks, their findings and a readable diff.

Checks (docs/regress.md states each one's false-alarm rate):

- ``hash``: per case, the content hashes of images and labels. With the baseline's GL
  renderer and package versions they must be identical; the diff lists the seeds that
  changed, the outcome transitions and how far the grasp and place points moved. Under
  another renderer or other versions, ``images`` compares thumbnails within
  ``image_tol`` instead, and label changes are reported as warnings (the rate check decides).
- ``rate``: per case, whether the failure rate went up, by an exact one-sided test
  (:mod:`bench.regress.stats`) at ``rate_alpha`` split over the cases (Bonferroni).
- ``predictor``: F1 (at 0.5) and ROC AUC over every scored sample, dropped by more than
  ``f1_tol`` / ``auc_tol``.
- ``timing``: per case, CPU time per sample over the in-run reference, up by more than
  ``timing_tol`` (compared only on the baseline's renderer and CPU architecture).
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from bench.regress import records as R
from bench.regress import stats as S
from bench.regress.env import describe_difference
from bench.regress.suite import Checks

Status = Literal["fail", "warn", "pass", "skip"]
CHECKS = ("coverage", "hash", "images", "rate", "predictor", "timing")
_ORDER = {"fail": 0, "warn": 1, "skip": 2, "pass": 3}


@dataclass(frozen=True)
class Finding:
    check: str  # one of CHECKS
    case: str  # a case name, or "predictor" / "suite"
    status: Status
    summary: str  # one line
    details: tuple[str, ...] = ()


@dataclass
class Report:
    header: list[str]
    findings: list[Finding] = field(default_factory=list)

    def count(self, status: Status) -> int:
        return sum(f.status == status for f in self.findings)

    @property
    def exit_code(self) -> int:
        """1 when any check failed (CI fails), else 0."""
        return 1 if self.count("fail") else 0

    def text(self, verbose: bool = False) -> str:
        """The diff: header, every failure and warning with details (passes with verbose)."""
        lines = list(self.header)
        shown = [f for f in sorted(self.findings, key=lambda f: _ORDER[f.status])
                 if verbose or f.status in ("fail", "warn")]
        width = max((len(f.case) for f in shown), default=8)
        for f in shown:
            lines.append(f"{f.status.upper():<5} {f.check:<9} {f.case:<{width}}  {f.summary}")
            lines += [f"{'':<16}{'':<{width}}  {d}" for d in f.details]
        lines.append(f"regress: {self.count('fail')} failed, {self.count('warn')} warnings, "
                     f"{self.count('pass')} passed, {self.count('skip')} skipped")
        return "\n".join(lines)


def _pct(x: float) -> str:
    return "nan" if x != x else f"{100 * x:.1f}%"


def _rate(c: dict[str, Any]) -> str:
    lo, hi = c["ci"]
    return f"{_pct(c['rate'])} [{_pct(lo)}, {_pct(hi)}] ({c['k']}/{c['n']})"


def _seed_list(seeds: list[int] | list[str], limit: int = 8) -> str:
    more = f" and {len(seeds) - limit} more" if len(seeds) > limit else ""
    return " ".join(str(s) for s in seeds[:limit]) + more


def _transitions(base: list[dict[str, Any]], run: list[dict[str, Any]]) -> list[str]:
    """Outcome transitions of changed seeds, most common first (Panda)."""
    by: dict[tuple[str, str], list[int]] = collections.defaultdict(list)
    for b, r in zip(base, run):
        if b["outcome"] != r["outcome"]:
            by[(b["outcome"], r["outcome"])].append(r["seed"])
    return [f"{a} -> {z}: {len(s)} seed(s) ({_seed_list(s)})"
            for (a, z), s in sorted(by.items(), key=lambda kv: -len(kv[1]))]


def _point_shift(base: list[dict[str, Any]], run: list[dict[str, Any]], key: str,
                 name: str) -> list[str]:
    """How far the planned grasp/place points moved, over seeds where both exist [mm]."""
    d, lost, found = [], 0, 0
    for b, r in zip(base, run):
        pb, pr = np.asarray(b[key], float), np.asarray(r[key], float)
        fb, fr = bool(np.all(np.isfinite(pb))), bool(np.all(np.isfinite(pr)))
        if fb and fr:
            d.append(1000.0 * float(np.linalg.norm(pr - pb)))
        lost += fb and not fr
        found += fr and not fb
    moved = [x for x in d if x > 0.05]
    out = []
    if moved:
        out.append(f"{name} point moved on {len(moved)} of {len(d)} seeds: median "
                   f"{np.median(moved):.1f} mm, max {max(moved):.1f} mm")
    if lost or found:
        out.append(f"{name} point lost on {lost} seed(s), newly found on {found}")
    return out


def _config_note(b: dict[str, Any], r: dict[str, Any]) -> list[str]:
    if b.get("config_key") == r.get("config_key"):
        return []
    return [f"config differs from the baseline's (key {b.get('config_key')} -> "
            f"{r.get('config_key')}; overrides {b.get('overrides')} -> {r.get('overrides')})"]


def _hash_finding(name: str, b: dict[str, Any], r: dict[str, Any], exact: bool) -> Finding:
    br, rr = b["records"], r["records"]
    img = [x["seed"] for x, y in zip(br, rr) if x["img"] != y["img"]]
    lab = [x["seed"] for x, y in zip(br, rr) if x["lab"] != y["lab"]]
    n = len(rr)
    if not img and not lab:
        return Finding("hash", name, "pass", f"images and labels identical ({n} seeds)")
    details = _config_note(b, r)
    if lab:
        details.append(f"labels changed on seeds {_seed_list(lab)}")
    if img:
        details.append(f"images changed on seeds {_seed_list(img)}")
    if r["scene"] == "panda":
        details += _transitions(br, rr)
        details += _point_shift(br, rr, "pick", "grasp") + _point_shift(br, rr, "place", "place")
    else:
        for x, y in zip(br, rr):
            fx, fy = x["failed_frames"], y["failed_frames"]
            if fx != fy:
                diff = sum(a != c for a, c in zip(fx, fy))
                details.append(f"forest {y['seed']}: failure flag changed on {diff} of "
                               f"{len(fy)} counted frames ({fx.count('1')} -> {fy.count('1')} "
                               f"failed); distance {x['distance']} -> {y['distance']} m")
    what = f"labels changed on {len(lab)} of {n} seeds, images on {len(img)} of {n}"
    if exact:
        return Finding("hash", name, "fail", what, tuple(details))
    return Finding("hash", name, "warn",
                   what + " (other renderer/versions: expected; the rate check decides)",
                   tuple(details))


def _thumb_keys(recs: list[dict[str, Any]]) -> list[str]:
    keys: list[str] = []
    for x in recs:
        keys += [x["thumb"]] if "thumb" in x else list(x.get("thumbs", []))
    return keys


def _images_finding(name: str, b: dict[str, Any], r: dict[str, Any], bt: dict[str, str],
                    rt: dict[str, str], tol: float) -> Finding:
    pairs = [(kb, kr) for kb, kr in zip(_thumb_keys(b["records"]), _thumb_keys(r["records"]))
             if kb in bt and kr in rt]
    if not pairs:
        return Finding("images", name, "skip", "no thumbnails to compare")
    diffs = [(R.thumbnail_diff(bt[kb], rt[kr]), kr) for kb, kr in pairs]
    worst = max(d for d, _ in diffs)
    bad = [k.split(":", 2)[2] for d, k in diffs if d > tol]
    if bad:
        return Finding("images", name, "fail",
                       f"images differ beyond tolerance on {len(bad)} of {len(diffs)} "
                       f"thumbnails (max mean difference {worst:.2f} > {tol} levels)",
                       (f"seeds(:frames) {_seed_list(bad)}",))
    return Finding("images", name, "pass", f"images within tolerance: max mean thumbnail "
                   f"difference {worst:.2f} <= {tol} levels ({len(diffs)} thumbnails)")


def _rate_finding(name: str, b: dict[str, Any], r: dict[str, Any], alpha: float) -> Finding:
    head = f"failure rate {_rate(b)} -> {_rate(r)}"
    paired = r["scene"] == "panda" and b["seeds"] == r["seeds"]
    if paired:
        worse = sum((not x["failed"]) and y["failed"] for x, y in zip(b["records"], r["records"]))
        better = sum(x["failed"] and not y["failed"] for x, y in zip(b["records"], r["records"]))
        p, p_better = S.paired_p(worse, better), S.paired_p(better, worse)
        how = f"{worse} seed(s) newly fail, {better} fixed; paired exact p = {p:.2g}"
    else:
        if r["scene"] == "forest":  # correlated frames: as independent trials of size n_eff
            rho = max(b.get("rho", 0.0), r.get("rho", 0.0))
            nb, nr = S.effective_n(b["n"], rho), S.effective_n(r["n"], rho)
            kb, kr = b["k"] * nb / b["n"], r["k"] * nr / r["n"]
            nb_i, nr_i = max(int(round(nb)), 1), max(int(round(nr)), 1)
            kb_i, kr_i = min(int(round(kb)), nb_i), min(int(round(kr)), nr_i)
            extra = f" (frames as {nr_i} independent trials, lag-1 correlation {rho:.2f})"
        else:
            nb_i, nr_i, kb_i, kr_i, extra = b["n"], r["n"], b["k"], r["k"], " (seeds differ)"
        p = S.unpaired_p(kb_i, nb_i, kr_i, nr_i)
        p_better = S.unpaired_p(kr_i, nr_i, kb_i, nb_i)
        how = f"unpaired exact p = {p:.2g}{extra}"
    if p <= alpha:
        return Finding("rate", name, "fail", f"{head}: went up ({how} <= {alpha:.3g})")
    if p_better <= alpha:
        return Finding("rate", name, "pass", f"{head}: went down ({how.split(';')[0]})")
    if b["k"] == r["k"] and b["n"] == r["n"] and not (paired and worse + better):
        return Finding("rate", name, "pass", f"failure rate unchanged: {_rate(r)}")
    return Finding("rate", name, "pass", f"{head}: within noise ({how} > {alpha:.3g})")


def _timing_finding(name: str, b: dict[str, Any], r: dict[str, Any], tol: float,
                    what: str = "timing") -> Finding:
    rb, rr = b["ratio"], r["ratio"]
    change = rr / rb - 1.0 if rb > 0 else math.inf
    unit = b.get("unit", "sample")
    text = (f"CPU per {unit} / reference {rb:.3f} -> {rr:.3f} ({change:+.0%}; "
            f"{1000 * b['cpu_s']:.1f} -> {1000 * r['cpu_s']:.1f} ms)")
    if change > tol:
        return Finding(what, name, "fail", f"{text}: slower than +{tol:.0%}")
    return Finding(what, name, "pass", text)


def _predictor_findings(base: dict[str, Any], run: dict[str, Any], checks: Checks,
                        same_samples: bool) -> list[Finding]:
    pb, pr = base.get("predictor_summary"), run.get("predictor_summary")
    if pr is None and pb is None:
        return []
    if pr is None:
        return [Finding("predictor", "predictor", "warn", f"the baseline scored predictor "
                        f"{base.get('predictor')!r}; pass --predictor to check it")]
    if pb is None:
        return [Finding("predictor", "predictor", "skip", "the baseline has no predictor scores:"
                        " bless with --predictor SPEC to check this predictor")]
    notes = []
    if base.get("predictor") != run.get("predictor"):
        notes.append(f"predictor {base.get('predictor')!r} -> {run.get('predictor')!r}")
    notes.append("samples identical to the baseline's: the change is the predictor's alone"
                 if same_samples else "samples changed since the baseline: the change "
                 "includes the samples' (see the hash findings)")
    out = []
    for metric, tol in (("f1", checks.f1_tol), ("roc_auc", checks.auc_tol)):
        xb, xr = pb[metric], pr[metric]
        label = "F1" if metric == "f1" else "ROC AUC"
        if not (xb == xb and xr == xr):
            out.append(Finding("predictor", f"predictor.{metric}", "skip",
                               f"{label} undefined (one class only)"))
            continue
        text = (f"{label} {xb:.3f} -> {xr:.3f} ({xr - xb:+.3f}; n {pb['n']} -> {pr['n']}, "
                f"failures {pb['n_positive']} -> {pr['n_positive']})")
        status: Status = "fail" if xr < xb - tol else "pass"
        out.append(Finding("predictor", f"predictor.{metric}", status,
                           text + (f": dropped more than {tol}" if status == "fail" else ""),
                           tuple(notes)))
    return out


def compare(run: dict[str, Any], base: dict[str, Any], checks: Checks | None = None,
            warn: frozenset[str] = frozenset(), baseline_name: str = "baseline") -> Report:
    """Every check of ``run`` against ``base``; a check named in ``warn`` never fails."""
    checks = checks or Checks(**run["suite"]["checks"])
    exact = run["env_key"] == base["env_key"]
    timing_ok = run["timing_key"] == base["timing_key"]
    header = [f"f2f regress: suite {run['suite']['name']!r} ({len(run['cases'])} cases) against "
              f"{baseline_name} (blessed {base.get('created_utc', '?')} at "
              f"{str(base.get('git_commit', '?'))[:12]})"]
    if exact:
        header.append("environment: the baseline's GL renderer and package versions: images "
                      "and labels compared by hash")
    else:
        diff = "; ".join(describe_difference(run["env"], base["env"])) or "key differs"
        header.append(f"environment differs from the baseline ({diff}): images compared "
                      f"within {checks.image_tol} levels instead of by hash; label changes are "
                      "warnings and the failure-rate check decides")
    if not timing_ok:
        header.append(f"timing: not compared (baseline on {base['timing_key']!r}, this run on "
                      f"{run['timing_key']!r})")
    if list(run.get("overrides", [])) != list(base.get("overrides", [])):
        header.append(f"overrides: {base.get('overrides')} -> {run.get('overrides')}")
    if run["suite"].get("sha256") != base["suite"].get("sha256"):
        header.append("the suite file changed since the baseline was blessed")
    rep = Report(header)
    common = [n for n in run["cases"] if n in base["cases"]]
    alpha = checks.rate_alpha / max(len(common), 1)
    same_samples = True
    for name, r in run["cases"].items():
        b = base["cases"].get(name)
        if b is None:
            rep.findings.append(Finding("coverage", name, "fail", "not in the baseline: bless "
                                        "a new baseline to cover it"))
            same_samples = False
            continue
        if b["scene"] != r["scene"] or b["seeds"] != r["seeds"] or len(b["records"]) != len(
                r["records"]):
            rep.findings.append(Finding("hash", name, "skip", "seeds or scene differ from the "
                                        "baseline's: not comparable seed by seed"))
            same_samples = False
        else:
            hf = _hash_finding(name, b, r, exact)
            same_samples &= exact and hf.status == "pass"
            rep.findings.append(hf)
            if not exact:
                rep.findings.append(_images_finding(name, b, r, base.get("thumbs", {}),
                                                    run.get("thumbs", {}), checks.image_tol))
        rep.findings.append(_rate_finding(name, b, r, alpha))
        if timing_ok:
            rep.findings.append(_timing_finding(name, b["timing"], r["timing"],
                                                checks.timing_tol))
            if "predictor" in b and "predictor" in r:
                pt = {**r["predictor"], "unit": "scored sample"}
                bt = {**b["predictor"], "unit": "scored sample"}
                rep.findings.append(_timing_finding(f"{name}.predictor", bt, pt,
                                                    checks.timing_tol))
    for name in base["cases"]:
        if name not in run["cases"]:
            rep.findings.append(Finding("coverage", name, "warn", "in the baseline but not in "
                                        "this run's suite"))
    rep.findings += _predictor_findings(base, run, checks, same_samples)
    if warn:
        rep.findings = [
            Finding(f.check, f.case, "warn", f"{f.summary} [--warn {f.check}: not failing]",
                    f.details) if f.status == "fail" and f.check in warn else f
            for f in rep.findings
        ]
    return rep
