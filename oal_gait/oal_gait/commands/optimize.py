"""`oal optimize`: the lattice gait optimizer for one post (paper Sec. "Numerical Optimization")."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from oal_gait.commands.gm import add_model_options

if TYPE_CHECKING:
    from oal_gait.obstacles.reproduce import Settings


def add_model_args(p: argparse.ArgumentParser) -> None:
    """`oal gm`'s model options (the body frame is set by the contact link) and the lattice options."""
    add_model_options(p, with_frame=False)
    p.add_argument("--grid", type=int, default=40, help="lattice size n: (n+1) x (n+1) vertices (default 40)")
    p.add_argument("--theta-m", type=float, default=None,
                   help="shape-space half range theta_m in rad (default: the largest box within the "
                        "robot's joint limits)")
    p.add_argument(
        "--weight-rule",
        choices=("trapezoid", "tail"),
        default="trapezoid",
        help="arc weight: trapezoid line integral of V1 (default) or V1 at the tail vertex (the paper)",
    )


def settings_from_args(args: argparse.Namespace) -> Settings:
    from oal_gait.obstacles.reproduce import Settings

    return Settings(
        fs=args.fs,
        ground=args.ground,
        drag_ratio=args.drag_ratio,
        links=args.links,
        modes=args.modes,
        elements_per_link=args.elements,
        grid=args.grid,
        theta_m=args.theta_m,
        weight_rule=args.weight_rule,
    )


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "optimize",
        help="best gait for one post touching link i0 (lattice optimizer)",
        description="Obstacle-aided gait optimization: V1 (forward row with link i0 held laterally) and "
        "V2 (free lateral row of link i0, oriented so that moves along it keep the body on the "
        "post) on an (n+1)^2 lattice; the maximum-weight path of the DAG of moves toward higher "
        "potential of V2. Sign convention (y to the left): left post V2 = +A_y, right post "
        "V2 = -A_y, so dw . V2 > 0 presses link i0 on the post. Displacement = line integral of "
        "V1 along the path / body length (the paper's first-order objective; the exact SE(2) "
        "pose change of link i0 is reported beside it). Arc weights: trapezoid (default) or the "
        "paper's tail-vertex rule.",
    )
    p.add_argument("--i0", type=int, default=1, help="contact link, 1 = head (default 1)")
    p.add_argument(
        "--side", choices=("left", "right"), default="left", help="side of the post (default left)"
    )
    p.add_argument(
        "--algorithm",
        choices=("fast", "paper"),
        default="fast",
        help="fast: one pass in topological order, O(n^2 log n); paper: longest path from every "
        "vertex, O(n^4)",
    )
    add_model_args(p)
    p.add_argument(
        "--frame",
        choices=("contact", "com-mean", "min-perturbation"),
        default="contact",
        help="body frame of the objective: contact (the paper: V1 in link i0's frame; cycles measured by "
        "the centroid), com-mean or min-perturbation (V1, the exact cycles and the refinement's objective "
        "measured in that frame; docs/min-perturbation.md)",
    )
    p.add_argument(
        "--refine",
        action="store_true",
        help="also refine: a smooth closed Fourier gait and its contact phase, optimised on the exact "
        "closed-cycle objective with a fixed post (seeded from the lattice optimum, the ellipse "
        "family and the gait-library templates)",
    )
    p.add_argument(
        "--budget",
        type=float,
        default=55.0,
        help="time cap of --refine in seconds (the seeds are always scored; default 55); the search "
        "otherwise stops after a fixed number of evaluations, so results are reproducible",
    )
    p.add_argument("--plot", metavar="DIR", help="write the field and path figures into DIR")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from oal_gait.mechanics.balance import BalanceError
    from oal_gait.mechanics.reconstruction import GaitPath
    from oal_gait.obstacles.cycle_frames import cycle_in_frame
    from oal_gait.obstacles.frame_claims import FrameStudy
    from oal_gait.obstacles.lattice import LatticeError
    from oal_gait.obstacles.one_post import CycleError, lattice_cycle
    from oal_gait.obstacles.post_model import ContactError, max_joint_angle, path_pose_change
    from oal_gait.obstacles.reproduce import Study, robot_joint_limits

    try:
        study = (
            Study(settings_from_args(args))
            if args.frame == "contact"
            else FrameStudy(settings_from_args(args), frame=args.frame)
        )
        study.lattice  # validates grid and theta_m before any solve  # noqa: B018
        post = study.post(args.i0, args.side, algorithm=args.algorithm)
    except (ContactError, LatticeError, BalanceError, ValueError) as e:
        print(f"oal optimize: {e}", file=sys.stderr)
        return 2
    path = post.optimum.path
    body = post.fields.body_length
    limits = robot_joint_limits(study.model.chain.n_joints)
    try:
        pose = path_pose_change(study.model, args.i0, path.shapes)
        cycle, path_fraction = lattice_cycle(
            study.model, args.i0, args.side, path.shapes, joint_limit=limits, offset=study.post_offset
        )
        offset = study.offset if isinstance(study, FrameStudy) else None
        cycle = cycle_in_frame(cycle, GaitPath.polygon(path.shapes), float(body), offset)
    except (ContactError, CycleError, BalanceError, ValueError) as e:
        print(f"oal optimize: {e}", file=sys.stderr)
        return 2
    info = {
        "i0": args.i0,
        "side": args.side,
        "frame": args.frame,
        "algorithm": args.algorithm,
        "paper": {
            "score_bl": post.displacement_bl,
            "path": path.shapes.tolist(),
            "method": "the paper's lattice method: line integral of V1 along the best V2-admissible path, "
            "per body length (first order, link i0 held at the post)",
        },
        "exact_cycle": {
            **cycle.as_dict(),
            "path_fraction": path_fraction,
            "note": "the lattice path closed by the straight return stroke (constant shape speed), "
            "post met by link i0's midpoint at the path start; direct force balance with the "
            "tracked contact point, free after release; centroid displacement along its "
            "initial heading per cycle",
        },
        "max_displacement_bl": post.displacement_bl,
        "path": path.shapes.tolist(),
        "start": path.start.tolist(),
        "end": path.end.tolist(),
        "v2_nonconservative_residual": post.optimum.v2_residual,
        "arcs_against_v2_fraction": post.optimum.arc_disagreement,
        "seconds": path.seconds,
        "path_line_integral_m": path.value,
        "exact_pose_change": {
            "x_bl": float(pose[0] / body),
            "y_bl": float(pose[1] / body),
            "alpha_rad": float(pose[2]),
            "note": "link-i0 frame integrated on SE(2) along the open path with link i0 held "
            "(direct balance per step), beside the first-order line integral the "
            "optimizer maximises",
        },
        "max_joint_angle_rad": max_joint_angle(study.model.basis, path.shapes),
        "joint_limit_rad": float(limits.min()),
        "parameters": study.parameters(),
    }
    if args.refine:
        from oal_gait.obstacles.refine import default_seeds, refine, refined_info

        if not (args.budget > 0 and args.budget == args.budget):
            print(
                f"oal optimize: --budget must be a number of seconds > 0, got {args.budget}", file=sys.stderr
            )
            return 2
        try:
            lim = float(limits.min())
            ref = refine(
                study.model,
                args.i0,
                args.side,
                lim,
                default_seeds(study.model, lim, path.shapes),
                budget_s=args.budget,
                offset=study.post_offset,
                frame=offset,
            )
        except (CycleError, BalanceError, ValueError) as e:
            print(f"oal optimize: refinement: {e}", file=sys.stderr)
            return 2
        info["refined"] = refined_info(ref)
    if args.plot:
        from oal_gait.obstacles.plots import plot_post

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        info["plots"] = [str(plot_post(post, out / f"post_i0{args.i0}_{args.side}.png"))]
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(
            f"i0 = {args.i0}, {args.side} post, {args.algorithm} algorithm, grid {args.grid}, "
            f"theta_m {study.theta_m:.3f} rad, {args.ground} ground"
        )
        print(
            f"best displacement {post.displacement_bl:.4f} BL over {len(path.vertices)} vertices, "
            f"from {path.start.round(3).tolist()} to {path.end.round(3).tolist()}"
        )
        print(
            f"V2 non-conservative residual {post.optimum.v2_residual:.3f}; path search "
            f"{path.seconds * 1e3:.1f} ms"
        )
        print(
            f"paper score (V1 line integral) {post.displacement_bl:.4f} BL; exact closed cycle (path + "
            "return "
            f"stroke, tracked post): forward {cycle.forward_bl:+.4f} BL, lateral {cycle.lateral_bl:+.4f} BL, "
            "turn "
            f"{cycle.turn_rad:+.3f} rad, contact {cycle.contact_fraction:.0%} of the cycle ({cycle.end})"
        )
        if args.refine:
            r = info["refined"]
            print(
                f"refined (Fourier, {r['harmonics']} harmonics, from {r['seed']}): forward "
                f"{r['forward_bl']:+.4f} BL, "
                f"lateral {r['lateral_bl']:+.4f} BL, turn {r['turn_rad']:+.3f} rad per cycle, contact at "
                "phase "
                f"{r['contact_phase']:.3f} for {r['contact_fraction']:.0%} of the cycle; {r['seconds']:.1f} s"
            )
        for p in info.get("plots", []):
            print(f"plot: {p}")
    return 0
