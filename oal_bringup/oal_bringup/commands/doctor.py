"""`oal doctor`: preflight of the lab (serial port, latency timer, servos, Motive, disk, ROS domain)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from oal_bringup.doctor import PostSpec


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "doctor",
        help="preflight: serial port, latency timer, every servo, Motive, disk, ROS domain",
        description="Check the lab set-up before trials: the serial port (present, permissions/group), the "
                    "FTDI "
        "latency timer against the driver's latency_timer_ms, every servo over dynamixel_sdk (model, "
        "firmware, voltage, temperature, error bits, angle limits), Motive (a short NatNet session: "
        "the marker set and frames with all its markers valid), free disk for bags and the ROS "
        "domain. Each finding comes with its fix. Exit 1 when a check fails.",
    )
    p.add_argument("--robot", metavar="FILE", help="robot description (default: config/robot.yaml)")
    p.add_argument(
        "--driver-params",
        metavar="FILE",
        help="the driver's params file (default: config/params/driver.yaml): port, baud, "
        "latency_timer_ms and joint overrides as the driver takes them",
    )
    p.add_argument("--port", help="serial port (overrides the robot description and params file)")
    p.add_argument(
        "--motive",
        metavar="ADDRESS",
        default="127.0.0.1",
        help="Motive PC address (the bridge's server_address; default 127.0.0.1)",
    )
    p.add_argument(
        "--command-port", type=int, default=1510, help="Motive's NatNet command port (default 1510)"
    )
    p.add_argument(
        "--local-address",
        default="127.0.0.1",
        help="this PC's address on the Motive network (the bridge's local_address)",
    )
    p.add_argument("--multicast", action="store_true", help="Motive streams multicast (default unicast)")
    p.add_argument("--multicast-group", default="239.255.42.99", help="multicast group")
    p.add_argument("--data-port", type=int, default=1511, help="multicast data port")
    p.add_argument("--marker-set", help="marker set name (default: the robot description's)")
    p.add_argument(
        "--listen", type=float, default=2.0, metavar="S", help="NatNet session length (default 2 s)"
    )
    p.add_argument("--bag-dir", default=".", metavar="DIR", help="where bags will be recorded (disk check)")
    p.add_argument("--arena", metavar="NAME",
                   help="also check that Motive sees a marker on every post of this arena where "
                   "`oal arena show NAME` puts it (unlabeled markers or rigid bodies)")
    p.add_argument("--arena-seed", type=int, default=None, metavar="K", help="seed of a random --arena")
    p.add_argument("--post-tolerance", type=float, default=0.01, metavar="M",
                   help="how far a post's marker may be from its centre, m (default 0.01)")
    p.add_argument("--up-axis", choices=("y", "z"), default="y", help="Motive's up axis (default y)")
    p.add_argument(
        "--min-free-mb",
        type=float,
        default=1024.0,
        metavar="MB",
        help="free disk needed for bags (default 1024)",
    )
    p.add_argument(
        "--skip",
        action="append",
        default=[],
        metavar="CHECK",
        help="skip a check: serial, servos, motive, disk, ros (repeatable)",
    )
    p.add_argument("--sysfs", default="/sys", help=argparse.SUPPRESS)  # tests point it at a tree of their own
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from oal_bringup.doctor import (
        FAIL,
        DoctorConfig,
        DoctorError,
        MotiveSpec,
        config_from,
        failed,
        load_driver_parameters,
        run_doctor,
    )
    from oal_description.arena import ArenaConfigError
    from oal_description.configdir import ConfigNotFoundError, config_path
    from oal_description.robot import RobotConfigError, load_robot

    def progress(text: str) -> None:
        print(f"checking {text} ...", file=sys.stderr, flush=True)

    try:
        robot = load_robot(args.robot)
        params_file = args.driver_params
        if params_file is None:
            try:
                default = config_path("params", "driver.yaml")
                params_file = default if default.is_file() else None
            except ConfigNotFoundError:
                params_file = None
        driver = load_driver_parameters(params_file)
        if args.port:
            driver["port"] = args.port
        motive = MotiveSpec(
            server_address=args.motive,
            command_port=args.command_port,
            local_address=args.local_address,
            multicast=args.multicast,
            multicast_group=args.multicast_group,
            data_port=args.data_port,
            marker_set=args.marker_set or robot.marker_set,
            marker_s_m=tuple(robot.marker_s_m),
            listen_s=args.listen,
        )
        cfg: DoctorConfig = config_from(
            robot,
            driver,
            motive,
            bag_dir=Path(args.bag_dir),
            min_free_mb=args.min_free_mb,
            sysfs=Path(args.sysfs),
            skip=frozenset(args.skip),
            posts=_post_spec(args),
        )
        findings = run_doctor(cfg, progress=progress)
    except (DoctorError, RobotConfigError, ArenaConfigError) as exc:
        print(f"oal doctor: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"ok": not failed(findings), "findings": [f.to_dict() for f in findings]}, indent=1))
    else:
        for f in findings:
            print(f"{f.status.upper():4}  {f.check}: {f.message}")
            if f.fix and f.status in (FAIL, "warn"):
                print(f"      fix: {f.fix}")
        n_fail = sum(f.status == FAIL for f in findings)
        print(
            f"{len(findings)} checks, {n_fail} failed" if n_fail else f"{len(findings)} checks, none failed"
        )
    return 1 if failed(findings) else 0


def _post_spec(args: argparse.Namespace) -> PostSpec | None:
    """The posts to look for (--arena), None without; a bad arena or tolerance is refused in one line."""
    import math

    from oal_bringup.doctor import DoctorError, PostSpec
    from oal_description.arena import load_arena

    if not args.arena:
        return None
    if not (math.isfinite(args.post_tolerance) and args.post_tolerance > 0):
        raise DoctorError(f"--post-tolerance: need a length > 0 m, got {args.post_tolerance}")
    arena = load_arena(args.arena, seed=args.arena_seed)
    return PostSpec(arena.name, tuple((float(x), float(y)) for x, y in arena.posts), args.post_tolerance,
                    args.up_axis)
