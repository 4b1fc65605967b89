"""`oal launch`: run a ROS 2 XML launch file (the subset the project's files use) here."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "launch", help="run a *.launch.xml file (what ros2 launch runs) under the supervisor",
        description="Run a ROS 2 XML launch file: every <node> of it as a supervised process (own log "
                    "file, SIGINT to stop), as `ros2 launch` would. Supports the subset of the format "
                    "the project's files use (launch, arg, let, node (with on_exit), param, remap, include, "
                    "group, if/unless; $(var), $(find-pkg-share), $(env)) and refuses anything else by name. "
                    "A node with on_exit=\"shutdown\" (every node of the project's files) that exits "
                    "stops the others, as under ros2 launch; arguments follow ros2 launch's rule (an "
                    "empty name:= is refused: the files' 'no value' is a word, e.g. load_port:=none).",
        epilog="Examples:  oal launch oal_bringup sim.launch.xml\n"
               "           oal launch ros2_ws/install/oal_bringup/share/oal_bringup/launch/robot.launch.xml "
               "params:=config/params/sparse_posts_ellipse.yaml record:=false",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", nargs="+", metavar="FILE [name:=value ...]",
                   help="a launch file path, or a package and the name of one of its launch files, "
                        "then its arguments as name:=value")
    p.add_argument(
        "--log-dir",
        default=None,
        help="where each node's log goes (default: $ROS_LOG_DIR or ~/.ros/log, in oal_launch_<UTC time>)",
    )
    p.add_argument(
        "--print",
        dest="print_only",
        action="store_true",
        help="print the command line of every node and exit without starting anything",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    import shlex
    import signal
    import sys
    import threading
    import time
    from pathlib import Path

    from oal_bringup import launcher
    from oal_bringup.launch_xml import LaunchError, load_launch, parse_arguments

    env = launcher.launch_env()
    try:
        path, rest = launcher.resolve_file(args.file, env)
        nodes = load_launch(path, parse_arguments(rest), env)
    except LaunchError as exc:
        print(f"oal launch: {exc}", file=sys.stderr)
        return 2
    if args.print_only:
        for node in nodes:
            print(f"{node.name}: {shlex.join(node.cmd)}")
        return 0
    base = Path(os.environ.get("ROS_LOG_DIR") or Path.home() / ".ros" / "log")
    log_dir = (
        Path(args.log_dir)
        if args.log_dir
        else base / time.strftime("oal_launch_%Y%m%d_%H%M%S", time.gmtime())
    )
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f"[oal launch] {path}: {len(nodes)} nodes, logs in {log_dir}", flush=True)
    return launcher.run(nodes, env, log_dir, stop, out=lambda line: print(line, flush=True))
