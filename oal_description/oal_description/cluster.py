"""Independent tasks (trials, atlas cells, design candidates) mapped in order over Dask workers.

The one place that decides how the project's long computations are spread: every caller passes a
picklable top-level function and its inputs and gets the results in input order, identical to a
sequential run. One worker and no scheduler: in this process, no cluster. More workers: a Dask
``LocalCluster`` on this machine (processes of one thread each). ``scheduler``: an existing Dask
cluster (``dask scheduler`` / ``dask worker`` by hand, or dask-jobqueue on SLURM; docs/cluster.md).
Dask is imported only when a cluster is used (the robot's nodes never import it).
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: Seconds to wait for an existing scheduler to answer before giving up with one clear error.
CONNECT_TIMEOUT_S = 5.0


class ClusterError(ValueError):
    """The tasks cannot be run as asked (bad worker count, a scheduler that does not answer)."""


def check_workers(workers: object, label: str) -> int:
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ClusterError(f"{label}: workers must be an integer >= 1, got {workers!r}")
    return workers


def _show_progress(progress: bool | None) -> bool:
    """Progress bars go to stderr; by default only when it is a terminal."""
    return sys.stderr.isatty() if progress is None else bool(progress)


class Runner:
    """Where tasks run: in this process (``client`` None) or on a Dask cluster (its client)."""

    def __init__(self, client: Any | None, workers: int, where: str) -> None:
        self.client = client
        self.workers = workers
        self.where = where  # "this process", "local cluster of N workers" or the scheduler address

    def map(
        self, fn: Callable[[T], R], items: Sequence[T], *, label: str = "tasks", progress: bool | None = None
    ) -> list[R]:
        """``[fn(x) for x in items]`` in input order (one Dask task per item: costs differ 10x)."""
        items = list(items)
        bar = _bar(len(items), label, _show_progress(progress))
        try:
            if self.client is None or len(items) <= 1:
                out = []
                for x in items:
                    out.append(fn(x))
                    bar.update(1)
                return out
            from distributed import as_completed

            with self.client.as_current():
                futures = self.client.map(fn, items, pure=False)
                for _ in as_completed(futures):
                    bar.update(1)
                return list(self.client.gather(futures))
        finally:
            bar.close()


def _bar(total: int, label: str, show: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="task", file=sys.stderr, disable=not show, leave=False)


@contextmanager
def runner(
    workers: int = 1,
    *,
    scheduler: str | None = None,
    label: str = "tasks",
    timeout_s: float = CONNECT_TIMEOUT_S,
) -> Iterator[Runner]:
    """A :class:`Runner` for a ``with`` block: several maps share one cluster (a design's generations).

    ``scheduler`` (``tcp://host:port`` or ``host:port``): connect to that cluster (``workers`` is then
    the cluster's business); an address that does not answer within ``timeout_s`` is a
    :class:`ClusterError`. Else ``workers`` > 1 starts a LocalCluster of that many single-thread
    worker processes on the loopback (no dashboard, ephemeral ports), closed at the block's end.
    """
    check_workers(workers, label)
    if scheduler is None and workers == 1:
        yield Runner(None, 1, "this process")
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        address = str(scheduler).strip()
        if not address:
            raise ClusterError("the Dask scheduler address is empty (expected tcp://HOST:PORT)")
        try:
            client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise ClusterError(
                f"no Dask scheduler answers at {address!r} within {timeout_s:g} s ({exc}); "
                "start one with `dask scheduler` and `dask worker ADDRESS`, or drop --scheduler for a "
                "local cluster"
            ) from None
        try:
            n = len(client.scheduler_info().get("workers", {}))
            yield Runner(client, max(n, 1), address)
        finally:
            client.close()
        return
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",  # its HTTP routes on an ephemeral port (no bokeh: no dashboard)
        silence_logs=logging.ERROR,
    )
    try:
        client = Client(cluster, set_as_default=False)
        try:
            yield Runner(client, workers, f"local cluster of {workers} workers")
        finally:
            client.close()
    finally:
        cluster.close()


def map_ordered(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    label: str = "tasks",
    scheduler: str | None = None,
    progress: bool | None = None,
    pool: Runner | None = None,
) -> list[R]:
    """``[fn(x) for x in items]`` on ``pool`` if given, else on a runner of ``workers`` / ``scheduler``
    (:func:`runner`) made for this call; in input order, as a sequential run gives them."""
    check_workers(workers, label)
    if pool is not None:
        return pool.map(fn, items, label=label, progress=progress)
    if scheduler is None and (workers == 1 or len(items) <= 1):
        return Runner(None, 1, "this process").map(fn, items, label=label, progress=progress)
    with runner(min(workers, max(len(items), 1)), scheduler=scheduler, label=label) as r:
        return r.map(fn, items, label=label, progress=progress)
