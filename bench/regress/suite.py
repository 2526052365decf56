"""Regression suites as data: a TOML (or JSON) file of cases and check tolerances.

A suite names small fixed-seed cases of the two scenes and the tolerances of the checks::

    name = "mine"
    [checks]                        # every key optional (defaults: :class:`Checks`)
    rate_alpha = 0.01
    [defaults.panda]                # applied to every panda case (a case's own keys win)
    n = 40
    [[case]]
    name = "blur_k65"
    scene = "panda"
    fault = "blur"                  # any name of faults.names(), plugins included
    params = { k = 65 }             # or severity = 3 (faults.params_for)
    [[case]]
    name = "forest"
    scene = "forest"
    seeds = [0, 1]
    frames = 48

``f2f regress run --suite NAME`` finds ``NAME`` among the suites shipped in
``bench/regress/suites/`` or reads ``NAME`` as a path. Config overrides: a case's
``overrides`` list (dotted, as ``--set``), after its ``profile`` (Panda) or ``condition``
(forest); the command line's ``--set panda.perception.s_min=150`` / ``--set forest.X=...``
come last.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from f2f.errors import InvalidNameError, InvalidParameterError
from sim.panda.config import DEFAULT_PROFILE

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    try:
        import tomli as tomllib
    except ImportError:
        tomllib = None

SUITES_DIR = Path(__file__).resolve().parent / "suites"
DEFAULT_SUITE = "default"
Scene = Literal["panda", "forest"]
SCENES: tuple[Scene, ...] = ("panda", "forest")
NO_FAULT = "none"


@dataclass(frozen=True)
class Checks:
    """Tolerances of the four checks (docs/regress.md states each one's false-alarm rate)."""

    # Failure rate: family-wise one-sided level over the suite's rate-checked cases
    # (Bonferroni: each case is tested at rate_alpha / number of cases).
    rate_alpha: float = 0.01
    confidence: float = 0.95  # level of the Wilson intervals reported beside each rate
    # Predictor: largest allowed drop of F1 (at probability 0.5) and of ROC AUC, absolute.
    f1_tol: float = 0.05
    auc_tol: float = 0.05
    # Timing: largest allowed relative increase of a case's CPU time / reference CPU time.
    timing_tol: float = 0.5
    # Images, when the renderer or package versions differ from the baseline's: largest
    # allowed mean absolute difference of a thumbnail, in 8-bit levels.
    image_tol: float = 6.0

    def __post_init__(self) -> None:
        for name in ("rate_alpha", "confidence"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise InvalidParameterError(f"checks.{name}={v} must be in (0, 1)")
        for name in ("f1_tol", "auc_tol", "timing_tol", "image_tol"):
            if getattr(self, name) < 0:
                raise InvalidParameterError(f"checks.{name} must be >= 0")


@dataclass(frozen=True)
class Case:
    """One case: a scene, a fault, seeds and config overrides."""

    name: str
    scene: Scene
    seeds: tuple[int, ...]
    fault: str = NO_FAULT  # Panda: a faults/ name applied to the wrist image ("none")
    params: tuple[tuple[str, Any], ...] = ()  # the fault's parameters (sorted items)
    severity: int | None = None  # Panda: faults.params_for(fault, severity, **params)
    profile: str = DEFAULT_PROFILE  # Panda scene profile (sim.panda.config.PROFILES)
    condition: str = "good"  # forest condition (sim.forest.config.condition)
    overrides: tuple[str, ...] = ()  # dotted config overrides of this case's scene
    frames: int = 48  # forest: frames flown per seed
    skip: int = 16  # forest: first frames not counted in the failure rate (start-up)
    predictor: bool = True  # Panda: score this case's samples with the run's predictor

    def fault_params(self) -> dict[str, Any]:
        """The fault's full, validated parameters (faults.params_for with a severity)."""
        if self.fault == NO_FAULT:
            return {}
        import faults

        if self.severity is not None:
            return dict(faults.params_for(self.fault, self.severity, **dict(self.params)))
        return dict(faults.spec(self.fault).validate(dict(self.params)))

    def with_overrides(self, extra: tuple[str, ...]) -> Case:
        return dataclasses.replace(self, overrides=self.overrides + tuple(extra))


@dataclass(frozen=True)
class Suite:
    name: str
    description: str
    cases: tuple[Case, ...]
    checks: Checks = field(default_factory=Checks)
    source: str = ""  # where it was read from
    sha256: str = ""  # of the file's bytes

    def case(self, name: str) -> Case:
        for c in self.cases:
            if c.name == name:
                return c
        raise InvalidNameError(f"suite {self.name!r} has no case {name!r}; "
                               f"cases: {[c.name for c in self.cases]}")


def available() -> list[str]:
    """Names of the suites shipped with f2f."""
    return sorted(p.stem for p in SUITES_DIR.glob("*.toml"))


_CASE_KEYS = {f.name for f in dataclasses.fields(Case)} | {"n", "seed"}


def _seeds(raw: dict[str, Any], where: str) -> tuple[int, ...]:
    if "seeds" in raw:
        seeds = raw["seeds"]
        if not isinstance(seeds, list) or not seeds or not all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            raise InvalidParameterError(f"{where}: seeds must be a non-empty list of "
                                        f"non-negative integers, got {seeds!r}")
        if len(set(seeds)) != len(seeds):
            raise InvalidParameterError(f"{where}: seeds repeat: {seeds!r}")
        return tuple(int(s) for s in seeds)
    n, start = raw.get("n"), raw.get("seed", 0)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InvalidParameterError(f"{where}: give seeds = [...] or n = <count> (>= 1) "
                                    f"and seed = <first seed>; got n={n!r}")
    if not isinstance(start, int) or start < 0:
        raise InvalidParameterError(f"{where}: seed must be a non-negative integer")
    return tuple(range(start, start + n))


def _case(raw: dict[str, Any], defaults: dict[str, dict[str, Any]], i: int) -> Case:
    if not isinstance(raw, dict):
        raise InvalidParameterError(f"case #{i + 1} must be a table, got {raw!r}")
    where = f"case {raw.get('name', f'#{i + 1}')!r}"
    scene = raw.get("scene")
    if scene not in SCENES:
        raise InvalidNameError(f"{where}: scene must be one of {list(SCENES)}, got {scene!r}")
    merged = {**defaults.get(scene, {}), **raw}
    if "seeds" in raw:
        merged.pop("n", None)
        merged.pop("seed", None)
    elif "n" in raw or "seed" in raw:
        merged.pop("seeds", None)
    unknown = sorted(set(merged) - _CASE_KEYS)
    if unknown:
        raise InvalidParameterError(f"{where}: unknown key(s) {unknown}; valid: "
                                    f"{sorted(_CASE_KEYS)}")
    name = merged.get("name")
    if not isinstance(name, str) or not name or any(c in name for c in " /\\\t\n"):
        raise InvalidParameterError(f"{where}: name must be a non-empty string without spaces "
                                    "or slashes")
    params = merged.get("params", {})
    if not isinstance(params, dict):
        raise InvalidParameterError(f"{where}: params must be a table, got {params!r}")
    overrides = merged.get("overrides", [])
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise InvalidParameterError(f"{where}: overrides must be a list of 'a.b=value' strings")
    kw: dict[str, Any] = {k: merged[k] for k in ("fault", "severity", "profile", "condition",
                                                 "frames", "skip", "predictor") if k in merged}
    case = Case(name=name, scene=scene, seeds=_seeds(merged, where),
                params=tuple(sorted(params.items())), overrides=tuple(overrides), **kw)
    if case.scene == "forest" and (case.fault != NO_FAULT or case.severity is not None):
        raise InvalidParameterError(f"{where}: a forest case takes its camera fault as "
                                    "condition = 'fault:<name>@<severity>', not fault=")
    if case.scene == "forest" and not 0 <= case.skip < case.frames:
        raise InvalidParameterError(f"{where}: need 0 <= skip < frames, got skip={case.skip} "
                                    f"frames={case.frames}")
    case.fault_params()  # a bad fault name or parameter fails now, not mid-run
    return case


def parse(data: dict[str, Any], source: str = "", sha256: str = "") -> Suite:
    """A :class:`Suite` from the parsed TOML/JSON document (errors name the bad key)."""
    known = {"name", "description", "checks", "defaults", "case"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InvalidParameterError(f"suite {source!r}: unknown key(s) {unknown}; valid: "
                                    f"{sorted(known)}")
    raw_cases = data.get("case", [])
    if not isinstance(raw_cases, list) or not raw_cases:
        raise InvalidParameterError(f"suite {source!r} has no [[case]] tables")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict) or set(defaults) - set(SCENES):
        raise InvalidParameterError(f"suite {source!r}: [defaults] may only hold "
                                    f"{list(SCENES)} tables")
    try:
        checks = Checks(**data.get("checks", {}))
    except TypeError as e:
        raise InvalidParameterError(f"suite {source!r}: [checks]: {e}; valid keys: "
                                    f"{[f.name for f in dataclasses.fields(Checks)]}") from None
    cases = tuple(_case(c, defaults, i) for i, c in enumerate(raw_cases))
    seen: set[str] = set()
    for c in cases:
        if c.name in seen:
            raise InvalidParameterError(f"suite {source!r}: case name {c.name!r} repeats")
        seen.add(c.name)
    return Suite(name=str(data.get("name", Path(source).stem or "suite")),
                 description=str(data.get("description", "")), cases=cases, checks=checks,
                 source=source, sha256=sha256)


def load(name_or_path: str = DEFAULT_SUITE) -> Suite:
    """The shipped suite ``name`` or the suite file at a path (``.toml`` or ``.json``)."""
    path, source = Path(name_or_path), str(name_or_path)
    if not path.is_file():
        shipped = SUITES_DIR / f"{name_or_path}.toml"
        if not shipped.is_file():
            raise InvalidNameError(f"no suite {name_or_path!r}: not a file, and not one of the "
                                   f"shipped suites {available()}")
        path, source = shipped, f"shipped:{name_or_path}"
    raw = path.read_bytes()
    sha = hashlib.sha256(raw).hexdigest()
    try:
        if path.suffix == ".json":
            data = json.loads(raw)
        else:
            if tomllib is None:  # pragma: no cover
                raise InvalidParameterError(f"reading {str(path)!r} needs Python >= 3.11 or "
                                            "`pip install tomli`; or write the suite as JSON")
            data = tomllib.loads(raw.decode())
    except (ValueError, UnicodeDecodeError) as e:
        raise InvalidParameterError(f"suite {str(path)!r} does not parse ({e}); fix the file "
                                    "(TOML, or JSON with a .json suffix)") from None
    if not isinstance(data, dict):
        raise InvalidParameterError(f"suite {str(path)!r} must be a table at the top level")
    return parse(data, source, sha)


def split_overrides(items: list[str] | tuple[str, ...]) -> dict[Scene, tuple[str, ...]]:
    """``--set panda.a.b=v`` / ``--set forest.a.b=v`` -> per-scene dotted overrides."""
    out: dict[Scene, list[str]] = {s: [] for s in SCENES}
    for item in items:
        head, dot, rest = item.partition(".")
        if head not in SCENES or not dot or "=" not in rest:
            raise InvalidParameterError(
                f"--set {item!r}: prefix the scene, e.g. --set panda.perception.s_min=150 or "
                "--set forest.flight.speed=2.0")
        out[head].append(rest)  # type: ignore[index]
    return {s: tuple(v) for s, v in out.items()}
