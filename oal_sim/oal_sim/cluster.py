"""Independent tasks (trials, atlas cells, design candidates) mapped in order over worker processes.

The one place that decides how the project's long computations are spread over processes: every
caller passes a picklable top-level function and its inputs and gets the results in input order,
identical to a sequential run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def map_ordered(
    fn: Callable[[T], R], items: Sequence[T], *, workers: int = 1, label: str = "tasks"
) -> list[R]:
    """``[fn(x) for x in items]``, on ``workers`` processes when > 1 (one task each: costs differ 10x)."""
    if workers < 1:
        raise ValueError(f"{label}: workers must be an integer >= 1, got {workers!r}")
    if workers == 1 or len(items) <= 1:
        return [fn(x) for x in items]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(fn, items))
