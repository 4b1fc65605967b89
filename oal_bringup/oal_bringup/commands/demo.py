"""`oal demo`: a complete simulated trial through every node of the robot stack, then its analysis."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "demo", help="closed-loop simulated trial through every node, then the analysis",
        description="Run the whole stack without hardware: mock bus (AX-12A over a pty), mock world "
                    "(body among posts), ax12_driver, mocap_bridge (NatNet), gait_generator and a "
                    "trial_recorder started by the trial runner; then analyse the bag. Prints where the "
                    "bag, the report and the pictures are.")
    p.add_argument(
        "--gait", default="head_contact_left_ellipse",
        help="gait name from config/gaits (default: %(default)s)"
    )
    p.add_argument(
        "--arena", default="sparse_posts", help="arena name from config/arenas (default: %(default)s)"
    )
    p.add_argument("--cycles", type=int, default=3, help="gait cycles (default: %(default)s)")
    p.add_argument("--repeats", type=int, default=1,
                   help="trials in a row, each from the arena's start pose (default: %(default)s)")
    p.add_argument("--period", type=float, default=None,
                   help="gait period, s (default: the gait's valid period, its measured min_period_s, "
                        "at least 4 s; `oal gaits show NAME`)")
    p.add_argument("--allow-below-min-period", action="store_true",
                   help="let the gait generator run a period below the gait's min_period_s (warned)")
    p.add_argument("--engine", default="quasistatic",
                   help="the mock world's physics: quasistatic (default) or mujoco (docs/mujoco.md)")
    p.add_argument("--ramp", type=float, default=None,
                   help="ramp in/out, s (default: 1, with --controller half a period)")
    p.add_argument("--seed", type=int, default=None, help="seed of a random arena (default: the file's)")
    p.add_argument("--ground", choices=("coulomb", "viscous"), default="coulomb", help="ground model")
    p.add_argument("--out", default="out/demo", help="output directory (default: %(default)s)")
    p.add_argument("--name", default=None, help="run directory name (default: <UTC time>_<gait>_<arena>)")
    p.add_argument("--controller", choices=("lab", "proprioceptive"), default=None,
                   help="closed loop: add the controller node (oal_control) in this mode; --gait is its "
                        "start gait, the ramp half a period (as `oal sim --controller`), and the batch "
                        "closed loop of the same arena, seed and period is run beside it for comparison")
    p.add_argument("--atlas", default=None,
                   help="with --controller: the controller's atlas file (default config/control/atlas.json)")
    p.add_argument("--planner", choices=("atlas", "lookahead"), default="atlas",
                   help="with --controller: atlas (default) or lookahead (the quasi-static look-ahead in a "
                        "worker process, switched in after the stated planning latency; the batch run "
                        "beside it uses the same planner and latency)")
    p.add_argument("--lookahead-delay-cycles", type=float, default=None,
                   help="with --planner lookahead: the planning latency in cycles (default: one decision "
                        "interval, half a cycle; 0 = none, the batch upper bound)")
    p.add_argument("--batch-steps-per-cycle", type=int, default=400,
                   help="steps per cycle of the batch run laid beside the ROS one (default %(default)s: the "
                        "quasi-static world among posts converges near 200)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from dataclasses import replace
    from pathlib import Path

    from oal_bringup.demo import DemoConfig, DemoError, plan_comparison, run_demo
    from oal_bringup.supervisor import SupervisorError

    cfg = DemoConfig(
        gait=args.gait,
        arena=args.arena,
        cycles=args.cycles,
        period_s=args.period,
        ramp_s=args.ramp if args.ramp is not None else 1.0,
        seed=args.seed,
        ground=args.ground,
        out_dir=Path(args.out),
        run_name=args.name,
        repeats=args.repeats,
        engine=args.engine,
        allow_below_min_period=args.allow_below_min_period,
        controller=args.controller,
        atlas=Path(args.atlas) if args.atlas else None,
        planner=args.planner,
        lookahead_delay_cycles=args.lookahead_delay_cycles,
        batch_steps_per_cycle=args.batch_steps_per_cycle,
    )
    if args.controller and args.ramp is None:  # the batch closed loop's ramp: half the (valid) period
        try:
            cfg = replace(cfg, ramp_s=0.5 * cfg.period()[0])
        except DemoError as exc:
            print(f"oal demo: failed: {exc}", file=sys.stderr)
            return 1
    log = (
        (lambda text: print(text, file=sys.stderr, flush=True))
        if args.json
        else (lambda text: print(text, flush=True))
    )
    try:
        res = run_demo(cfg, log=log)
    except (DemoError, SupervisorError) as exc:
        print(f"oal demo: failed: {exc}", file=sys.stderr)
        return 1
    bag = (res.report.get("bags") or [{}])[0] if res.report else {}  # none analysed: the report says why
    summary: dict[str, Any] = {
        "run_dir": str(res.run_dir),
        "bag": str(res.bag_dir),
        "bags": [str(b) for b in res.bags],
        "logs": str(res.log_dir),
        "report": res.report.get("report"),
        "arena": str(res.arena_file),
        "truth_csv": str(res.truth_csv),
        "wall_time_s": round(res.wall_time_s, 1),
        "cycles": bag.get("cycles"),
        "displacement_per_cycle_bl": bag.get("displacement_per_cycle_bl"),
        "speed_bl_per_s": bag.get("speed_bl_per_s"),
        "contact_fraction": bag.get("contact_fraction"),
        "contacts": len(bag.get("contacts", [])),
        "p_detrimental": res.report.get("p_detrimental"),
        "free_ground_displacement_per_cycle_bl": res.free_ground.get("mean_displacement_per_cycle_bl"),
        # the batch's metric (each cycle along its own start heading, the body frame fitted to the midline):
        # the ROS run is compared with the batch run in this one (docs/controller-node.md)
        "start_frame_displacement_per_cycle_bl": res.start_frame.get("displacement_per_cycle_bl"),
        "start_frame_mean_bl_per_cycle": res.start_frame.get("mean_displacement_per_cycle_bl"),
    }
    ros = res.start_frame.get("mean_displacement_per_cycle_bl")
    ref = res.batch_closed_loop if args.controller else res.batch_open_loop
    batch = ref.get("mean_displacement_per_cycle_bl")
    summary.update({
        "batch_steps_per_cycle": args.batch_steps_per_cycle,
        "batch_displacement_per_cycle_bl": ref.get("displacement_per_cycle_bl"),
        "ros_minus_batch_bl_per_cycle": None if batch is None or ros is None else ros - batch,
    })
    if args.controller:
        summary.update({
            "controller": args.controller,
            "planner": args.planner,
            "planning_latency_cycles": res.batch_closed_loop.get("planning_latency_cycles"),
            "decisions": len(bag.get("decisions", [])),
            "batch_closed_loop_displacement_per_cycle_bl": batch,
            "batch_closed_loop_decisions": len(res.batch_closed_loop.get("decisions", [])),
            "batch_switches_applied_t": res.batch_closed_loop.get("switches_applied_t"),
            "plan_logs": {k: str(v) for k, v in res.plan_logs.items()},
            "plans_compared": plan_comparison(res),
        })
    else:
        summary["batch_open_loop_displacement_per_cycle_bl"] = batch
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(
        f"\nsimulated trial of {args.gait} in {args.arena}: {summary['cycles']} cycles in "
        f"{summary['wall_time_s']} s wall time"
    )
    if bag:
        print(
            f"  displacement {bag['displacement_per_cycle_bl']:+.3f} BL/cycle, speed "
            f"{bag['speed_bl_per_s']:+.4f} BL/s, {summary['contacts']} post contacts"
        )
    if res.free_ground:
        free = res.free_ground["mean_displacement_per_cycle_bl"]
        print(f"  same gait on free ground (simulated, batch): {free:+.3f} BL/cycle")
        if bag and args.arena != "free":
            gain = bag["displacement_per_cycle_bl"] - free
            print(f"  the posts {'help' if gain > 0 else 'hinder'}: {gain:+.3f} BL/cycle against free ground")
    if summary.get("ros_minus_batch_bl_per_cycle") is not None:
        what = (f"closed loop ({args.controller}, {args.planner}): {summary['decisions']} gait switches in "
                f"the ROS stack; the batch closed loop" if args.controller else "the same schedule in batch")
        n = f" ({summary['batch_closed_loop_decisions']} decisions)" if args.controller else ""
        print(f"  {what} of the same arena, seed and period ({args.batch_steps_per_cycle} steps per cycle): "
              f"{batch:+.3f} BL/cycle{n}; ROS {ros:+.3f} in the same metric (each cycle along its start "
              f"heading), ROS - batch {summary['ros_minus_batch_bl_per_cycle']:+.3f} BL/cycle")
    print(f"  bag:      {res.bag_dir}")
    print(f"  report:   {summary['report']}")
    print(f"  pictures: {Path(summary['report']).parent if summary['report'] else '-'}")
    print(f"  logs:     {res.log_dir}")
    return 0
