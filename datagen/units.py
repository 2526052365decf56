"""Units of work: the sample indices written into one new shard file, and how a job's
pending samples are split into them (both backends use these)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from datagen import layout
from datagen.sample import JobSpec
from datagen.writer import next_shard_number, shard_path


@dataclass(frozen=True)
class Unit:
    """A unit of work: sample indices written into one new shard file."""

    path: Path
    indices: tuple[int, ...]


def spec_columns(spec: JobSpec) -> tuple[layout.Column, ...]:
    """The job's columns: a scene's spec that declares its own (``columns()``, the forest's)
    or the Panda layout."""
    own = getattr(spec, "columns", None)
    if own is not None:
        return tuple(own())
    return layout.columns(spec.height, spec.width, spec.wmax)


def plan_units(pending: list[int], directory: Path, workers: int, shard_size: int) -> list[Unit]:
    """Split ``pending`` into units of at most ``shard_size``, enough to keep workers busy."""
    if not pending:
        return []
    size = max(1, min(shard_size, math.ceil(len(pending) / (2 * max(1, workers)))))
    first = next_shard_number(directory)
    return [
        Unit(shard_path(directory, first + k), tuple(pending[s : s + size]))
        for k, s in enumerate(range(0, len(pending), size))
    ]
