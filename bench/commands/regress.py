"""``f2f regress``: a CI regression suite of small fixed-seed scenes.

Examples::

    f2f regress run                                         # the default suite, no comparison
    f2f regress run --baseline baseline.json --junit report.xml
    f2f regress run --suite my_suite.toml --baseline b.json --predictor my_pkg.pred:predict
    f2f regress run --baseline b.json --set panda.perception.s_min=150 --warn hash
    f2f regress bless --out baseline.json                   # run, then write the new baseline
    f2f regress bless --out baseline.json --from results.json
    f2f regress false-alarms                                # each check's false-alarm rate

``run`` exits 0 when every check passes, 1 when a check failed (the diff says which and why),
2 on bad input. ``--warn CHECK`` reports a check's failures without failing (e.g. ``--warn
hash`` when a change is meant to change behaviour and only a worse failure rate, a worse
predictor or a slowdown should fail). Checks: hash, images, rate, predictor, timing,
coverage. Suites: ``bench/regress/suites/*.toml`` or any file of that format; see
docs/regress.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", default="default", help="a shipped suite name or a suite file "
                   "(TOML/JSON); default: %(default)s")
    p.add_argument("--predictor", default=None, metavar="SPEC",
                   help="module:callable (batch of samples -> failure probabilities) or an f2f "
                        "checkpoint folder; scores the Panda cases")
    p.add_argument("--set", action="append", default=[], metavar="SCENE.KEY=VALUE",
                   help="config override of every case of a scene, e.g. "
                        "panda.perception.s_min=150 or forest.flight.speed=2 (repeatable)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="<action>", required=True)
    run = sub.add_parser("run", help="run a suite; with --baseline, compare and fail on a "
                         "regression", description=__doc__,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(run)
    run.add_argument("--baseline", default=None, help="a blessed results file to compare with")
    run.add_argument("--out", default=None, help="write the results JSON here")
    run.add_argument("--junit", default=None, help="write a JUnit XML report here")
    run.add_argument("--warn", action="append", default=[], metavar="CHECK",
                     help="report this check's failures without failing (repeatable)")
    run.add_argument("--all", action="store_true", help="also list the passing checks")
    bless = sub.add_parser("bless", help="write a new baseline (and show what changed)",
                           description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(bless)
    bless.add_argument("--out", required=True, help="the baseline file to write")
    bless.add_argument("--from", dest="source", default=None,
                       help="bless this results JSON instead of running the suite")
    fa = sub.add_parser("false-alarms", help="each check's false-alarm rate at the suite's "
                        "sizes")
    fa.add_argument("--suite", default="default")


def _run_doc(args: argparse.Namespace) -> dict[str, Any]:
    from bench.regress.run import run_suite
    from bench.regress.suite import load

    return run_suite(load(args.suite), tuple(args.set), args.predictor, args.workers,
                     progress=not args.no_progress and sys.stderr.isatty())


def main(args: argparse.Namespace) -> int:
    from bench.regress.compare import CHECKS, compare
    from bench.regress.junit import write_junit
    from bench.regress.run import false_alarm_table, read_json, summary_text, write_json
    from bench.regress.suite import load
    from f2f.errors import InvalidNameError, InvalidParameterError
    from f2f.paths import output_file

    if args.action == "false-alarms":
        print("\n".join(false_alarm_table(load(args.suite))))
        return 0
    if args.workers < 1:
        raise InvalidParameterError(f"--workers must be at least 1, got {args.workers}")
    if args.action == "run":
        bad = sorted(set(args.warn) - set(CHECKS))
        if bad:
            raise InvalidNameError(f"--warn {bad}: unknown check; valid: {list(CHECKS)}")
        if args.out:
            output_file(args.out, "--out", (".json",))
        if args.junit:
            output_file(args.junit, "--junit", (".xml",))
        base = read_json(args.baseline) if args.baseline else None  # fail before running
        doc = _run_doc(args)
        print(summary_text(doc))
        if args.out:
            write_json(doc, args.out)
        report = None
        if base is not None:
            report = compare(doc, base, warn=frozenset(args.warn), baseline_name=args.baseline)
            print(report.text(verbose=args.all))
        if args.junit:
            write_junit(args.junit, doc, report)
        return 0 if report is None else report.exit_code
    # bless
    output_file(args.out, "--out", (".json",))
    doc = read_json(args.source, "results") if args.source else _run_doc(args)
    if not args.source:
        print(summary_text(doc))
    out = Path(args.out)
    if out.exists():
        old = read_json(out)
        report = compare(doc, old, baseline_name=str(out))
        changes = [f for f in report.findings if f.status != "pass"]
        print(f"changes since the old baseline ({len(changes)} of {len(report.findings)} checks "
              "differ):")
        print("\n".join(report.text(verbose=False).splitlines()[1:-1]) or "  none")
        doc["blessed_over"] = {"created_utc": old.get("created_utc"),
                               "git_commit": old.get("git_commit"),
                               "changes": [f"{f.status} {f.check} {f.case}: {f.summary}"
                                           for f in changes]}
    write_json(doc, out)
    print(f"blessed {out} (git {doc['git_commit'][:12]}, renderer "
          f"{doc['env']['gl'].get('renderer')!r})")
    return 0
