"""`oal study`: the paper's robophysical trends re-run on the simulator over seeds, with intervals and
plots."""

from __future__ import annotations

import argparse
import json

from oal_description.commands.cluster_args import add_cluster_args, cluster_from_args

# the study ids of oal_sim.study.STUDY_IDS (kept here so that --help needs no numpy import)
IDS = (
    "walls_fs",
    "sparse_phi",
    "sparse_theta",
    "dense_phi",
    "sparse_contact",
    "interaction_displacement",
    "beyond_reach",
)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "study",
        help="the paper's trends (walls f_s, sparse phi/theta, dense phi, beyond reach) in simulation",
        description="Run the paper's robophysical experiments on the simulator, every gait over --seeds "
        "seeds (arena layouts and start phases, the same for every gait of a sweep), and report every "
        "trend as {id, trend, paper, ours, holds, seeds, per_gait: {mean, sd, ci95}}: 'holds' is "
        "decided on bootstrap 95 %% intervals. Studies: " + ", ".join(IDS) + ".",
    )
    p.add_argument(
        "--seeds", type=int, default=10, help="seeds (arena layout + start phase) per gait (default 10)"
    )
    p.add_argument("--only", choices=IDS, help="run one study only")
    p.add_argument("--cycles", type=int, default=3, help="gait cycles per trial (default 3, as the paper)")
    p.add_argument("--period", type=float, default=None,
                   help="gait period in s (default: each gait's valid period, its measured min_period_s, at "
                        "least 4 s; printed)")
    p.add_argument(
        "--steps-per-cycle", type=int, default=100, help="simulation steps per cycle (default 100)"
    )
    add_cluster_args(p)
    p.add_argument("--resamples", type=int, default=10_000, help="bootstrap resamples (default 10000)")
    p.add_argument(
        "--out", default="out/study", help="directory for the plots and study.json (default out/study)"
    )
    p.add_argument("--json", action="store_true", help="print the trend list as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    import time
    from pathlib import Path

    from oal_description.cluster import ClusterError
    from oal_sim.bootstrap import StatsError
    from oal_sim.study import Settings, StudyError, run_study

    if (
        args.cycles < 1
        or args.steps_per_cycle < 8
        or not (args.period is None or args.period > 0)
        or args.resamples < 100
    ):
        raise SystemExit(
            "oal study: need --cycles >= 1, --steps-per-cycle >= 8, --period > 0, --resamples >= 100"
        )
    workers, scheduler, progress = cluster_from_args(args, "oal study")
    settings = Settings(
        cycles=args.cycles,
        period_s=args.period,
        steps_per_cycle=args.steps_per_cycle,
        jobs=workers,
        resamples=args.resamples,
        scheduler=scheduler,
        progress=progress,
    )
    if args.period is None:
        print("periods: each gait at its valid period (its measured min_period_s, at least 4 s; "
              "`oal gaits show NAME`)", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        entries = run_study(args.seeds, args.only, settings, out=args.out)
    except (StudyError, StatsError, ClusterError) as exc:
        raise SystemExit(f"oal study: {exc}") from None
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(
        json.dumps(
            {
                "seeds": args.seeds,
                "wall_time_s": wall,
                "workers": workers,
                "scheduler": scheduler,
                "settings": settings.__dict__,
                "trends": entries,
            },
            indent=2,
        )
    )
    if args.json:
        print(json.dumps(entries, indent=2))
    else:
        for e in entries:
            print(
                f"[{'holds' if e['holds'] else 'DOES NOT HOLD'}] {e['id']}: {e['trend']} ({e['seeds']} seeds)"
            )
            print(f"    paper: {e['paper']}")
            print(f"    ours:  {e['ours']}")
        print(
            f"{len(entries)} trends in {wall:.0f} s on "
            f"{scheduler if scheduler else f'{workers} workers'}; plots and study.json in {out}/"
        )
    return 0
