"""Benchmark of `oal study` (issues 14, 21): wall time of the study with its Dask worker count.

Runs the study (by default every trend, as `oal study` does; --only ID for one) over --seeds seeds
at each worker count of --workers, as `oal study` does (one Dask cluster for every trial, started
and closed inside the timed run; trials shared by trends run once; 1 worker: in this process, no
cluster), and reports the wall time, the CPU time of this process and its workers, the speed-up
against the one-worker run (the reference; issue 21's target: 2 workers on 2 cores >= 1.8x) and
whether the trends are identical to the reference's. On a machine shared with other jobs the
speed-up is bounded by the cores actually free; the load average (1 min, after each run) shows it.
--scheduler ADDRESS adds a run on that existing cluster.

--breakdown runs the trials once more on a local cluster of the largest worker count, each task
stamped on its worker (start, end, CPU of its thread and of the whole worker process), and says
where the time between the ideal (sequential CPU / workers) and the wall time goes: cluster start,
per-worker idle gaps and tail, Dask's own threads, this process (scheduler, nannies, client).

Usage: .venv/bin/python benchmarks/bench_study.py [--seeds N] [--only ID] [--workers 1,2] [--breakdown]
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import time
from functools import partial
from typing import Any

from oal_description.cluster import map_ordered, runner
from oal_sim.study import STUDIES, STUDY_IDS, Settings, TrialSpec, run_study, run_trial


def cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def own_cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


def stamped_trial(spec: TrialSpec, settings: Settings) -> dict[str, Any]:
    """One trial as the study runs it, with its worker's stamps (the result's size, not the result)."""
    t0, c0, th0 = time.time(), time.process_time(), time.thread_time()
    result = run_trial(spec, settings)
    t1, c1, th1 = time.time(), time.process_time(), time.thread_time()
    return {"pid": os.getpid(), "t0": t0, "t1": t1, "thread_cpu": th1 - th0, "process_cpu": c1 - c0,
            "pickled_bytes": len(pickle.dumps(result))}


def worker_cpu() -> tuple[int, float]:
    """(pid, CPU seconds of this worker process so far)."""
    return os.getpid(), own_cpu_s()


def breakdown(specs: list[TrialSpec], workers: int, seq_cpu: float | None) -> None:
    settings = Settings(jobs=workers, progress=False)
    T0, m0 = time.time(), own_cpu_s()
    with runner(workers, label="breakdown") as r:
        t_up = time.time() - T0
        rows = map_ordered(partial(stamped_trial, settings=settings), specs, pool=r, progress=False)
        t_mapped = time.time() - T0
        assert r.client is not None
        wcpu = dict(r.client.run(worker_cpu).values())  # worker process CPU since it was forked
    t_end, main_cpu = time.time() - T0, own_cpu_s() - m0
    print(f"\nbreakdown: {len(specs)} trials on a local cluster of {workers} workers, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"  cluster start {t_up:.2f} s; map {t_mapped - t_up:.2f} s; close {t_end - t_mapped:.2f} s; "
          f"wall {t_end:.2f} s")
    task_cpu = sum(x["thread_cpu"] for x in rows)
    ideal = (seq_cpu if seq_cpu is not None else task_cpu) / workers
    print(f"  ideal (sequential CPU {'of the 1-worker run' if seq_cpu is not None else 'of the tasks'} / "
          f"{workers}): {ideal:.1f} s")
    print(f"  {'worker':>8} {'tasks':>5} {'first s':>8} {'last s':>8} {'busy s':>8} {'gaps s':>7} "
          f"{'tail s':>7} {'task CPU':>9} {'Dask thr':>9} {'process CPU':>11}")
    for pid in sorted({x["pid"] for x in rows}):
        mine = sorted((x for x in rows if x["pid"] == pid), key=lambda x: x["t0"])
        busy = sum(x["t1"] - x["t0"] for x in mine)
        gaps = sum(b["t0"] - a["t1"] for a, b in zip(mine, mine[1:], strict=False))
        th = sum(x["thread_cpu"] for x in mine)
        other = sum(x["process_cpu"] - x["thread_cpu"] for x in mine)
        first, last = mine[0]["t0"] - T0, mine[-1]["t1"] - T0
        print(f"  {pid:>8} {len(mine):>5} {first:>8.2f} {last:>8.2f} {busy:>8.1f} {gaps:>7.2f} "
              f"{t_mapped - last:>7.2f} {th:>9.1f} {other:>9.2f} {wcpu.get(pid, float('nan')):>11.1f}")
    versus = f" ({task_cpu / seq_cpu - 1:+.1%} against the 1-worker run's {seq_cpu:.1f} s)" if seq_cpu else ""
    print(f"  task CPU in all {task_cpu:.1f} s{versus}")
    print(f"  this process (scheduler, nannies, client) {main_cpu:.2f} s CPU; results "
          f"{sum(x['pickled_bytes'] for x in rows) / 1e3:.0f} kB pickled in all")
    by_start = sorted(rows, key=lambda x: x["t0"])
    print("  the last tasks to start took (wall s): "
          + ", ".join(f"{x['t1'] - x['t0']:.1f}" for x in by_start[-2 * workers:]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds per gait (default 10, the study's default)")
    ap.add_argument("--only", choices=STUDY_IDS,
                    help="one trend (default: every trend, the full `oal study`)")
    ap.add_argument("--workers", "--jobs", dest="workers", default=f"1,{os.cpu_count() or 1}",
                    help="worker counts, comma separated (1 first: the reference)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="also run on the Dask cluster at ADDRESS")
    ap.add_argument("--breakdown", action="store_true",
                    help="then one stamped run at the largest worker count: where the time goes")
    args = ap.parse_args()
    only = args.only

    studies = [STUDIES[i] for i in (STUDY_IDS if only is None else (only,))]
    specs = list(dict.fromkeys(s for st in studies for s in st.specs(args.seeds)))
    what = "(all trends)" if only is None else f"--only {only}"
    print(f"oal study {what}, {args.seeds} seeds: {len(specs)} trials of 3 cycles; {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'workers':>9} {'wall s':>8} {'CPU s':>8} {'s/trial':>8} {'speed-up vs 1':>14} "
          f"{'identical':>9} {'load':>5}")
    ref: tuple[float, object, float] | None = None
    counts = [int(w) for w in args.workers.split(",")]
    runs: list[tuple[str, Settings]] = [(str(w), Settings(jobs=w, progress=False)) for w in counts]
    if args.scheduler:
        runs.append((args.scheduler, Settings(scheduler=args.scheduler, progress=False)))
    for name, settings in runs:
        c0, t0 = cpu_s(), time.perf_counter()
        entries = run_study(args.seeds, only, settings)
        wall, cpu = time.perf_counter() - t0, cpu_s() - c0
        if ref is None and settings.jobs == 1 and settings.scheduler is None:
            ref = (wall, entries, cpu)
        ratio = f"{ref[0] / wall:.2f}x" if ref else "-"
        same = "-" if ref is None else ("yes" if entries == ref[1] else "NO")
        load = os.getloadavg()[0]
        print(f"{name:>9} {wall:>8.1f} {cpu:>8.1f} {wall / len(specs):>8.3f} {ratio:>14} {same:>9} "
              f"{load:>5.1f}", flush=True)
    if args.breakdown:
        breakdown(specs, max(max(counts), 2), ref[2] if ref else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
