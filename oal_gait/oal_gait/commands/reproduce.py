"""`oal reproduce`: the paper's obstacle-aided-locomotion claims side by side with this model."""

from __future__ import annotations

import argparse
import json

from oal_gait.commands.optimize import add_model_args, settings_from_args


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "reproduce", help="the paper's claims (OAL displacement, templates, f_s, dense posts) vs this model",
        description="Recompute the paper's claims with this project's model and print them side by side: "
                    "best single-post displacement for i0 = 1, 2, 3, the effective-path ellipse fit, the f_s "
                    "with the largest curl norm, and the dense-post optimum of the ellipse family. Every "
                    "entry says whether it holds within a stated tolerance; model parameters are stated.")
    add_model_args(p)
    p.add_argument("--refine-evals", type=int, default=150,
                   help="Nelder-Mead evaluations of the exact-template refinement (default 150)")
    p.add_argument(
        "--frames",
        default="com-mean,min-perturbation",
        help="body frames for the paper's conclusions C1, C3 and C4 side by side (com-mean, "
        "min-perturbation; default both; docs/min-perturbation.md)",
    )
    p.add_argument(
        "--frames-refine",
        action="store_true",
        help="also refine the head-contact gait with its objective in each frame (a refinement per frame)",
    )
    p.add_argument(
        "--plot", metavar="DIR", help="also write every figure (fields, paths, templates, dense) into DIR"
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="machine-readable: a JSON list of {id, claim, paper, ours, holds, tolerance, detail, "
        "parameters}",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import sys
    from pathlib import Path

    from oal_gait.mechanics.balance import BalanceError
    from oal_gait.obstacles.frame_claims import check_frames, frame_claims, side_by_side
    from oal_gait.obstacles.lattice import LatticeError
    from oal_gait.obstacles.post_model import ContactError
    from oal_gait.obstacles.reproduce import Study, claims

    try:
        if args.refine_evals < 0:
            raise ValueError(f"--refine-evals must be >= 0, got {args.refine_evals}")
        frames = check_frames(args.frames.split(","))
        study = Study(dataclasses.replace(settings_from_args(args), refine_evals=args.refine_evals))
        rows = claims(study)
        by_frame = frame_claims(study, frames, refined=args.frames_refine)
    except (ContactError, LatticeError, BalanceError, ValueError) as e:
        print(f"oal reproduce: {e}", file=sys.stderr)
        return 2
    params = study.parameters()
    params["valid_periods"] = _valid_periods()
    if args.plot:
        from oal_gait.obstacles import plots as opt_plots

        d = Path(args.plot)
        d.mkdir(parents=True, exist_ok=True)
        posts = [study.post(i0, "left") for i0 in (1, 2, 3)]
        opt_plots.plot_post(posts[0], d / "fields_i0_1_left.png")
        opt_plots.plot_paths(posts, d / "optimal_paths_i0_123.png")
        for i0 in (1, 2, 3):
            eff = study.effective(i0)
            opt_plots.plot_effective(
                [("left", eff["left"], "tab:red"), ("right", eff["right"], "tab:blue")],
                study.template_fit(i0),
                study.theta_m,
                f"effective paths, i0 = {i0}",
                d / f"effective_i0{i0}.png",
            )
        phis, disp = study.dense_sweep()
        opt_plots.plot_dense(study.dense(), phis, disp, study.theta_m, d / "dense_posts.png")
    if args.json:
        print(json.dumps([dict(r, parameters=params) for r in rows + by_frame], indent=2))
    else:
        print(
            f"model: {params['chain']}, {params['modes']} f_s = {params['fs']}, {params['ground']} ground "
            f"(ratio {params['drag_ratio']}), theta_m = {params['theta_m_rad']:.3f} rad "
            f"({params['theta_m_source']}), lattice n = {params['grid_n']}; nothing tuned to the paper"
        )
        for r in rows:
            mark = "holds " if r["holds"] else "FAILS "
            print(f"{mark} {r['id']}: paper {r['paper']}, ours {r['ours']} ({r['tolerance']})")
        print("best lattice gait per theta_m (left post): paper's score | exact closed cycle forward, turn")
        print(f"{'theta_m':>8} {'rad':>6} {'n':>3} " + " ".join(f"{'i0=' + str(k):>27}" for k in (1, 2, 3)))
        table = study.theta_m_table()
        for tm in dict.fromkeys(r["theta_m"] for r in table):
            rs = [r for r in table if r["theta_m"] == tm]
            print(
                f"{tm!s:>8} {rs[0]['theta_m_rad']:6.3f} {rs[0]['grid_n']:3d} "
                + " ".join(
                    f"{r['paper_bl']:7.4f} | {r['exact_forward_bl']:+7.4f} {r['exact_turn_rad']:+6.2f}"
                    for r in rs
                )
            )
        print("these figures are quasi-static (rate independent); in dynamics the library's gaits hold "
              "from: " + ", ".join(f"{k} {v}" for k, v in params["valid_periods"].items()))
        print("the paper's conclusions C1, C3, C4 by body frame (docs/min-perturbation.md):")
        for line in side_by_side(by_frame):
            print("  " + line)
        if args.plot:
            print(f"figures in {args.plot}")
    return 0


def _valid_periods() -> dict[str, str]:
    """The period from which each optimized gait's quasi-static figures hold (its min_period_s)."""
    from oal_gait.gaits.library import load_gaits
    out = {}
    for g in load_gaits().values():
        if g.source.kind == "optimizer":
            if g.validity is None:
                out[g.name] = "not measured"
            elif g.min_period_s is None:
                out[g.name] = "no tested period"
            else:
                out[g.name] = f"{g.min_period_s:g} s"
    return out
