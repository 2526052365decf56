"""datagen.tasks.pool_map: each result is handed over as it lands, in this process, and a
task's one-line error reaches the caller as itself (shared by ``f2f fly`` over many forests
and ``f2f bench paper2``)."""

from __future__ import annotations

import time

import pytest

from datagen.tasks import pool_map
from f2f.errors import F2FError, InvalidParameterError


def _slow_square(x: float) -> float:
    time.sleep(x)
    return x * x


def _refuse(x: int) -> int:
    if x == 1:
        raise InvalidParameterError("x must not be 1; pass 2")
    return x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_in_job_order_and_each_written_as_it_lands(workers: int) -> None:
    landed: list[float] = []
    res = pool_map(_slow_square, [1.5, 0.0], workers=workers,
                   on_result=lambda job, r: landed.append(job))
    assert res == [2.25, 0.0]
    # serially the jobs land in order; in a pool the quick one lands first, so a run killed
    # while the slow one flies has already written the quick one (forest_fly used to wait
    # for the jobs in submission order)
    assert landed == ([1.5, 0.0] if workers == 1 else [0.0, 1.5])


@pytest.mark.parametrize("workers", [1, 2])
def test_a_tasks_own_error_arrives_as_itself(workers: int) -> None:
    with pytest.raises(InvalidParameterError, match="pass 2") as e:
        pool_map(_refuse, [0, 1], workers=workers)
    assert isinstance(e.value, F2FError)


def test_no_jobs_no_pool() -> None:
    assert pool_map(_refuse, [], workers=4) == []
