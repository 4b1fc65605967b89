"""Independent tasks (trials, atlas cells, design candidates) mapped in order over Dask workers.

The one place that decides how the project's long computations are spread: every caller passes a
picklable top-level function and its inputs and gets the results in input order, identical to a
sequential run. One worker and no scheduler: in this process, no cluster. More workers: a Dask
``LocalCluster`` on this machine (processes of one thread each). ``scheduler``: an existing Dask
cluster (``dask scheduler`` / ``dask worker`` by hand, or dask-jobqueue on SLURM; docs/cluster.md).
Dask is imported only when a cluster is used (the robot's nodes never import it). What a local
cluster costs and why it is set up as it is (forked workers, quiet event loops):
docs/cluster.md.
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

#: Dask settings of a local cluster's processes, for its lifetime (measured in docs/cluster.md):
LOCAL_CLUSTER_CONFIG: dict[str, object] = {
    # workers forked from this process: they start with its modules imported (numpy, scipy, the
    # project) instead of a new interpreter importing everything again: 0.2 s to start and 0.1 s to
    # stop instead of 3.8 s and 1.9 s (2 workers on 2 busy cores)
    "distributed.worker.multiprocessing-method": "fork",
    # the statistical profiler samples the running task's stack every 10 ms for the dashboard
    # (there is none here): each sample takes the GIL from the task
    "distributed.worker.profile.enabled": False,
    # every server (scheduler, each nanny, each worker) checks its event loop's health every 20 ms,
    # samples its process's CPU and memory every 0.5 s, and each worker and nanny checks the
    # worker's memory against its limit every 0.1 s; each wake-up takes the GIL from a task
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}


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
        """``[fn(x) for x in items]`` in input order (one Dask task per item: costs differ 4x)."""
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
    import multiprocessing

    import dask

    config = dict(LOCAL_CLUSTER_CONFIG)
    if "fork" not in multiprocessing.get_all_start_methods():  # not a POSIX system: Dask's default
        config.pop("distributed.worker.multiprocessing-method")
    with dask.config.set(config):  # the scheduler and nannies read it as they run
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
