"""`oal record` and the `trial_recorder` executable: run the trial recorder node."""

from __future__ import annotations

import argparse
import json
import sys

from oal_description.node_entry import NodeRun, launch
from oal_description.params import PARAMETERS_MARK, table_help

NODE_NAME = "trial_recorder"
EPILOG = f"""\
Unknown parameter keys are refused.
Exit status: 0 after SIGINT/SIGTERM (bag and sidecar closed), 1 if the bag cannot be created
or written, 2 for a bad parameter, params file, robot description or arena.

node parameters (set by the options above, or after --ros-args):
{PARAMETERS_MARK}
"""


def _parameter_help() -> str:
    from oal_tracking.trials.recorder_settings import PARAMETERS  # the bag core: imported only to print help

    return PARAMETERS.help_text()


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "record", help="record a trial into a rosbag2 (MCAP) bag (ros2 run oal_tracking trial_recorder)",
        description="Record the trial topics (joint_commands, joint_states, mocap/midline, mocap/body_pose, "
                    "gait_state, diagnostics) into <output-dir>/<name>/ as a rosbag2 MCAP bag with a "
                    "trial.yaml sidecar, plus /tf (world -> link_0) and scene/markers made from them "
                    "(parameter scene), until SIGINT/SIGTERM. Refuses an existing bag directory, an "
                    "unwritable directory or a disk short of space. Options map onto the node's "
                    "parameters; anything after --ros-args goes to ROS.",
        epilog=EPILOG, formatter_class=table_help(_parameter_help))
    p.add_argument("--output-dir", required=True, help="directory to create the bag directory in")
    p.add_argument("--name", default="", help="bag (trial) name (default: <UTC date>_<time>_trial)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="topics to record (default: all six; others as name:pkg/msg/Type)")
    p.add_argument("--flush-period", type=float, metavar="S", help="segment/flush period in s (default 1)")
    p.add_argument("--min-free-mb", type=float, metavar="MB", help="free disk space needed (default 64)")
    p.add_argument("--gait", help="gait name for the sidecar")
    p.add_argument("--arena", help="arena name or file for the sidecar")
    p.add_argument("--info", metavar="JSON", help="more sidecar entries as a JSON mapping")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None, metavar="ARG",
                   help="ROS arguments (--params-file FILE, -p name:=value, --log-level ...)")
    p.set_defaults(func=run)


def ros_argv(args: argparse.Namespace) -> list[str]:
    """The recorder's command line for these options."""
    info = json.loads(args.info) if args.info else {}
    if not isinstance(info, dict):
        raise SystemExit("oal record: error: --info must be a JSON mapping")
    if args.gait:
        info["gait"] = args.gait
    params: dict[str, str] = {"output_dir": args.output_dir, "trial_name": args.name}
    if args.topics:
        params["topics"] = "[" + ",".join(json.dumps(t) for t in args.topics) + "]"
    if args.flush_period is not None:
        params["flush_period_s"] = repr(float(args.flush_period))
    if args.min_free_mb is not None:
        params["min_free_mb"] = repr(float(args.min_free_mb))
    if args.arena:
        params["arena"] = args.arena
    if info:
        params["trial_info"] = json.dumps(info)
    argv = ["oal record", "--ros-args"]
    for k, v in params.items():
        argv += ["-p", f"{k}:={v}" if k in ("topics", "flush_period_s", "min_free_mb")
                 else f"{k}:={json.dumps(str(v))}"]
    if args.ros_args:
        argv += list(args.ros_args)
    return argv


def _load() -> NodeRun:
    from oal_tracking.trials.recorder_node import run as run_node  # rclpy and the bag I/O: after the handlers

    return run_node


def run(args: argparse.Namespace) -> int:
    return main(ros_argv(args))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the installed `trial_recorder` (ros2 run oal_tracking trial_recorder)."""
    return launch(NODE_NAME, _load, sys.argv if argv is None else argv)
