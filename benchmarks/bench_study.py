"""Benchmark of `oal study` (issue 14): wall time of the study with its process count.

Runs the study (all trends, or --only one) over --seeds seeds at each process count of
--jobs, as `oal study` does (one process pool for every trial; trials shared by trends
run once), and reports the wall time, the CPU time of this process and its workers, and
the speed-up against the single-process run (the reference). On a machine shared with
other jobs the speed-up is bounded by the cores actually free; the CPU column and the load
average (1 min, printed after each run) show it.

Usage: .venv/bin/python benchmarks/bench_study.py [--seeds N] [--only ID] [--jobs 1,2]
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
    ap.add_argument("--jobs", default=f"1,{os.cpu_count() or 1}", help="process counts, comma separated")
    args = ap.parse_args()
    only = None if args.all else args.only

    studies = [STUDIES[i] for i in (STUDY_IDS if only is None else (only,))]
    n_trials = len({s for st in studies for s in st.specs(args.seeds)})
    print(f"oal study {'(all trends)' if only is None else '--only ' + only}, {args.seeds} seeds: {n_trials} "
          f"trials of 3 cycles; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print(f"{'processes':>9} {'wall s':>8} {'CPU s':>8} {'s/trial':>8} {'speed-up vs 1':>14} {'load':>5}")
    ref = None
    for jobs in [int(j) for j in args.jobs.split(",")]:
        c0, t0 = cpu_s(), time.perf_counter()
        run_study(args.seeds, only, Settings(jobs=jobs))
        wall, cpu = time.perf_counter() - t0, cpu_s() - c0
        ref = wall if ref is None and jobs == 1 else ref
        ratio = f"{ref / wall:.2f}x" if ref else "-"
        load = os.getloadavg()[0]
        print(f"{jobs:>9} {wall:>8.1f} {cpu:>8.1f} {wall / n_trials:>8.3f} {ratio:>14} {load:>5.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
