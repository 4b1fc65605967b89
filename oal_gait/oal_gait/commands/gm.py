"""`oal gm point|gait|fields|sweep-fs`: the geometric-mechanics engine from the command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from oal_gait.mechanics.connection import Model

FRAMES_HELP = "head | tail | centre | com-mean | link:K | min-perturbation (K = 1..L, head = 1)"


def _floats(text: str, n: int, what: str) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: not a number in {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what}: values must be finite, got {text!r}")
    return vals


def _pair(text: str) -> list[float]:
    return _floats(text, 2, "W1,W2")


def _ellipse(text: str) -> list[float]:
    return _floats(text, 3, "A,PHI,THETA")


def _float_list(text: str) -> list[float]:
    return _floats(text, len(text.split(",")), "list")


def add_model_options(p: argparse.ArgumentParser, with_frame: bool = True) -> None:
    """The model options every geometric-mechanics command shares (also `oal optimize`, whose
    body frame is set by the contact link, hence ``with_frame=False``)."""
    g = p.add_argument_group("model")
    g.add_argument(
        "--links", type=int, help="equal links of total length 1 (default: the robot of config/robot.yaml)"
    )
    g.add_argument(
        "--modes",
        choices=("serpenoid", "identity"),
        default="serpenoid",
        help="shape modes: the paper's serpenoid basis over the joints, or identity (r = w, 3 links only)",
    )
    g.add_argument(
        "--fs", type=float, default=0.5, help="spatial frequency f_s of the serpenoid basis (default 0.5)"
    )
    g.add_argument(
        "--ground",
        choices=("viscous", "coulomb"),
        default="coulomb",
        help="resistive force model: linear drag or dry (regularised) Coulomb friction (default)",
    )
    g.add_argument(
        "--drag-ratio", type=float, default=1.0, help="anisotropy K = c_n/c_t or mu_n/mu_t (default 1)"
    )
    if with_frame:
        g.add_argument(
            "--frame",
            default="com-mean",
            help=f"body frame: {FRAMES_HELP} (default com-mean); min-perturbation: Hatton & Choset's "
            "minimum perturbation coordinates (docs/min-perturbation.md)",
        )
        g.add_argument(
            "--mp-grid", type=int, default=21,
            help="min-perturbation frame: grid points per axis of its construction (default 21)",
        )
        g.add_argument(
            "--mp-range", type=float,
            help="min-perturbation frame: half range of its square grid (rad; default the robot's smallest "
            "yaw joint limit, pi/2 for --links)",
        )
    g.add_argument("--elements", type=int, default=10, help="RFT elements per link (default 10)")


def _model_options(p: argparse.ArgumentParser) -> None:
    add_model_options(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "gm",
        help="geometric mechanics: local connection, height functions, gaits, f_s study",
        description="Geometric mechanics of the planar chain on the ground (resistive force theory): "
        "local connection A(w), height functions (curl, Lie bracket, DA), gait "
        "displacement and the paper's f_s study.",
    )
    gsub = p.add_subparsers(dest="gm_command", metavar="{point,gait,fields,sweep-fs,frame-compare}")

    pp = gsub.add_parser(
        "point",
        help="A, curl, bracket and DA at one shape",
        description="Local connection A (rows x, y, theta; columns w1, w2) and the height "
        "functions curl = dA2/dw1 - dA1/dw2, bracket [A1, A2] and DA at one shape.",
    )
    _model_options(pp)
    pp.add_argument("--at", type=_pair, default=[0.0, 0.0], metavar="W1,W2", help="shape (rad, default 0,0)")
    pp.set_defaults(func=run_point)

    gp = gsub.add_parser(
        "gait",
        help="net displacement of a gait: exact, linearised, curl and DA estimates",
        description="Net displacement (x, y, theta) of the body frame over one cycle of a closed "
        "shape-space gait: exact (SE(2) reconstruction with the force balance solved "
        "for the actual shape velocity at every step) beside the linearised one "
        "(xi = A(w) w_dot, the paper's model; equal to exact on viscous ground) and "
        "the curl and DA area estimates.",
    )
    _model_options(gp)
    shape = gp.add_mutually_exclusive_group(required=True)
    shape.add_argument(
        "--circle", type=float, metavar="R", help="counter-clockwise circle of radius R about 0"
    )
    shape.add_argument(
        "--ellipse",
        type=_ellipse,
        metavar="A,PHI,THETA",
        help="ellipse family w1 = A sin t, w2 = A sin(t + PHI), long axis at THETA (pi/4 = paper)",
    )
    gp.add_argument("--steps", type=int, default=256, help="integration steps per cycle (default 256)")
    gp.set_defaults(func=run_gait)

    fp = gsub.add_parser(
        "fields",
        help="grids, plots and an .npz of every field",
        description="Compute the connection and height functions on a square grid and write "
        "PNG plots and fields.npz into --out.",
    )
    _model_options(fp)
    fp.add_argument("--out", required=True, help="output directory")
    fp.add_argument("--n", type=int, default=51, help="grid points per axis (>= 2, default 51)")
    fp.add_argument(
        "--range",
        type=float,
        dest="w_range",
        help="half range of the square shape space (rad; default the robot's yaw joint limit, pi/2)",
    )
    fp.set_defaults(func=run_fields)

    sp = gsub.add_parser(
        "sweep-fs",
        help="the paper's f_s study: curl norm and parallel-walls forward integral",
        description="For each f_s: Frobenius (L2) norm of the forward-row curl over shape space, "
        "and the exact forward displacement per cycle between parallel walls (y and theta "
        "held at zero) of the travelling-wave gait; and the f_s where each peaks.",
    )
    _model_options(sp)
    sp.add_argument(
        "--fs-values", type=_float_list, metavar="F1,F2,...", help="f_s values (default 0.1, 0.2, ..., 2.0)"
    )
    sp.add_argument("--n", type=int, default=31, help="grid points per axis (default 31)")
    sp.add_argument("--range", type=float, dest="w_range", help="half range of the shape space (rad)")
    sp.add_argument(
        "--amplitude", type=float, help="travelling-wave gait radius (rad; default half the range)"
    )
    sp.add_argument("--plot", help="also write the f_s curves to this PNG")
    sp.set_defaults(func=run_sweep)

    cp = gsub.add_parser(
        "frame-compare",
        help="the gait library in two body frames: exact motion vs the corrected body-velocity integral",
        description="For every shape-space gait of config/gaits/*.yaml (the robot of config/robot.yaml, "
        "each gait's own f_s), in each frame: the exact net motion per cycle, the linearised one "
        "(A(w) w_dot) and the area integral of DA = curl + [A1, A2] (the Lie-bracket corrected "
        "body-velocity integral), with the estimate's errors; and a summary per frame.",
    )
    cp.add_argument("--ground", choices=("viscous", "coulomb"), default="coulomb",
                    help="resistive force model (default coulomb)")
    cp.add_argument("--drag-ratio", type=float, default=1.0, help="anisotropy K (default 1)")
    cp.add_argument("--frames", default="com-mean,min-perturbation",
                    help=f"comma-separated frames to compare ({FRAMES_HELP}; default "
                    "com-mean,min-perturbation)")
    cp.add_argument("--gaits", help="comma-separated gait names (default: every gait of the library)")
    cp.add_argument("--steps", type=int, default=256, help="integration steps per cycle (default 256)")
    cp.add_argument("--n-t", type=int, default=96, help="area-integral phase samples (default 96)")
    cp.add_argument("--n-s", type=int, default=6, help="area-integral radial Gauss points (default 6)")
    cp.add_argument("--mp-grid", type=int, default=21,
                    help="min-perturbation grid points per axis (default 21)")
    cp.add_argument("--mp-range", type=float, help="min-perturbation grid half range (rad)")
    cp.add_argument("--json", action="store_true", help="machine-readable output")
    cp.set_defaults(func=run_frame_compare)


def _build_model(args: argparse.Namespace) -> Model:
    from oal_gait.mechanics.connection import Model

    return Model.build(
        links=args.links,
        modes=args.modes,
        fs=args.fs,
        ground=args.ground,
        drag_ratio=args.drag_ratio,
        frame=args.frame,
        elements_per_link=args.elements,
        mp_grid=args.mp_grid,
        mp_range=args.mp_range,
    )


def _model_info(args: argparse.Namespace, model: Model) -> dict[str, Any]:
    return {
        "links": model.chain.link_lengths.tolist(),
        "modes": args.modes,
        "fs": args.fs,
        "ground": args.ground,
        "drag_ratio": args.drag_ratio,
        "frame": model.frame,
        "elements_per_link": model.chain.elements_per_link,
        **(
            {"mp_grid": model.mp_grid, "mp_range": model.mp_range}
            if model.frame == "min-perturbation"
            else {}
        ),
    }


def _fail(cmd: str, exc: Exception) -> int:
    print(f"oal gm {cmd}: error: {exc}", file=sys.stderr)
    return 2


def _errors() -> tuple[type[Exception], ...]:
    from oal_gait.mechanics.balance import BalanceError
    from oal_gait.mechanics.reconstruction import GaitError

    return (ValueError, BalanceError, GaitError)


def run_point(args: argparse.Namespace) -> int:
    import numpy as np

    from oal_gait.mechanics.height import height_at

    try:
        model = _build_model(args)
        hp = height_at(model, np.array(args.at))
    except _errors() as exc:
        return _fail("point", exc)
    out = {
        "at": args.at,
        "A": hp.A.tolist(),
        "curl": hp.curl.tolist(),
        "bracket": hp.bracket.tolist(),
        "DA": hp.DA.tolist(),
        "model": _model_info(args, model),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"shape w = ({args.at[0]:g}, {args.at[1]:g}), frame {model.frame}, ground {args.ground}")
        for i, row in enumerate(("x", "y", "theta")):
            print(
                f"  {row:>5}: A = [{hp.A[i, 0]:+.5f}, {hp.A[i, 1]:+.5f}]  curl {hp.curl[i]:+.5f}  "
                f"bracket {hp.bracket[i]:+.5f}  DA {hp.DA[i]:+.5f}"
            )
    return 0


def run_gait(args: argparse.Namespace) -> int:
    from oal_gait.mechanics.reconstruction import GaitPath, evaluate_gait

    try:
        model = _build_model(args)
        path = GaitPath.circle(args.circle) if args.circle is not None else GaitPath.ellipse(*args.ellipse)
        est = evaluate_gait(model, path, n_steps=args.steps)
    except _errors() as exc:
        return _fail("gait", exc)
    bl = model.chain.body_length
    out = {
        "exact": est.exact.tolist(),
        "linearised": est.linearised.tolist(),
        "linearised_error": (est.linearised - est.exact).tolist(),
        "curl_estimate": est.curl_estimate.tolist(),
        "DA_estimate": est.DA_estimate.tolist(),
        "line_integral": est.line_integral.tolist(),
        "body_length": bl,
        "path": path.label,
        "steps": args.steps,
        "note": "exact: force balance solved for the actual shape velocity at every step; linearised: "
        "xi = A(w) w_dot (the paper's model); linearised_error = linearised - exact",
        "model": _model_info(args, model),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{path.label}, frame {model.frame}, ground {args.ground} (per cycle; body length {bl:.3f} m)")
        for name in ("exact", "linearised", "curl_estimate", "DA_estimate"):
            v = out[name]
            print(
                f"  {name:>13}: x {v[0]:+.5f} m ({v[0] / bl:+.4f} BL)  y {v[1]:+.5f} m  theta {v[2]:+.5f} rad"
            )
    return 0


def run_fields(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from oal_gait.mechanics import plots as gm_plots
    from oal_gait.mechanics.connection import connection_grid, symmetric_axis
    from oal_gait.mechanics.fs_study import default_w_max
    from oal_gait.mechanics.height import heights_from_grid
    from oal_gait.mechanics.reconstruction import GaitPath

    try:
        model = _build_model(args)
        w_max = default_w_max(args.links) if args.w_range is None else args.w_range
        axis = symmetric_axis(w_max, args.n, "--n/--range")
        grid = connection_grid(model, axis, axis)
        hg = heights_from_grid(grid)
        walls = heights_from_grid(connection_grid(model, axis, axis, fixed=("y", "theta")))
    except _errors() as exc:
        return _fail("fields", exc)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"{args.ground}, frame {model.frame}, modes {args.modes}" + (
        f" f_s={args.fs:g}" if args.modes == "serpenoid" else ""
    )
    gait = GaitPath.ellipse(0.5 * w_max, math.pi / 2).samples(200)
    files = [
        gm_plots.plot_connection_fields(grid, out / "connection_fields.png", f"Local connection ({tag})"),
        gm_plots.plot_height_functions(hg, out / "height_functions.png", f"Height functions ({tag})"),
        gm_plots.plot_gait_over_height(
            hg, gait, out / "gait_over_DA_x.png", "x", "DA", f"travelling wave over DA^x ({tag})"
        ),
        gm_plots.plot_height_functions(
            walls,
            out / "height_functions_walls.png",
            f"Height functions between parallel walls, y and theta fixed ({tag})",
        ),
    ]
    npz = out / "fields.npz"
    np.savez_compressed(
        npz,
        w1=hg.w1,
        w2=hg.w2,
        A=hg.A,
        curl=hg.curl,
        bracket=hg.bracket,
        DA=hg.DA,
        A_walls=walls.A,
        curl_walls=walls.curl,
        link_lengths=model.chain.link_lengths,
        basis=model.basis,
    )
    files.append(npz)
    info = {
        "out": str(out),
        "files": [str(f) for f in files],
        "n": args.n,
        "range": w_max,
        "model": _model_info(args, model),
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"wrote {len(files)} files to {out}: " + ", ".join(f.name for f in files))
    return 0


def run_sweep(args: argparse.Namespace) -> int:
    import numpy as np

    from oal_gait.mechanics.fs_study import sweep_fs

    values = args.fs_values if args.fs_values is not None else list(np.round(np.arange(1, 21) * 0.1, 10))
    if args.modes != "serpenoid":
        return _fail("sweep-fs", ValueError("the f_s study needs --modes serpenoid"))
    try:
        sweep = sweep_fs(
            values,
            links=args.links,
            ground=args.ground,
            drag_ratio=args.drag_ratio,
            frame=args.frame,
            n_grid=args.n,
            w_max=args.w_range,
            amplitude=args.amplitude,
            mp_grid=args.mp_grid,
            mp_range=args.mp_range,
        )
    except _errors() as exc:
        return _fail("sweep-fs", exc)
    out = sweep.as_dict()
    if args.plot:
        from oal_gait.mechanics import plots as gm_plots

        out["plot"] = str(gm_plots.plot_fs_curve(sweep, args.plot))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{'f_s':>6} {'||curl A^x||':>14} {'walls exact (BL/cycle)':>23} {'linearised':>11}")
        for p in sweep.points:
            print(
                f"{p.fs:6.3g} {p.curl_frobenius:14.5f} {p.walls_forward_integral:+23.5f} "
                f"{p.walls_linearised:+11.5f}"
            )
        print(
            f"peak curl norm at f_s = {sweep.peak_curl_fs:g}; largest |walls forward integral| at "
            f"f_s = {sweep.peak_walls_fs:g} ({sweep.peak_walls_value:+.4f} BL/cycle)"
        )
    return 0


def run_frame_compare(args: argparse.Namespace) -> int:
    from oal_gait.mechanics.frame_compare import compare_frames, library_gaits, summary

    frames = [f.strip() for f in args.frames.split(",") if f.strip()]
    names = [g.strip() for g in args.gaits.split(",") if g.strip()] if args.gaits else None
    try:
        rows = compare_frames(
            library_gaits(names),
            ground=args.ground,
            drag_ratio=args.drag_ratio,
            frames=frames,
            n_steps=args.steps,
            n_t=args.n_t,
            n_s=args.n_s,
            mp_grid=args.mp_grid,
            mp_range=args.mp_range,
        )
    except _errors() as exc:  # GaitLibraryError is a ValueError
        return _fail("frame-compare", exc)
    sm = summary(rows)
    out: dict[str, Any] = {
        "rows": [r.as_dict() for r in rows],
        "summary": sm,
        "settings": {"ground": args.ground, "drag_ratio": args.drag_ratio, "frames": frames,
                     "steps": args.steps, "n_t": args.n_t, "n_s": args.n_s, "mp_grid": args.mp_grid,
                     "mp_range": args.mp_range,
                     "units": "x, y in body lengths per cycle, theta in rad per cycle"},
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.ground} ground; per cycle: x, y in BL, theta in rad; "
          "error = |DA estimate - motion| (xy, BL)")
    print(f"{'gait':<28} {'frame':<17} {'exact x,y,th':>26} {'linearised x,y,th':>26} "
          f"{'DA estimate x,y,th':>26} {'err/exact':>9} {'err/lin':>8}")
    for r in rows:
        d = r.as_dict()

        def trio(v: list[float]) -> str:
            return f"{v[0]:+.4f},{v[1]:+.4f},{v[2]:+.3f}"

        print(f"{r.gait:<28} {r.frame:<17} {trio(d['exact']):>26} {trio(d['linearised']):>26} "
              f"{trio(d['DA_estimate']):>26} {d['DA_error_vs_exact']['xy_bl']:9.4f} "
              f"{d['DA_error_vs_linearised']['xy_bl']:8.4f}")
    for ref in ("exact", "linearised"):
        errs = sm[f"DA_error_vs_{ref}"]
        print(f"mean DA error vs {ref}: " + "; ".join(
            f"{f} {e['mean_xy_bl']:.4f} BL, {e['mean_theta_rad']:.4f} rad" for f, e in errs.items())
            + f"; closest in xy: {sm[f'closest_xy_vs_{ref}']}")
    return 0
