"""JSON that strict parsers read: NaN and infinity are written as ``null``.

Python's :mod:`json` writes ``NaN`` and ``Infinity`` for non-finite floats, which is not
JSON (RFC 8259): ``jq``, JavaScript's ``JSON.parse`` and most other languages' parsers
refuse the whole file. Results and reports are written with :func:`dumps` / :func:`dump`,
which write ``null`` there and are otherwise ``json.dumps`` / ``json.dump`` byte for byte.
A reader of such a file sees ``None`` where the writer had NaN or an unbounded value.
Pure standard library (like :mod:`f2f.errors`), so every layer can import it.
"""

from __future__ import annotations

import json
import math
import numbers
from typing import IO, Any


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite real number (NaN, +-inf; Python or NumPy floats) in it
    replaced by ``None``, through dicts, lists and tuples (tuples become lists, as JSON
    writes them); finite numbers, and everything else, are returned as they are."""
    if isinstance(obj, numbers.Real) and not isinstance(obj, numbers.Integral):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps(obj, **kwargs)`` with ``null`` for NaN and infinity."""
    return json.dumps(finite_or_none(obj), **kwargs)


def dump(obj: Any, fp: IO[str], **kwargs: Any) -> None:
    """``json.dump(obj, fp, **kwargs)`` with ``null`` for NaN and infinity."""
    json.dump(finite_or_none(obj), fp, **kwargs)
