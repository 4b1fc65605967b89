"""`oal arena show NAME`: a named arena's posts and start pose in the lab frame; its 1:1 floor template."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "arena", help="set up an arena in the lab: post centres (m), start pose, a 1:1 floor template",
        description="Arenas of config/arenas/ as the lab places them: everything in the mocap world "
                    "frame (x forward, y left, z up, metres; Motive's own axes beside them).")
    sub_arena = p.add_subparsers(dest="arena_command", metavar="SUBCOMMAND", required=True)
    s = sub_arena.add_parser(
        "show", help="post centres and radius (m), the start pose and a printable 1:1 template",
        description="Print a named arena's post centres and radius in metres in the mocap world frame, "
                    "the start pose of the robot (centre and heading of the straight body) and where "
                    "each post is in Motive's axes; --svg/--pdf write a 1:1 floor template (posts, "
                    "origin and axes, start pose and heading, a scale bar to check the print).")
    s.add_argument("name", help="arena name (config/arenas) or file")
    s.add_argument("--seed", type=int, default=None, help="seed of a random arena (default: the file's)")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    s.add_argument("--up-axis", choices=("y", "z"), default="y",
                   help="Motive's up axis for the Motive coordinates (default y, Motive's default)")
    out = s.add_mutually_exclusive_group()
    out.add_argument("--svg", metavar="FILE", help="write the 1:1 floor template as SVG (mm)")
    out.add_argument("--pdf", metavar="FILE", help="write the 1:1 floor template as a one-page PDF")
    s.set_defaults(func=run_show)


def run_show(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    import numpy as np

    from oal_description.arena import ArenaConfigError, load_arena
    from oal_description.arena_template import arena_table, template_svg
    from oal_description.robot import RobotConfigError, load_robot
    from oal_tracking.arena_pdf import template_pdf
    from oal_tracking.frames import ros_to_motive

    try:
        robot = load_robot()
        arena = load_arena(args.name, robot=robot, seed=args.seed)
    except (ArenaConfigError, RobotConfigError) as exc:
        print(f"oal arena show: {exc}", file=sys.stderr)
        return 2
    table = arena_table(arena, robot.body_length_m)
    motive = ros_to_motive(np.column_stack([arena.posts, np.zeros(arena.n_posts)]), args.up_axis)
    for row, m in zip(table["posts"], motive, strict=True):
        row["motive"] = [float(v) for v in m]
    sx, sy, sh = arena.start_pose
    table["start"]["motive"] = [float(v) for v in ros_to_motive(np.array([sx, sy, 0.0]), args.up_axis)]
    table["motive_up_axis"] = args.up_axis
    written = None
    try:
        if args.svg:
            Path(args.svg).write_text(template_svg(arena, robot.body_length_m))
            written = args.svg
        elif args.pdf:
            template_pdf(arena, robot.body_length_m, args.pdf)
            written = args.pdf
    except OSError as exc:
        print(f"oal arena show: cannot write {args.svg or args.pdf}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    if written:
        table["template"] = str(written)
    if args.json:
        print(json.dumps(table))
        return 0
    axes = "x, z (height y)" if args.up_axis == "y" else "x, y (height z)"
    print(f"arena {arena.name} (seed {arena.seed}): {arena.n_posts} posts of radius "
          f"{arena.post_radius_m:.4f} m (diameter {2000 * arena.post_radius_m:.1f} mm), "
          f"{arena.n_walls} walls; frame: {table['frame']}")
    tail, head = table["start"]["tail"], table["start"]["head"]
    print(f"start pose: centre ({sx:.3f}, {sy:.3f}) m, heading {math.degrees(sh):.1f} deg "
          f"(the straight robot from tail ({tail[0]:.3f}, {tail[1]:.3f}) "
          f"to head ({head[0]:.3f}, {head[1]:.3f}))")
    if arena.n_posts:
        print(f"{'post':>4}  {'x (m)':>8}  {'y (m)':>8}   Motive {axes}")
        for row in table["posts"]:
            m = row["motive"]
            pair = (m[0], m[2]) if args.up_axis == "y" else (m[0], m[1])
            print(f"{row['id']:>4}  {row['x']:8.3f}  {row['y']:8.3f}   {pair[0]:8.3f}  {pair[1]:8.3f}")
    for k, seg in enumerate(table["walls"]):
        print(f"wall {k + 1}: ({seg[0][0]:.3f}, {seg[0][1]:.3f}) -> ({seg[1][0]:.3f}, {seg[1][1]:.3f}) m")
    if written:
        print(f"wrote the 1:1 template {written}: print at 100 % and check its scale bar")
    return 0
