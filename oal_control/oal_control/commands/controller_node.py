"""`oal controller-node` and the `controller` executable: run the closed-loop controller node."""

from __future__ import annotations

import argparse
import sys

from oal_description.node_entry import NodeRun, launch
from oal_description.params import PARAMETERS_MARK, table_help

NODE_NAME = "controller"
EPILOG = f"""\
Everything after --ros-args goes to ROS, e.g.
  oal controller-node --ros-args -p mode:=lab -p post_map_file:=sparse_posts -p post_map_seed:=3
Exit status: 0 after SIGINT/SIGTERM, 2 for a bad parameter, post map or robot description.

parameters:
{PARAMETERS_MARK}
"""


def _parameter_help() -> str:
    from oal_control.controller_settings import PARAMETERS

    return PARAMETERS.help_text()


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "controller-node", help="run the closed-loop controller ROS 2 node (ros2 run oal_control controller)",
        description="Run the controller node: perception in, gait switches and compliance out, "
                    "controller/decisions and diagnostics published.",
        epilog=EPILOG, formatter_class=table_help(_parameter_help))
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None, metavar="ARG",
                   help="ROS arguments (--params-file FILE, -p name:=value, -r remaps, --log-level ...)")
    p.set_defaults(func=run)


def _load() -> NodeRun:
    from oal_control.controller_node import run as run_node  # rclpy: after the stop handlers

    return run_node


def run(args: argparse.Namespace) -> int:
    argv = ["oal controller-node"]
    if args.ros_args is not None:
        argv += ["--ros-args", *args.ros_args]
    return main(argv)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the installed `controller` (ros2 run oal_control controller)."""
    return launch(NODE_NAME, _load, sys.argv if argv is None else argv)
