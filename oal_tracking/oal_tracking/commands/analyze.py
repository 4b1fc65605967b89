"""`oal analyze`: metrics of trial bags (displacement, speed, contacts, tau/T, attack angle, p_d) and a
report."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "analyze",
        help="analyse trial bags: displacement/speed (BL), contacts, tau/T, attack angle, p_d",
        description="Analyse rosbag2 trial bags recorded by trial_recorder. Per bag: displacement per "
        "cycle (BL), speed (BL/s), cycles, trajectory and heading; with an arena (--arena, "
        "else the layout stored in the bag's trial.yaml): post contacts, tau/T, attack angles, "
        "beneficial/detrimental/neutral contacts. Across bags: p_detrimental and mean/std/n "
        "tables per gait and vs gait parameter. With --report DIR, a markdown report with plots. "
        "A bag that cannot be analysed is reported (naming the file, and the `aborted:` reason its "
        "trial.yaml recorded) and the others go on; the exit code is then 1. An --arena that differs "
        "from a bag's recorded arena is stated, with the contacts under both.",
    )
    p.add_argument(
        "bags",
        nargs="+",
        metavar="BAG",
        help="bag directories (with metadata.yaml), or folders holding bags (each bag in it, by name)",
    )
    p.add_argument(
        "--arena", metavar="FILE", help="arena file or name (default: the one in each bag's sidecar)"
    )
    p.add_argument("--robot", metavar="FILE", help="robot description (default: config/robot.yaml)")
    p.add_argument(
        "--report",
        metavar="DIR",
        help="write report.md and plots into DIR (new or empty); without it nothing is written",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the result as JSON (per-bag metrics, failures, summary; no trajectories)",
    )
    p.add_argument(
        "--trajectories",
        action="store_true",
        help="with --json: include each trial's resampled centroid trajectory (10 Hz)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from oal_description.robot import RobotConfigError
    from oal_tracking.trials.analysis import AnalysisError, analyze, override_text
    from oal_tracking.trials.bagio import BagError
    from oal_tracking.trials.plots import ReportError, check_report_dir, failure_text, write_report
    from oal_tracking.trials.sidecar import SidecarError

    def progress(text: str) -> None:
        if not args.quiet:
            print(f"oal analyze: {text}", file=sys.stderr, flush=True)

    try:
        if args.report:  # before any bag is read: a refused report folder costs no analysis
            check_report_dir(args.report)
        result, kept = analyze(args.bags, arena_file=args.arena, robot_file=args.robot, progress=progress)
        for f in result["failed"]:  # the one line of each failure (stdout's summary only counts them)
            print(f"oal analyze: error: {failure_text(f)}", file=sys.stderr)
        if args.report and (kept or result["failed"]):
            progress(f"writing the report of {len(kept)} trials into {args.report}")
            result["report"] = str(write_report(args.report, result, kept))
    except (BagError, AnalysisError, ReportError, SidecarError, RobotConfigError) as exc:
        print(f"oal analyze: error: {exc}", file=sys.stderr)
        return 1
    code = 1 if result["failed"] else 0
    if not args.trajectories:
        for r in result["bags"]:
            r.pop("trajectory", None)
    if args.json:
        print(json.dumps(result, indent=1))
        return code
    for r in result["bags"]:
        cf = "-" if r["contact_fraction"] is None else f"{r['contact_fraction']:.3f}"
        print(
            f"{r['bag']}: {r['gait']}, {r['cycles']} cycles, {r['displacement_per_cycle_bl']:+.3f} BL/cycle, "
            f"{r['speed_bl_per_s']:+.4f} BL/s, tau/T {cf}, {len(r['contacts'])} contacts"
        )
        if r.get("arena_override"):
            print(f"  arena: {override_text(r['arena_override'])}")
        for w in r["warnings"]:
            print(f"  warning: {w}")
    if result["failed"]:
        n, total = len(result["failed"]), len(result["failed"]) + len(result["bags"])
        names = ", ".join(Path(f["bag"]).name for f in result["failed"])
        print(f"FAILED: {n} of {total} bags not analysed ({names}; each error above)")
    pd = result["p_detrimental"]
    print(f"p_detrimental: {'-' if pd is None else f'{pd:.3f}'}")
    for g, s in result["summary"]["by_gait"].items():
        d = s["displacement_per_cycle_bl"]
        std = "" if d["std"] is None else f" +- {d['std']:.3f}"
        print(f"gait {g}: {d['mean']:.3f}{std} BL/cycle (n={d['n']})")
    if "report" in result:
        print(f"report: {result['report']}")
    return code
