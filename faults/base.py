"""The fault interface: a registry of pure, seeded image faults with validated parameters.

A fault is a pure function ``fn(image, params, rng) -> new image``:

- ``image``: ``np.ndarray`` uint8, ``(H, W, 3)`` RGB or ``(H, W)`` gray; never modified.
- ``params``: a dict of JSON-serializable values (int, float, str, bool or None), already
  validated against the fault's :class:`Param` list and completed with defaults.
- ``rng``: a ``np.random.Generator``; every random draw comes from it (no global RNG), so a
  frame is regenerated bit-exactly from its seed.

Each fault is described by a :class:`FaultSpec` (parameters with type, valid range, default
and a one-line distribution comment; a severity 1-5 mapping) and registered by name.

Other packages add faults without editing f2f through the ``f2f.faults`` entry-point group
(see :func:`load_plugins`); they are discovered lazily, on the first :func:`names` call or
the first lookup of a name that is not built in.
"""

from __future__ import annotations

import logging
import math
import threading
import types
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from faults.errors import FaultPluginError, InvalidNameError, InvalidParameterError

log = logging.getLogger(__name__)

FaultFn = Callable[[np.ndarray, Mapping[str, Any], np.random.Generator], np.ndarray]
ImageTransform = Callable[[np.ndarray, np.random.Generator], np.ndarray]
ParamKind = Literal["int", "float", "str", "bool"]
Family = Literal["paper", "noise", "blur", "photometric", "weather", "digital", "sensor",
                 "temporal"]

SEVERITIES: tuple[int, ...] = (1, 2, 3, 4, 5)
FAMILIES: tuple[Family, ...] = ("paper", "noise", "blur", "photometric", "weather", "digital",
                                "sensor", "temporal")  # the order of names()


@dataclass(frozen=True)
class Param:
    """One parameter of a fault: type, inclusive valid range or choices, default."""

    name: str
    kind: ParamKind
    default: Any
    doc: str  # one line: meaning, unit and the distribution a sampler should use
    low: float | None = None  # inclusive lower bound (int/float)
    high: float | None = None  # inclusive upper bound (int/float)
    choices: tuple[str, ...] | None = None  # valid values (str)
    nullable: bool = False  # None is a valid value (e.g. "draw it from rng")
    # Recommended sampling distribution (what sample_params draws when not told otherwise):
    # (lo, hi) uniform (ints: U{lo..hi}; log=True: log-uniform), a tuple of str choices, a
    # mapping from the fault's variant parameter value (gaussian_noise's mode) to one of those,
    # or None: keep the default.
    sample: Any = None
    log: bool = False
    pixels: bool = False  # a size in pixels of the frame: scales with the frame's width

    def sample_range(self, variant: str | None = None) -> Any:
        if isinstance(self.sample, Mapping):
            return self.sample.get(variant) if variant is not None else None
        return self.sample

    def dist(self, variant: str | None = None) -> str:
        """The sampling distribution in words: 'U(50, 70)', 'LogU(0.001, 0.1)', 'fixed'."""
        if isinstance(self.sample, Mapping) and variant is None:
            return "; ".join(f"{k}: {self.dist(k)}" for k in self.sample)
        r = self.sample_range(variant)
        if r is None:
            return "fixed (default)"
        if self.kind == "str":
            return "one of " + ", ".join(repr(c) for c in r)
        lo, hi = r
        if self.kind == "int":
            return f"U{{{lo}..{hi}}}"
        return f"{'LogU' if self.log else 'U'}({lo}, {hi})"

    def draw(self, rng: np.random.Generator, variant: str | None = None) -> Any:
        """One draw from the recommended distribution (the default when there is none)."""
        r = self.sample_range(variant)
        if r is None:
            return self.default
        if self.kind == "str":
            return r[int(rng.integers(len(r)))]
        lo, hi = r
        if self.kind == "int":
            return int(rng.integers(lo, hi + 1))
        if self.log:
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return float(rng.uniform(lo, hi))

    def valid_range(self) -> str:
        """Human-readable valid range, used in error messages and docs."""
        if self.kind == "str":
            text = " | ".join(repr(c) for c in (self.choices or ()))
        elif self.kind == "bool":
            text = "True | False"
        else:
            text = f"[{self.low}, {self.high}] ({self.kind})"
        return text + (" or None" if self.nullable else "")

    def validate(self, fault: str, value: Any) -> Any:
        """Return ``value`` as a plain JSON-serializable Python value, or raise."""
        where = f"{fault}.{self.name}={value!r}"
        if value is None:
            if self.nullable:
                return None
            raise InvalidParameterError(
                f"{where}: None is not allowed; valid: {self.valid_range()}"
            )
        if self.kind == "bool":
            if isinstance(value, (bool, np.bool_)):
                return bool(value)
            raise InvalidParameterError(f"{where}: expected a bool; valid: {self.valid_range()}")
        if self.kind == "str":
            if isinstance(value, str) and (self.choices is None or value in self.choices):
                return value
            raise InvalidParameterError(f"{where} is not valid; valid: {self.valid_range()}")
        # numeric
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
            raise InvalidParameterError(f"{where}: expected a number; valid: {self.valid_range()}")
        x: int | float
        if self.kind == "int":
            if float(value) != math.floor(float(value)):
                raise InvalidParameterError(
                    f"{where}: expected an integer; valid: {self.valid_range()}"
                )
            x = int(value)
        else:
            x = float(value)
            if not math.isfinite(x):
                raise InvalidParameterError(f"{where}: not finite; valid: {self.valid_range()}")
        if (self.low is not None and x < self.low) or (self.high is not None and x > self.high):
            raise InvalidParameterError(f"{where} is out of range; valid: {self.valid_range()}")
        return x


@dataclass(frozen=True)
class FaultSpec:
    """Description of one registered fault."""

    name: str
    family: Family
    fn: FaultFn
    summary: str  # one line: what the fault does to pixels
    params: tuple[Param, ...]
    # Severity 1..5 -> parameter overrides (5 entries). Where the severity scale depends on a
    # discrete parameter (gaussian_noise's mode), ``severity_by`` maps that parameter's value
    # to its own 5-entry table and ``severity`` is the table of the parameter's default.
    severity: tuple[Mapping[str, Any], ...]
    severity_by: tuple[str, Mapping[str, tuple[Mapping[str, Any], ...]]] | None = None
    # ImageNet-C's corruption of the same name at severity 1..5 on 224x224 images, as this
    # fault's parameters (its published constants, sizes in pixels of the 224-pixel image);
    # None: not an ImageNet-C corruption. ``severity`` is the table for 480x640 frames.
    imagenet224: tuple[Mapping[str, Any], ...] | None = None
    random: bool = True  # draws from rng (needs one)
    color_only: bool = False  # needs (H, W, 3)
    stateful: bool = False  # its stream behaviour needs FaultSchedule (frozen_frame)
    identity_on_single_frame: bool = False  # does nothing to one isolated frame
    cost_note: str = ""  # why it is heavier than 5 ms per 480x640 frame, if it is
    check: Callable[[dict[str, Any]], None] | None = field(default=None, repr=False)

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise InvalidParameterError(
            f"{self.name} has no parameter {name!r}; valid: {[p.name for p in self.params]}"
        )

    def defaults(self) -> dict[str, Any]:
        return {p.name: p.default for p in self.params}

    def validate(self, params: Mapping[str, Any]) -> dict[str, Any]:
        """Complete ``params`` with defaults and check every value; raise InvalidParameterError."""
        known = {p.name for p in self.params}
        unknown = sorted(set(params) - known)
        if unknown:
            raise InvalidParameterError(
                f"{self.name} has no parameter(s) {unknown}; valid: {sorted(known)}"
            )
        out = {p.name: p.validate(self.name, params.get(p.name, p.default)) for p in self.params}
        if self.check is not None:
            self.check(out)
        return out

    def severity_table(self, variant: str | None = None) -> tuple[Mapping[str, Any], ...]:
        if self.severity_by is None or variant is None:
            return self.severity
        key, tables = self.severity_by
        if variant not in tables:
            raise InvalidParameterError(
                f"{self.name}.{key}={variant!r} has no severity table; valid: {sorted(tables)}"
            )
        return tables[variant]


_REGISTRY: dict[str, FaultSpec] = {}
ENTRY_POINT_GROUP = "f2f.faults"  # entry-point group other distributions register faults in
_plugins_state = {"loaded": False}
_plugins_lock = threading.RLock()  # reentrant: a plugin module may call names() on import


def register(spec: FaultSpec) -> FaultSpec:
    """Add ``spec`` to the registry (called once per fault at import of its family module)."""
    if not isinstance(spec, FaultSpec):
        raise InvalidParameterError(f"register() takes a faults.FaultSpec, got {type(spec)}")
    if spec.name in _REGISTRY:
        raise InvalidNameError(f"fault {spec.name!r} is registered twice")
    if spec.family not in FAMILIES:
        raise InvalidParameterError(
            f"fault {spec.name!r} has family {spec.family!r}; valid: {list(FAMILIES)}"
        )
    if len(spec.severity) != len(SEVERITIES):
        raise InvalidParameterError(f"{spec.name}: severity table needs {len(SEVERITIES)} entries")
    if spec.imagenet224 is not None and len(spec.imagenet224) != len(SEVERITIES):
        raise InvalidParameterError(f"{spec.name}: imagenet224 table needs {len(SEVERITIES)} "
                                    "entries")
    tables = [spec.severity, *(spec.severity_by[1].values() if spec.severity_by else []),
              *([spec.imagenet224] if spec.imagenet224 is not None else [])]
    for table in tables:
        for entry in table:
            spec.validate(entry)  # a severity must be valid parameters
    _REGISTRY[spec.name] = spec
    return spec


def _plugin_specs(obj: Any, where: str) -> list[FaultSpec]:
    """The FaultSpecs an entry point's object stands for (see :func:`load_plugins`)."""
    if isinstance(obj, FaultSpec):
        return [obj]
    if isinstance(obj, types.ModuleType):  # a module: importing it registered its faults
        return []
    if callable(obj):
        obj = obj()
        if isinstance(obj, FaultSpec):
            return [obj]
    if isinstance(obj, Iterable) and not isinstance(obj, (str, bytes, Mapping)):
        items = list(obj)
        if all(isinstance(x, FaultSpec) for x in items):
            return items
    raise FaultPluginError(
        f"{where} is a {type(obj).__name__}; it must be a faults.FaultSpec, a module that "
        "calls faults.base.register on import, or a callable returning FaultSpec(s)"
    )


def load_plugins() -> list[str]:
    """Register the faults other distributions declare in the ``f2f.faults`` entry points.

    A distribution declares, in its ``pyproject.toml``::

        [project.entry-points."f2f.faults"]
        my_smear = "my_pkg.faults:SMEAR"       # a faults.FaultSpec (or a callable returning
                                               # FaultSpec(s), or a module that registers)

    Runs once per process (later calls return ``[]``), from :func:`names` and from
    :func:`spec` on a name that is not built in, so importing ``faults`` stays cheap. Imports
    only :mod:`importlib.metadata` and the plugins themselves. Returns the names added.

    Raises:
        FaultPluginError: a plugin does not import, or is not a FaultSpec (the message names
            the entry point, its distribution and the fix).
    """
    with _plugins_lock:
        if _plugins_state["loaded"]:
            return []
        _plugins_state["loaded"] = True  # before loading: a plugin may call names() on import
        from importlib import metadata

        added: list[str] = []
        for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            dist = getattr(ep, "dist", None)
            src = f"{dist.name} {dist.version}" if dist is not None else "unknown distribution"
            where = f"fault plugin {ep.name!r} ({ep.value!r} from {src})"
            before = set(_REGISTRY)
            try:
                obj = ep.load()
            except Exception as e:  # any import-time error of foreign code
                raise FaultPluginError(
                    f"{where} failed to import ({type(e).__name__}: {e}); fix or uninstall "
                    f"{src.split()[0]!r}"
                ) from e
            for fs in _plugin_specs(obj, where):
                if _REGISTRY.get(fs.name) is not fs:
                    if fs.name in _REGISTRY:
                        raise FaultPluginError(
                            f"{where} registers {fs.name!r}, a name already taken; rename it"
                        )
                    register(fs)
            new = sorted(set(_REGISTRY) - before)
            log.debug("%s registered %s", where, new)
            added += new
        return added


def names() -> list[str]:
    """Names of every registered fault: the paper's first, then by family (FAMILIES).

    Includes the faults of installed plugins (``f2f.faults`` entry points, :func:`load_plugins`).
    """
    load_plugins()
    order = {n: i for i, n in enumerate(_REGISTRY)}
    return sorted(_REGISTRY, key=lambda n: (FAMILIES.index(_REGISTRY[n].family), order[n]))


def spec(name: str) -> FaultSpec:
    """The :class:`FaultSpec` of fault ``name``; InvalidNameError lists the valid names."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        pass
    if isinstance(name, str) and load_plugins():
        return spec(name)
    raise InvalidNameError(f"unknown fault {name!r}; valid: {names()}") from None


def check_image(image: Any, fault: FaultSpec | None = None) -> np.ndarray:
    """Return ``image`` as a C-contiguous uint8 (H, W) or (H, W, 3) array, or raise."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        kind = type(image).__name__ if not isinstance(image, np.ndarray) else image.dtype
        raise InvalidParameterError(f"image must be a uint8 numpy array, got {kind}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise InvalidParameterError(f"image must be (H, W) or (H, W, 3), got shape {image.shape}")
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise InvalidParameterError(f"image is empty: shape {image.shape}")
    if fault is not None and fault.color_only and image.ndim != 3:
        raise InvalidParameterError(f"{fault.name} needs an (H, W, 3) RGB image, got {image.shape}")
    return np.ascontiguousarray(image)


def _run(s: FaultSpec, image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator | None
         ) -> np.ndarray:
    img = check_image(image, s)
    if rng is None:
        if s.random:
            raise InvalidParameterError(
                f"{s.name} is random: pass rng=np.random.default_rng(seed)"
            )
        rng = np.random.default_rng(0)  # never drawn from: the fault is deterministic
    elif not isinstance(rng, np.random.Generator):
        raise InvalidParameterError(
            f"rng must be a np.random.Generator (np.random.default_rng(seed)), got {type(rng)}"
        )
    out = s.fn(img, p, rng)
    if out is img or out is image or np.shares_memory(out, image):
        out = out.copy()
    return out


def apply(image: np.ndarray, name: str, rng: np.random.Generator | None = None,
          **params: Any) -> np.ndarray:
    """Apply fault ``name`` with ``params`` to ``image`` and return a new image (same shape).

    ``rng`` is required for random faults (``spec(name).random``).
    """
    s = spec(name)
    return _run(s, image, s.validate(params), rng)


Scale = Literal["frame", "imagenet224"]
SCALES: tuple[Scale, ...] = ("frame", "imagenet224")


def imagenet_names() -> list[str]:
    """Registered faults that are ImageNet-C corruptions (they have an ``imagenet224`` table)."""
    return [n for n in names() if _REGISTRY[n].imagenet224 is not None]


def params_for(name: str, severity: int | float, *, scale: Scale = "frame", **fixed: Any
               ) -> dict[str, Any]:
    """The full, validated parameters of fault ``name`` at severity 1-5.

    ``scale="frame"`` (default): this project's table for 480x640 frames (ImageNet-C's sizes
    x 480/224). ``scale="imagenet224"``: ImageNet-C's own constants for 224x224 images (only
    for ImageNet-C's corruptions, :func:`imagenet_names`).
    ``fixed`` overrides parameters; for faults whose severity scale depends on a discrete
    parameter (``gaussian_noise``'s ``mode``) it also selects that table:
    ``params_for("gaussian_noise", 3, mode="uint8_wrap")``.
    """
    s = spec(name)
    ok = (isinstance(severity, (int, float, np.integer, np.floating))
          and not isinstance(severity, (bool, np.bool_)) and severity in SEVERITIES)
    if not ok:
        raise InvalidParameterError(
            f"severity={severity!r} is not valid; valid: one of {SEVERITIES} (integers)"
        )
    severity = int(severity)  # 3.0 -> 3
    if scale == "imagenet224":
        if s.imagenet224 is None:
            raise InvalidNameError(
                f"{name!r} is not an ImageNet-C corruption, so it has no scale='imagenet224' "
                f"table; valid: {imagenet_names()} (or scale='frame')"
            )
        table = s.imagenet224
    elif scale == "frame":
        variant = fixed.get(s.severity_by[0]) if s.severity_by else None
        table = s.severity_table(variant)
    else:
        raise InvalidParameterError(f"scale={scale!r} is not valid; valid: {list(SCALES)}")
    entry = dict(table[severity - 1])
    entry.update(fixed)
    return s.validate(entry)


Range = tuple[float, float] | Sequence[Any]


def sample_params(name: str, rng: np.random.Generator, **ranges: Any) -> dict[str, Any]:
    """Draw parameters of fault ``name``; keywords give a range or a fixed value.

    ``(lo, hi)`` tuples draw uniformly: ints from ``{lo..hi}`` inclusive, floats from
    ``U(lo, hi)``; a list draws one of its items; any other value is used as is. Parameters
    not given are drawn from their recommended distribution (``Param.sample``, see
    ``Param.dist()``; it spans severities 1-5) or keep their default if they have none.
    The paper's blur: ``sample_params("blur", rng, k=(50, 70))`` (also the recommended one).
    """
    s = spec(name)
    known = [p.name for p in s.params]
    unknown = sorted(set(ranges) - set(known))
    if unknown:
        raise InvalidParameterError(f"{name} has no parameter(s) {unknown}; valid: {known}")
    out: dict[str, Any] = {}
    variant_key = s.severity_by[0] if s.severity_by else None
    keys = sorted(ranges, key=lambda k: (k != variant_key, known.index(k)))
    for key in keys:  # the variant first: it selects the others' distributions
        r = ranges[key]
        p = s.param(key)
        if isinstance(r, tuple) and len(r) == 2 and p.kind in ("int", "float"):
            lo, hi = (p.validate(name, v) for v in r)
            if lo > hi:
                raise InvalidParameterError(f"{name}.{key} range {r} has lo > hi")
            if p.kind == "int":
                out[key] = int(rng.integers(lo, hi + 1))
            else:
                out[key] = float(rng.uniform(lo, hi))
        elif isinstance(r, list):
            if not r:
                raise InvalidParameterError(f"{name}.{key}: empty list of choices")
            out[key] = r[int(rng.integers(len(r)))]
        else:
            out[key] = r
    variant = None
    if variant_key is not None:
        variant = out.get(variant_key, s.param(variant_key).default)
    for p in s.params:
        if p.name not in out:
            out[p.name] = p.draw(rng, variant)
    return s.validate(out)


def make_transform(name: str, **params: Any) -> ImageTransform:
    """A callable ``(rgb, rng) -> rgb`` applying one fault: the Panda episode's ``image_transform``.

    Parameters are validated now, so a bad configuration fails before any episode runs.
    """
    s = spec(name)
    p = s.validate(params)

    def transform(rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return _run(s, rgb, p, rng)

    transform.__name__ = f"fault_{name}"
    transform.__qualname__ = transform.__name__
    transform.fault = name  # type: ignore[attr-defined]
    transform.params = dict(p)  # type: ignore[attr-defined]
    return transform
