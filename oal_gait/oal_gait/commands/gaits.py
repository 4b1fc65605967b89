"""`oal gaits list|show`: the gaits of the libraries in config/gaits/ and their joint angles."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from oal_gait.gaits.library import Gait



def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("gaits", help="list the gait libraries' gaits, show one gait's joint angles",
                       description="Gait libraries (config/gaits/*.yaml): list their gaits or show one gait "
                                   "sampled over a cycle.")
    gsub = p.add_subparsers(dest="gaits_command", metavar="{list,show}")
    lp = gsub.add_parser("list", help="list the gaits (name, description, source)",
                         description="List the gaits of one library file, or of every file in config/gaits/.")
    lp.add_argument("--file", help="gait library YAML (default: every config/gaits/*.yaml)")
    lp.add_argument("--json", action="store_true", help="machine-readable output")
    lp.set_defaults(func=run_list)
    sp = gsub.add_parser(
        "show",
        help="one gait's joint angles over a cycle",
        description="Sample one gait over one cycle (uniform in phase, both ends included) and "
        "check it against the robot description's yaw joints and limits.",
    )
    sp.add_argument("name", help="gait name (see `oal gaits list`)")
    sp.add_argument("--file", help="gait library YAML (default: search every config/gaits/*.yaml)")
    sp.add_argument("--samples", type=int, default=21, help="samples over the cycle (>= 2, default 21)")
    sp.add_argument(
        "--amplitude-scale", type=float, default=1.0, help="factor on the joint angles (default 1)"
    )
    sp.add_argument("--json", action="store_true", help="machine-readable output")
    sp.set_defaults(func=run_show)


def _gait_info(g: Gait) -> dict[str, Any]:
    from oal_gait.gaits.library import TemplateShape

    shape = g.shape
    info: dict[str, Any] = {
        "name": g.name,
        "description": g.description,
        "source": {"kind": g.source.kind, "detail": g.source.detail},
        "library": g.library,
        "file": str(g.file),
        "n_yaw_joints": g.n_yaw_joints,
        "fs": g.fs,
    }
    if isinstance(shape, TemplateShape):
        info["shape"] = {
            "template": {
                "family": shape.family,
                "amplitude": shape.amplitude,
                "phi": shape.phi,
                "theta": shape.theta,
            }
        }
    else:
        info["shape"] = {"table": {"space": shape.space, "n_samples": len(shape.samples)}}
    if g.prediction is not None:
        info["prediction"] = g.prediction
    if g.evaluation is not None:
        info["evaluation"] = g.evaluation
    # the measured validity of the quasi-static prediction (issue 22); null when not measured
    info["min_period_s"] = g.min_period_s
    info["validity"] = g.validity
    return info


def run_list(args: argparse.Namespace) -> int:
    from oal_gait.gaits.library import GaitLibraryError, load_gaits

    try:
        gaits = load_gaits(args.file)
    except GaitLibraryError as exc:
        print(f"oal gaits list: {exc}", file=sys.stderr)
        return 2
    infos = [_gait_info(g) for g in gaits.values()]
    if args.json:
        print(json.dumps(infos, indent=2))
    else:
        width = max(len(i["name"]) for i in infos)
        for i in infos:
            print(f"{i['name']:<{width}}  {i['source']['kind']:<9}  {i['description']}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    import numpy as np

    from oal_description.robot import load_robot
    from oal_gait.gaits.library import GaitLibraryError, check_gait_for_robot, find_gait

    if args.samples < 2:
        print(f"oal gaits show: --samples must be >= 2, got {args.samples}", file=sys.stderr)
        return 2
    robot = load_robot()
    try:
        gait = find_gait(args.name, args.file)
        ev = gait.evaluator()
        peak = check_gait_for_robot(
            gait, robot.yaw_joint_names, robot.yaw_limits_rad(), args.amplitude_scale, ev
        )
    except GaitLibraryError as exc:
        print(f"oal gaits show: {exc}", file=sys.stderr)
        return 2
    phase = np.linspace(0.0, 1.0, args.samples)
    angles = args.amplitude_scale * ev.joint_angles(phase)
    shape = ev.shape(phase)
    out = {
        **_gait_info(gait),
        "amplitude_scale": args.amplitude_scale,
        "joint_names": list(robot.yaw_joint_names),
        "phase": phase.tolist(),
        "joint_angles_rad": angles.tolist(),
        "shape": None if shape is None else (args.amplitude_scale * shape).tolist(),
        "peak_abs_rad": peak.tolist(),
        "limit_rad": robot.yaw_limits_rad().tolist(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{gait.name}: {gait.description}  [{gait.file}]")
    if gait.prediction is not None:
        pr = gait.prediction
        print(
            f"predicted per cycle ({pr['method']}): forward {pr['forward_bl']:+.4f} BL, lateral "
            f"{pr['lateral_bl']:+.4f} BL, turn {pr['turn_rad']:+.3f} rad"
        )
    if gait.evaluation is not None:
        ev_ = gait.evaluation
        print(
            f"tested ({ev_['method']}) on {len(ev_['test_seeds'])} seeds of {ev_['arena']}: "
            f"{ev_['mean_bl']:+.4f} BL per cycle, 95 % interval "
            f"[{ev_['ci95'][0]:+.4f}, {ev_['ci95'][1]:+.4f}]"
        )
    if gait.validity is not None:
        v = gait.validity
        mp = "no tested period" if v["min_period_s"] is None else f"{v['min_period_s']:g} s"
        print(f"quasi-static motion valid from a period of {mp} ({v['table']}: {v['command']})")
    print("phase  " + " ".join(f"{n:>8}" for n in robot.yaw_joint_names))
    for p, row in zip(phase, angles, strict=True):
        print(f"{p:5.3f}  " + " ".join(f"{x:8.4f}" for x in row))
    print("peak   " + " ".join(f"{x:8.4f}" for x in peak) + "  rad")
    return 0
