"""Benchmark of `oal study` (issues 14, 21): wall time of the study with its Dask worker count.

Runs the study (all trends, or --only one) over --seeds seeds at each worker count of
--workers, as `oal study` does (one Dask cluster for every trial, started inside the timed
run; trials shared by trends run once; 1 worker: in this process, no cluster), and reports
the wall time, the CPU time of this process and its workers, the speed-up against the
one-worker run (the reference; issue 21's target: 2 workers on 2 cores >= 1.8x) and whether
the trends are identical to the reference's. On a machine shared with other jobs the speed-up
is bounded by the cores actually free; the load average (1 min, after each run) shows it.
--scheduler ADDRESS adds a run on that existing cluster.

Usage: .venv/bin/python benchmarks/bench_study.py [--seeds N] [--only ID] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

from oal_sim.study import STUDIES, STUDY_IDS, Settings, run_study


def cpu_s() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds per gait (default 10, the study's default)")
    ap.add_argument("--only", choices=STUDY_IDS, default="dense_phi", help="one trend (default dense_phi)")
    ap.add_argument("--all", action="store_true", help="every trend (the full `oal study`)")
    ap.add_argument("--workers", "--jobs", dest="workers", default=f"1,{os.cpu_count() or 1}",
                    help="worker counts, comma separated (1 first: the reference)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="also run on the Dask cluster at ADDRESS")
    args = ap.parse_args()
    only = None if args.all else args.only

    studies = [STUDIES[i] for i in (STUDY_IDS if only is None else (only,))]
    n_trials = len({s for st in studies for s in st.specs(args.seeds)})
    print(f"oal study {'(all trends)' if only is None else '--only ' + only}, {args.seeds} seeds: {n_trials} "
          f"trials of 3 cycles; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print(f"{'workers':>9} {'wall s':>8} {'CPU s':>8} {'s/trial':>8} {'speed-up vs 1':>14} "
          f"{'identical':>9} {'load':>5}")
    ref: tuple[float, object] | None = None
    runs: list[tuple[str, Settings]] = [
        (w, Settings(jobs=int(w), progress=False)) for w in args.workers.split(",")
    ]
    if args.scheduler:
        runs.append((args.scheduler, Settings(scheduler=args.scheduler, progress=False)))
    for name, settings in runs:
        c0, t0 = cpu_s(), time.perf_counter()
        entries = run_study(args.seeds, only, settings)
        wall, cpu = time.perf_counter() - t0, cpu_s() - c0
        if ref is None and settings.jobs == 1 and settings.scheduler is None:
            ref = (wall, entries)
        ratio = f"{ref[0] / wall:.2f}x" if ref else "-"
        same = "-" if ref is None else ("yes" if entries == ref[1] else "NO")
        load = os.getloadavg()[0]
        print(f"{name:>9} {wall:>8.1f} {cpu:>8.1f} {wall / n_trials:>8.3f} {ratio:>14} {same:>9} "
              f"{load:>5.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
