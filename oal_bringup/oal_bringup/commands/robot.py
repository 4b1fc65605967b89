"""`oal robot`: print the robot description every package reads; `oal robot urdf`: its URDF.

Here, at the top, because the URDF's joint limits are the driver's (its angle-limit ticks), and the
description package imports nothing of the driver.
"""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("robot", help="show the robot description (config/robot.yaml)",
                       description="Show the validated robot description: joints, planar links, markers.")
    p.add_argument("--file", help="robot description YAML (default: config/robot.yaml)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)
    sub_robot = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    u = sub_robot.add_parser(
        "urdf",
        help="write the URDF generated from the robot description",
        description="Generate the URDF (links, revolute joints joint_1..joint_N, limits, "
        "masses) from the robot description; robot_state_publisher takes it "
        "as robot_description.",
    )
    u.add_argument("--file", dest="urdf_file", help="robot description YAML (default: config/robot.yaml)")
    u.add_argument("-o", "--output", help="write to this file (default: standard output)")
    u.set_defaults(func=run_urdf)


def run_urdf(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from oal_description.robot import RobotConfigError, load_robot
    from oal_description.urdf import robot_urdf
    from oal_driver.bus import enforced_limits_rad

    try:
        robot = load_robot(args.urdf_file or args.file)
        text = robot_urdf(robot, enforced_limits_rad(robot))
    except RobotConfigError as exc:
        print(f"oal robot urdf: {exc}", file=sys.stderr)
        return 2
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        print(f"oal robot urdf: cannot write {args.output}: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    from oal_description.robot import load_robot

    robot = load_robot(args.file)
    info = {
        "name": robot.name,
        "source": str(robot.source),
        "body_length_m": robot.body_length_m,
        "joints": [
            {
                "name": j.name,
                "axis": j.axis,
                "servo_id": j.servo_id,
                "direction": j.direction,
                "offset_ticks": j.offset_ticks,
                "limit_rad": j.limit_rad,
                "s_m": j.s_m,
            }
            for j in robot.joints
        ],
        "planar_link_lengths_m": robot.planar_link_lengths().tolist(),
        "marker_s_m": list(robot.marker_s_m),
        "bus": {"port": robot.port, "baud": robot.baud},
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        yaw = ", ".join(robot.yaw_joint_names)
        print(
            f"{robot.name}: {len(robot.joints)} joints ({yaw} yaw), body length {robot.body_length_m:.3f} m"
        )
        print("planar links (m): " + ", ".join(f"{x:.3f}" for x in info["planar_link_lengths_m"]))
        print(f"{len(robot.marker_s_m)} markers, bus {robot.port} @ {robot.baud} baud  [{robot.source}]")
    return 0
