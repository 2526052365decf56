"""``f2f regress``: CI regression on small fixed-seed scenes (docs/regress.md).

    from bench.regress import load_suite, run_suite, compare
    results = run_suite(load_suite("default"))
    report = compare(results, baseline)          # baseline: a blessed results document
    print(report.text()); sys.exit(report.exit_code)
"""

from bench.regress.compare import CHECKS, Finding, Report, compare
from bench.regress.run import read_json, run_suite, write_json
from bench.regress.suite import Case, Checks, Suite
from bench.regress.suite import load as load_suite

__all__ = [
    "CHECKS",
    "Case",
    "Checks",
    "Finding",
    "Report",
    "Suite",
    "compare",
    "load_suite",
    "read_json",
    "run_suite",
    "write_json",
]
