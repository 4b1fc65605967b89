"""`oal sim`: a batch trial of a gait in an arena on the simulator, with plots, animation and CSVs."""

from __future__ import annotations

import argparse
import json

GROUNDS = ("coulomb", "viscous")


def _servo_kind(text: str) -> str:
    """--servo: ax12a | rigid | stiff | preset:NAME (a preset of config/compliance.yaml)."""
    from oal_description.compliance import PRESET_PREFIX, ComplianceError, load_presets

    if text in ("ax12a", "rigid", "stiff"):
        return text
    if text.startswith(PRESET_PREFIX):
        try:
            load_presets().get(text[len(PRESET_PREFIX):])
        except ComplianceError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: expected ax12a, rigid, stiff or preset:NAME")

def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "sim", help="simulate a gait in an arena (batch, no ROS): plots, GIF, CSVs",
        description="Run a gait of the gait library directly on the quasi-static simulator "
                    "(oal_sim.world) in an arena of config/arenas, and write the body pose, link "
                    "poses, contacts and markers (CSV), a summary (JSON), a picture, time series "
                    "and an animated GIF into --out.")
    p.add_argument("--gait", help="gait name in the gait library (oal gaits list); with --controller the "
                                   "gait it starts on (default: its open-loop gait)")
    p.add_argument("--gait-file", help="gait library file (default: every config/gaits/*.yaml)")
    p.add_argument("--arena", help="arena name in config/arenas or a YAML path (or use --post-at)")
    p.add_argument("--post-at", metavar="I0:SIDE[:PHASE]",
                   help="instead of an arena: one post touching link I0 (1 = head) on SIDE (left|right) when "
                        "the gait is at PHASE (fraction of the cycle in [0, 1); default: the gait's stored "
                        "contact phase, else 0); the trial starts in that shape with no ramp")
    p.add_argument(
        "--post-radius",
        type=float,
        default=None,
        help="radius (m) of the --post-at post (default 0.03 BL, as config/arenas/single_post.yaml)",
    )
    p.add_argument(
        "--servo",
        type=_servo_kind,
        default="ax12a",
        help="joint model: ax12a = robot.yaml's servos (torque limit, compliance, speed; default), "
        "rigid = the same torque limit without compliance, stiff = the prescribed shape, "
        "preset:NAME = the AX-12A compliance registers of a preset in config/compliance.yaml "
        "(e.g. preset:compliant with travelling_wave: the 'mechanical intelligence' baseline)",
    )
    p.add_argument("--compliance", type=float, default=None,
                   help="contact compliance in m/N (default 1e-5; quasistatic engine)")
    p.add_argument("--engine", default="quasistatic",
                   help="quasistatic (no inertia, oal_sim.world; default) or mujoco (the dynamic engine, "
                        "oal_sim.mujoco_world: mass, inertia, AX-12A servos; docs/mujoco.md)")
    p.add_argument("--seed", type=int, help="random arena seed (default: the file's)")
    p.add_argument("--cycles", type=int, default=3, help="gait cycles after the ramp (default 3)")
    p.add_argument("--period", type=float, default=None,
                   help="gait period in s (default: the gait's valid period, its measured min_period_s, at "
                        "least 4 s; `oal gaits show NAME`)")
    p.add_argument(
        "--ramp",
        type=float,
        default=None,
        help="ramp-in time in s from the straight pose (default: half a period)",
    )
    p.add_argument("--amplitude-scale", type=float, default=1.0, help="amplitude factor (default 1)")
    p.add_argument("--ground", choices=GROUNDS, default="coulomb", help="ground model (default coulomb)")
    p.add_argument(
        "--drag-ratio",
        type=float,
        default=None,
        help="normal/tangential coefficient ratio (default: robot.yaml's mu_n / mu_t)",
    )
    p.add_argument(
        "--steps-per-cycle",
        type=int,
        default=100,
        help="simulation steps per cycle (default 100: 1e-5 BL of the exact free-ground motion)",
    )
    p.add_argument("--mocap-hz", type=float, default=120.0, help="marker output rate (default 120)")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--no-animation", action="store_true", help="skip the GIF (faster)")
    p.add_argument("--gif-frames", type=int, default=150, help="frames of the GIF (default 150)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--controller", metavar="MODE", default=None,
                   help="closed loop (oal_sim.closed_loop): MODE lab (post map + marker midline) or "
                        "proprioceptive (servo positions and present load); the summary lists its decisions")
    p.add_argument("--post-map", default=None,
                   help="lab mode: the measured post map (arena file); default: the arena's own posts")
    p.add_argument("--mocap-noise", type=float, default=0.0,
                   help="lab mode: marker noise sd in m (default 0)")
    p.add_argument("--atlas", default=None, help="controller atlas file (default config/control/atlas.json)")
    p.add_argument("--planner", choices=("atlas", "lookahead"), default=None,
                   help="with --controller: atlas (one-post table, the default) or lookahead (every "
                        "candidate gait simulated from the perceived state, oal_sim.lookahead)")
    p.add_argument("--start-phase", type=float, default=None,
                   help="with --controller and --arena: the gait phase (fraction of a cycle) the ramp "
                        "leads into (default 0)")
    p.set_defaults(func=run)


def _positive(name: str, v: float) -> None:
    import math

    if not (math.isfinite(v) and v > 0):
        raise SystemExit(f"oal sim: {name} must be a finite number > 0, got {v}")


def run(args: argparse.Namespace) -> int:
    import csv
    import time
    from pathlib import Path

    import numpy as np

    from oal_description.arena import ArenaConfigError, load_arena, save_arena
    from oal_description.robot import load_robot
    from oal_gait.gaits.library import GaitLibraryError, check_gait_for_robot, find_gait
    from oal_gait.mechanics.rft import CoulombFriction, ground_from_name
    from oal_sim.closed_loop import ClosedLoopError, closed_loop_trial
    from oal_sim.engines import EngineError, check_engine_args
    from oal_sim.plots import animate_trial, plot_timeseries, plot_trial
    from oal_sim.post_at import PostAtError, contact_phase, parse_post_at, post_at_arena
    from oal_sim.world import DEFAULT_COMPLIANCE_M_PER_N, ShapeDrive, World, WorldError, simulate_gait

    try:
        check_engine_args(args.engine, ground=args.ground, servo=args.servo, compliance=args.compliance,
                          drag_ratio=args.drag_ratio)
    except EngineError as exc:
        raise SystemExit(f"oal sim: {exc}") from None
    for name in ("amplitude_scale", "mocap_hz"):
        _positive("--" + name.replace("_", "-"), getattr(args, name))
    for name in ("drag_ratio", "post_radius"):
        if getattr(args, name) is not None:
            _positive("--" + name.replace("_", "-"), getattr(args, name))
    if args.compliance is not None and not (np.isfinite(args.compliance) and args.compliance >= 0):
        raise SystemExit(f"oal sim: --compliance must be a finite number >= 0 (m/N), got {args.compliance}")
    if (args.arena is None) == (args.post_at is None):
        raise SystemExit("oal sim: give exactly one of --arena and --post-at")
    if args.cycles < 1:
        raise SystemExit(f"oal sim: --cycles must be >= 1, got {args.cycles}")
    if args.controller is not None:
        from oal_control.controller import MODES

        if args.controller not in MODES:
            raise SystemExit(
                f"oal sim: --controller must be one of {', '.join(MODES)}, got {args.controller!r}")
        if args.ramp is not None:
            raise SystemExit("oal sim: --controller ramps in over half a period (or starts in shape with "
                             "--post-at): no --ramp")
        if args.engine != "quasistatic":
            raise SystemExit("oal sim: --controller runs on the quasistatic engine only (not --engine "
                             f"{args.engine})")
        if args.servo != "ax12a" or args.amplitude_scale != 1.0 or args.ground != "coulomb":
            raise SystemExit("oal sim: --controller runs the ax12a servos on coulomb ground at amplitude 1")
    elif args.gait is None:
        raise SystemExit("oal sim: --gait is required (or --controller MODE)")
    if args.start_phase is not None and (args.controller is None or args.post_at is not None
                                         or not 0.0 <= args.start_phase < 1.0):
        raise SystemExit("oal sim: --start-phase needs --controller and --arena and a value in [0, 1)")
    robot = load_robot()
    if args.gait is None:
        from oal_control.controller import DecisionSettings

        args.gait = DecisionSettings().open_loop_gait
    try:
        gait = find_gait(args.gait, args.gait_file)
        check_gait_for_robot(gait, robot.yaw_joint_names, robot.yaw_limits_rad(), args.amplitude_scale)
        phase = 0.0
        if args.post_at is not None:
            if args.ramp not in (None, 0.0):
                raise SystemExit("oal sim: --post-at starts in the gait's shape: no --ramp")
            post = parse_post_at(args.post_at, len(robot.yaw_joints) + 1)
            phase = contact_phase(post, gait.prediction)
            r_start = args.amplitude_scale * gait.evaluator().joint_angles(phase)
            arena = post_at_arena(robot, post, r_start, args.post_radius)
        else:
            arena = load_arena(args.arena, robot, seed=args.seed)
    except (GaitLibraryError, ArenaConfigError, PostAtError) as exc:
        raise SystemExit(f"oal sim: {exc}") from None
    from oal_gait.gaits.min_period import default_period

    if args.period is None:
        args.period, period_source = default_period(gait)
    else:
        _positive("--period", args.period)
        period_source = f"period {args.period:g} s (given)"
        mp = gait.min_period_s
        if mp is not None and args.period < mp - 1e-9:
            period_source += f"; below the gait's min_period_s {mp:g} s, where quasi-static motion holds"
    ramp = (0.0 if args.post_at else 0.5 * args.period) if args.ramp is None else args.ramp
    if ramp < 0:
        raise SystemExit(f"oal sim: --ramp must be >= 0, got {ramp}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mu = robot.physics
    ratio = mu.mu_n / mu.mu_t if args.drag_ratio is None else args.drag_ratio
    ground = (
        CoulombFriction(mu.mu_t, mu.mu_t * ratio)
        if args.ground == "coulomb"
        else ground_from_name(args.ground, ratio)
    )
    drive = ShapeDrive(gait.evaluator(), args.period, args.amplitude_scale, ramp)
    compliance = DEFAULT_COMPLIANCE_M_PER_N if args.compliance is None else args.compliance
    try:
        r0 = drive.angles(np.array((-ramp if ramp > 0 else 0.0) + phase * args.period))
        closed: dict[str, object] = {}
        if args.engine == "mujoco":
            from oal_sim.mujoco_world import MujocoWorld, simulate_gait_mujoco

            mjw = MujocoWorld(robot, arena, r0=r0)
            (out / "model.xml").write_text(mjw.xml)  # the calibrated MJCF, for MuJoCo's own tools
            lengths = mjw.chain.link_lengths
            t0 = time.perf_counter()
            rec = simulate_gait_mujoco(mjw, drive, args.cycles, args.steps_per_cycle, args.mocap_hz,
                                       start_phase=phase)
        else:
            world = World(robot, arena, ground, r0=r0, servo=args.servo, compliance_m_per_n=compliance)
            lengths = world.chain.link_lengths
            t0 = time.perf_counter()
            if args.controller is not None:
                if args.start_phase is not None:
                    phase = args.start_phase
                run_cl = closed_loop_trial(robot, world, args.controller, args.gait, args.period, args.cycles,
                                           args.steps_per_cycle, phase, ramp=args.post_at is None,
                                           post_map=args.post_map, atlas=args.atlas,
                                           mocap_noise_m=args.mocap_noise, planner=args.planner)
                rec = run_cl.record
                closed = {k: v for k, v in run_cl.summary(robot.body_length_m).items()
                          if k in ("decisions", "switches", "switches_applied_t", "decision_points_skipped",
                                   "decision_ms_max", "decision_ms_mean", "fallback_steps", "planner",
                                   "lookahead_solves")}
                closed["controller"] = args.controller
            else:
                rec = simulate_gait(world, drive, args.cycles, args.steps_per_cycle, args.mocap_hz,
                                    start_phase=phase)
        wall = time.perf_counter() - t0
    except (WorldError, ClosedLoopError) as exc:
        raise SystemExit(f"oal sim: {exc}") from None
    bl = robot.body_length_m
    summary = {
        "gait": gait.name,
        "engine": args.engine,
        "arena": arena.name,
        "seed": arena.seed,
        "ground": args.ground,
        "mu_t": float(ground.coefficients[0]),
        "mu_n": float(ground.coefficients[1]),
        "servo": args.servo,
        "contact_compliance_m_per_n": compliance if args.engine == "quasistatic" else None,
        "post_at": args.post_at,
        "start_phase": phase,
        "period_source": period_source,
        "mass_kg": robot.mass_kg,
        "amplitude_scale": args.amplitude_scale,
        "body_length_m": bl,
        **rec.summary(bl),
        **closed,
        "wall_time_s": wall,
        "real_time_factor": float(rec.t[-1] - rec.t[0]) / wall,
        "out": str(out),
    }
    save_arena(arena, out / "arena.yaml")
    with (out / "body.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        nj = rec.r.shape[1]
        w.writerow(
            [
                "t_s",
                "x_m",
                "y_m",
                "heading_rad",
                *[f"r{i + 1}_rad" for i in range(nj)],
                *[f"command{i + 1}_rad" for i in range(nj)],
                *[f"torque{i + 1}_nm" for i in range(nj)],
                "min_clearance_m",
            ]
        )
        assert rec.command is not None and rec.joint_torque is not None
        for k in range(len(rec.t)):
            tau = rec.joint_torque[k - 1] if k else np.full(nj, np.nan)  # the step that ended here
            w.writerow(
                [
                    f"{rec.t[k]:.6f}",
                    *[f"{v:.6f}" for v in rec.pose[k]],
                    *[f"{v:.6f}" for v in rec.r[k]],
                    *[f"{v:.6f}" for v in rec.command[k]],
                    *[f"{v:.6f}" for v in tau],
                    f"{rec.min_gap[k]:.6g}",
                ]
            )
    with (out / "links.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "link", "x_m", "y_m", "heading_rad"])
        for k in range(len(rec.t)):
            for j, (x, y, h) in enumerate(rec.links[k]):
                w.writerow([f"{rec.t[k]:.6f}", j + 1, f"{x:.6f}", f"{y:.6f}", f"{h:.6f}"])
    with (out / "contacts.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "link", "obstacle_kind", "obstacle", "normal_force", "x_m", "y_m"])
        for k, c in enumerate(rec.contacts):
            for i in range(c["force"].size):
                w.writerow(
                    [
                        f"{rec.t[k]:.6f}",
                        int(c["link"][i]),
                        "post" if c["kind"][i] == 0 else "wall",
                        int(c["obstacle"][i]),
                        f"{c['force'][i]:.6g}",
                        f"{c['point'][i, 0]:.6f}",
                        f"{c['point'][i, 1]:.6f}",
                    ]
                )
    with (out / "markers.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "marker", "x_m", "y_m"])
        for k, tm in enumerate(rec.marker_t):
            for i, (x, y) in enumerate(rec.markers[k]):
                w.writerow([f"{tm:.6f}", i, f"{x:.6f}", f"{y:.6f}"])
    title = (f"{gait.name} in {arena.name}" if args.controller is None
             else f"closed loop ({args.controller}) in {arena.name}")
    title += " (MuJoCo)" if args.engine == "mujoco" else ""
    plot_trial(rec, arena, lengths, robot.width_m, out / "trial.png", title)
    plot_timeseries(rec, bl, out / "timeseries.png", title)
    if not args.no_animation:
        animate_trial(
            rec,
            arena,
            lengths,
            robot.width_m,
            out / "trial.gif",
            title=title,
            max_frames=max(2, args.gif_frames),
        )
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        d = summary["displacement_per_cycle_bl"]
        print(period_source)
        print(
            f"{title}: {args.cycles} cycles, displacement per cycle (BL) "
            + ", ".join(f"{v:+.3f}" for v in d)
            + f"; contact time {summary['contact_time_fraction']:.2f}; "
            f"max joint torque {summary['max_joint_torque_nm']:.3f} N m"
            + ("; JAMMED" if summary["jammed"] else "")
            + (f"; {len(summary['decisions'])} decisions" if args.controller else "")
            + f"; real-time factor {summary['real_time_factor']:.1f}x"
        )
        print(
            f"wrote {out}/ (body.csv, links.csv, contacts.csv, markers.csv, arena.yaml, summary.json, "
            + ("model.xml, " if args.engine == "mujoco" else "")
            + f"trial.png, timeseries.png{'' if args.no_animation else ', trial.gif'})"
        )
    return 0
