"""The report as a JUnit XML file, for CI test viewers (GitHub, GitLab, Jenkins).

One ``<testsuite>`` per run; one ``<testcase>`` per check and case, ``classname`` the case and
``name`` the check. A failed check carries ``<failure message=... type=check>`` with the diff
lines; a skipped one ``<skipped message=...>``; a warning passes and its text is in
``<system-out>``. The elements and attributes are those of the common JUnit schema
(testsuites > testsuite > testcase > failure | skipped | system-out).
"""

from __future__ import annotations

import os
import socket
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from bench.regress.compare import Finding, Report


def _case(parent: ET.Element, classname: str, name: str, f: Finding | None,
          time_s: float = 0.0) -> None:
    tc = ET.SubElement(parent, "testcase", classname=classname, name=name,
                       time=f"{time_s:.3f}")
    if f is None:
        return
    text = "\n".join((f.summary, *f.details))
    if f.status == "fail":
        el = ET.SubElement(tc, "failure", message=f.summary, type=f.check)
        el.text = text
    elif f.status == "skip":
        ET.SubElement(tc, "skipped", message=f.summary)
    else:
        ET.SubElement(tc, "system-out").text = f"{f.status.upper()}: {text}"


def write_junit(path: str | os.PathLike[str], run: dict[str, Any], report: Report | None
                ) -> Path:
    """Write the JUnit file of ``run`` (and of its comparison ``report``, when there is one).

    Without a baseline every case is one passing testcase (it ran)."""
    name = f"f2f regress {run['suite']['name']}"
    root = ET.Element("testsuites", name=name)
    suite = ET.SubElement(root, "testsuite", name=name, timestamp=run["created_utc"],
                          hostname=socket.gethostname(), time=f"{run['wall_s']:.3f}")
    props = ET.SubElement(suite, "properties")
    for k, v in (("git_commit", run["git_commit"]), ("env_key", run["env_key"]),
                 ("gl_renderer", run["env"]["gl"].get("renderer", "")),
                 ("predictor", run.get("predictor") or ""), ("overrides",
                                                            " ".join(run["overrides"]))):
        ET.SubElement(props, "property", name=k, value=str(v))
    n_fail = n_skip = n = 0
    if report is None:
        for case, c in run["cases"].items():
            t = c["timing"]["cpu_s"] * len(c["records"])
            _case(suite, f"regress.{case}", "run", None, t)
            n += 1
    else:
        for f in report.findings:
            _case(suite, f"regress.{f.case}", f.check, f)
            n += 1
            n_fail += f.status == "fail"
            n_skip += f.status == "skip"
        ET.SubElement(suite, "system-out").text = report.text(verbose=True)
    for el in (root, suite):
        el.set("tests", str(n))
        el.set("failures", str(n_fail))
        el.set("errors", "0")
    suite.set("skipped", str(n_skip))
    root.set("time", suite.get("time", "0"))
    ET.indent(root)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(p, encoding="utf-8", xml_declaration=True)
    return p
