"""`oal trial`: repeats of a gait for a few cycles, each recorded into its own bag."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "trial",
        help="run trials: N repeats of a gait for C cycles, each recorded to a bag",
        description="Run the lab protocol against the running gait_generator: for each repeat, return "
        "to the start pose (generator idle), set the gait's parameters, check that the driver "
        "(joint_states) and the mocap bridge (mocap/midline, every marker valid) are live, start a "
        "recorder and check it receives, start the gait, stop after the cycles, stop the recorder. "
        "A trial whose streams stop is aborted and its trial.yaml marked `aborted`. Bags are named "
        "<date>_<gait>_<arena>_<n> in --output-dir (numbering continues after existing "
        "bags; nothing is overwritten).",
    )
    p.add_argument("gait", nargs="?", help="gait name (see `oal gaits list`); or give --params")
    p.add_argument(
        "--params",
        metavar="FILE",
        help="gait_generator parameter file (config/params/*.yaml); the gait name wins over its `gait`",
    )
    p.add_argument("--output-dir", required=True, help="directory for the bags")
    p.add_argument("--arena", default="none", help="arena name (bag names, sidecar layout)")
    p.add_argument("--cycles", type=int, default=3, help="gait cycles per trial (default 3)")
    p.add_argument("--repeats", type=int, default=6, help="trials (default 6)")
    p.add_argument("--period", type=float, metavar="S", help="gait period_s to set")
    p.add_argument("--settle", type=float, default=1.0, metavar="S", help="straight-pose hold before a trial")
    p.add_argument("--tail", type=float, default=0.5, metavar="S", help="recording after the gait stops")
    p.add_argument(
        "--prompt",
        action="store_true",
        help="wait for Enter before each trial (place the robot at the start)",
    )
    p.add_argument(
        "--allow-missing",
        action="append",
        default=[],
        choices=("driver", "mocap"),
        help="start trials without this component's stream (driver: joint_states, mocap: "
        "mocap/midline with every marker valid); by default each trial needs both",
    )
    p.add_argument(
        "--stale",
        type=float,
        default=1.0,
        metavar="S",
        help="a stream silent this long has stopped: the trial is aborted (default 1 s)",
    )
    p.add_argument("--json", action="store_true", help="print the trials as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from oal_tracking.trials.runner import TrialError, make_plan

    try:
        plan = make_plan(
            args.output_dir,
            gait=args.gait,
            params_file=args.params,
            arena=args.arena,
            cycles=args.cycles,
            repeats=args.repeats,
            settle_s=args.settle,
            tail_s=args.tail,
            prompt=args.prompt,
            allow_missing=tuple(args.allow_missing),
            stale_s=args.stale,
            # checked by the generator's table before anything is sent: a refused trial leaves it as it was
            overrides={} if args.period is None else {"period_s": args.period},
        )
        from oal_tracking.trials.runner_node import run_plan

        def log(text: str) -> None:  # progress: stderr with --json, else stdout; at once either way
            print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

        def ask(text: str) -> str:
            try:
                return input(text)
            except EOFError:
                raise TrialError(
                    "--prompt: standard input is closed (run oal trial --prompt in a terminal)"
                ) from None

        outcomes = run_plan(plan, prompt=ask, log=log)
    except TrialError as exc:
        print(f"oal trial: error: {exc}", file=sys.stderr)
        return 1
    rows = [
        {"bag": str(o.bag), "repeat": o.repeat, "cycles": o.cycles_seen, "duration_s": round(o.duration_s, 3)}
        for o in outcomes
    ]
    if args.json:
        print(json.dumps({"gait": plan.gait, "arena": plan.arena, "trials": rows}, indent=2))
    else:
        for r in rows:
            print(f"{r['bag']}: {r['cycles']} cycles in {r['duration_s']:.1f} s")
    return 0
