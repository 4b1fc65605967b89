"""The task runner on Dask (oal_description/cluster.py): a local cluster gives the sequential run's
results in input order, its workers are forked
from this process (they start with its modules and state) with Dask's profiler off, and a scheduler
address that does not answer is one clear error."""

from __future__ import annotations

import os
import socket
from functools import partial

import pytest

from oal_description.cluster import ClusterError, map_ordered, runner
from oal_sim.study import Settings, run_study, run_trial, trial_specs

#: set in this process before the cluster starts; a forked worker has it, a spawned one would not
_PARENT: dict[str, int] = {}


def _worker_state(_: object) -> tuple[int | None, int, bool]:
    import dask

    return _PARENT.get("pid"), os.getppid(), bool(dask.config.get("distributed.worker.profile.enabled"))


def _dead_address() -> str:
    """A loopback port nobody listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"tcp://127.0.0.1:{port}"


def test_dask_run_equals_the_sequential_run() -> None:
    # two gaits of different cost, so that the cluster finishes them out of order
    specs = trial_specs(["head_contact_left_ellipse", "travelling_wave"], "sparse_posts", 1, True)
    specs += trial_specs(["travelling_wave"], "free", 1, False)
    settings = Settings(cycles=1, steps_per_cycle=16, jobs=1)
    fn = partial(run_trial, settings=settings)
    sequential = map_ordered(fn, specs, workers=1)
    _PARENT["pid"] = os.getpid()
    with runner(2, label="test") as r:
        assert r.client is not None and r.workers == 2
        on_dask = map_ordered(fn, specs, pool=r, progress=False)
        states = map_ordered(_worker_state, range(4), pool=r, progress=False)
    assert on_dask == sequential  # every number of every trial, in input order
    assert [(x["gait"], x["seed"]) for x in on_dask] == [(s.gait, s.seed) for s in specs]
    # the workers are forked from this process (its modules and caches warm), without the profiler
    assert all(s == (os.getpid(), os.getpid(), False) for s in states), states


def test_a_scheduler_that_does_not_answer_is_one_clear_error() -> None:
    address = _dead_address()
    with pytest.raises(ClusterError, match="no Dask scheduler answers at") as err:
        map_ordered(abs, [1, -2], workers=2, scheduler=address)
    assert address in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ClusterError, match="within 1 s"), runner(scheduler=address, timeout_s=1.0):
        pass
    with pytest.raises(ClusterError, match="scheduler address is empty"), runner(scheduler="  "):
        pass


def test_bad_worker_counts_are_refused() -> None:
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ClusterError, match="workers must be an integer >= 1"):
            map_ordered(abs, [1], workers=bad)  # type: ignore[arg-type]
    assert map_ordered(abs, [-1, 2, -3]) == [1, 2, 3]  # one worker: in this process


def test_the_study_reports_an_unreachable_scheduler() -> None:
    with pytest.raises(ClusterError, match="no Dask scheduler answers"):
        run_study(2, only="beyond_reach", settings=Settings(cycles=1, steps_per_cycle=16,
                                                             scheduler=_dead_address(), resamples=100))
