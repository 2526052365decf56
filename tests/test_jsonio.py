"""f2f.jsonio: results written as strict JSON (null for NaN and infinity), byte for byte
``json`` wherever every number is finite."""

from __future__ import annotations

import io
import json
import math
from typing import Any

import numpy as np

from f2f import jsonio


def strict_loads(text: str) -> Any:
    """``json.loads`` refusing NaN / Infinity, as strict parsers (jq, JSON.parse) do."""
    def refuse(name: str) -> Any:
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_non_finite_numbers_are_written_as_null() -> None:
    doc = {"rate": math.nan, "hi": math.inf, "lo": -math.inf, "np": np.float64("nan"),
           "f32": np.float32("inf"), "ok": [1.5, np.float32(0.25), 3, True, None, "nan"],
           "nested": ({"x": (math.nan, 2.0)},)}
    text = jsonio.dumps(doc, indent=1, default=float)
    assert strict_loads(text) == {"rate": None, "hi": None, "lo": None, "np": None,
                                  "f32": None, "ok": [1.5, 0.25, 3, True, None, "nan"],
                                  "nested": [{"x": [None, 2.0]}]}
    fh = io.StringIO()
    jsonio.dump(doc, fh, default=float)
    assert strict_loads(fh.getvalue())["nested"] == [{"x": [None, 2.0]}]


def test_finite_documents_are_written_byte_for_byte_as_json_writes_them() -> None:
    doc = {"b": [0.1, 1e-300, np.float64(2.5), np.float32(0.1), 7, (1, 2)], "a": {"k": "v"}}
    for kw in ({}, {"indent": 1}, {"indent": 2, "sort_keys": True}):
        assert jsonio.dumps(doc, default=float, **kw) == json.dumps(doc, default=float, **kw)
