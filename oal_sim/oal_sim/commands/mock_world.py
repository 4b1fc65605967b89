"""`oal mock-world`: the simulated body among posts, fed by the mock bus, seen by a NatNet server."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from oal_driver.mock.options import optional_port

if TYPE_CHECKING:
    from types import FrameType

    from oal_sim.mock_world import MockWorld
    from oal_sim.mujoco_world import MujocoStepper
    from oal_sim.reset_service import ResetService

DESCRIPTION = ("Follow the mock bus's servo positions (its --state-udp stream), move the simulated "
               "body among the arena's obstacles, and serve its eight midline markers to the mocap "
               "bridge through an embedded NatNet server. Runs until SIGINT/SIGTERM.")


def _optional_int(text: str) -> int | None:
    """An integer, or '' for none (a launch file's empty argument)."""
    return None if text == "" else int(text)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "mock-world", help="simulated body among obstacles, driven by the mock bus, streamed over NatNet",
        description=DESCRIPTION)
    add_arguments(p)


def main(argv: list[str] | None = None) -> int:
    """`mock_world`, the executable a launch file's <node> runs: its ROS arguments are dropped."""
    import sys

    from rclpy.utilities import remove_ros_args

    p = argparse.ArgumentParser(prog="mock_world", description=DESCRIPTION)
    add_arguments(p)
    return run(p.parse_args(remove_ros_args(["mock_world", *(sys.argv[1:] if argv is None else argv)])[1:]))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--state-udp", type=int, required=True, metavar="PORT",
                   help="loopback UDP port the mock bus sends its servo state to")
    p.add_argument("--arena", default="sparse_posts", help="arena name (config/arenas) or file")
    p.add_argument(
        "--post-at",
        metavar="I0:SIDE[:PHASE]",
        default=None,
        help="instead of --arena: one post touching link I0 (1 = head) on SIDE (left|right) with the "
        "body in --gait's shape at PHASE (default: the gait's stored contact phase, else 0); the body starts "
        "in that shape (the gait should start there too, with no ramp) ('' = none)",
    )
    p.add_argument("--gait", default=None, help="gait of the library for --post-at")
    p.add_argument(
        "--amplitude-scale", type=float, default=1.0, help="amplitude factor of --gait (default 1)"
    )
    p.add_argument(
        "--servo",
        choices=("ax12a", "rigid", "stiff"),
        default="ax12a",
        help="joint model of the body (default ax12a: robot.yaml's servos)",
    )
    p.add_argument(
        "--seed", type=_optional_int, default=None, help="seed for a random arena ('' = the file's)"
    )
    p.add_argument("--ground", choices=("coulomb", "viscous"), default="coulomb", help="ground model")
    p.add_argument("--engine", default="quasistatic",
                   help="quasistatic (default) or mujoco (the dynamic engine, docs/mujoco.md: mass, inertia, "
                        "servo dynamics; AX-12A servos and Coulomb ground only)")
    p.add_argument(
        "--command-port",
        type=int,
        default=0,
        help="NatNet command port (0 = any free port; the chosen port is printed)",
    )
    p.add_argument("--version", default="4.1", help="NatNet version to speak (3.0, 3.1, 4.0, 4.1)")
    p.add_argument("--rate", type=float, default=120.0, help="mocap frame rate, Hz")
    p.add_argument("--marker-height", type=float, default=0.03, help="marker height above the ground, m")
    p.add_argument(
        "--max-marker-speed",
        type=float,
        default=1.2,
        help="fastest a marker is shown to move, m/s (default 1.2: 1 cm per 120 FPS frame, above the "
        "body's gait motion): a snap of the quasi-static body or a lag of the world is played back "
        "through the states in between",
    )
    p.add_argument(
        "--truth-csv", default=None, help="write the simulated pose per step to this CSV ('' = none)"
    )
    p.add_argument(
        "--arena-json", default=None, help="write the resolved arena layout to this JSON file ('' = none)"
    )
    p.add_argument(
        "--bus-load-udp",
        type=optional_port,
        default=None,
        metavar="PORT",
        help="send the simulated yaw joint torques to the mock bus's --load-udp PORT (present load "
        "and joint_states effort then carry them; none (or '') = no load feedback)",
    )
    p.add_argument(
        "--reset-service", action=argparse.BooleanOptionalAction, default=True,
        help="serve /mock_world/reset (std_srvs/Trigger): the trial runner puts the body back at the "
        "arena's start pose before each trial (default on)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import signal
    import sys
    import threading

    from oal_description.arena import load_arena
    from oal_description.robot import load_robot
    from oal_sim.engines import EngineError, check_engine_args
    from oal_sim.mock_world import (
        MarkerPlayback,
        MockWorld,
        ServoLoadSender,
        ServoStateListener,
        open_truth_csv,
    )
    from oal_sim.world import World
    from oal_tracking.natnet.sim import NatNetServer, ServerConfig

    try:
        check_engine_args(args.engine, ground=args.ground, servo=args.servo)
    except EngineError as exc:
        raise SystemExit(f"oal mock-world: {exc}") from None
    robot = load_robot()
    r0 = None
    if args.post_at:
        from oal_gait.gaits.library import GaitLibraryError, find_gait
        from oal_sim.post_at import PostAtError, contact_phase, parse_post_at, post_at_arena

        if not args.gait:
            raise SystemExit("oal mock-world: --post-at needs --gait (the shape at the contact phase)")
        try:
            post = parse_post_at(args.post_at, len(robot.yaw_joints) + 1)
            gait = find_gait(args.gait)
            r0 = args.amplitude_scale * gait.evaluator().joint_angles(contact_phase(post, gait.prediction))
            arena = post_at_arena(robot, post, r0)
        except (GaitLibraryError, PostAtError) as exc:
            raise SystemExit(f"oal mock-world: {exc}") from None
    else:
        from oal_description.arena import ArenaConfigError

        try:
            arena = load_arena(args.arena, robot=robot, seed=args.seed)
        except ArenaConfigError as exc:  # one line (a bad configuration: exit 2), no traceback
            print(f"oal mock-world: error: --arena: {exc}", file=sys.stderr, flush=True)
            return 2
    if args.arena_json:
        with open(args.arena_json, "w") as fh:
            json.dump(arena.to_dict(), fh, indent=2)
    world: World | MujocoStepper
    if args.engine == "mujoco":
        from oal_sim.mujoco_world import MujocoStepper, MujocoWorld

        world = MujocoStepper(MujocoWorld(robot, arena, r0=r0))
    else:
        world = World(robot, arena, args.ground, r0=r0, servo=args.servo)
    if not (args.max_marker_speed > 0 and args.rate > 0):
        raise SystemExit("oal mock-world: --max-marker-speed and --rate must be > 0")
    markers = MarkerPlayback(world.markers(), args.marker_height, args.max_marker_speed / args.rate)
    truth = open_truth_csv(args.truth_csv or None)
    loads = ServoLoadSender(robot, args.bus_load_udp) if args.bus_load_udp is not None else None
    mock = MockWorld(robot, world, markers, truth_csv=truth, hold_start_shape=r0 is not None, loads=loads)
    listener = ServoStateListener(args.state_udp)
    config = ServerConfig(
        version=args.version,
        rate_hz=args.rate,
        command_port=args.command_port,
        marker_set=robot.marker_set,
        keep_log=False,
    )
    server = NatNetServer(config, markers)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    reset_service = _start_reset_service(mock, arena.name) if args.reset_service else None
    server.start()
    print(
        f"mock world ready: arena {arena.name} ({len(arena.posts)} posts, {len(arena.walls)} walls), "
        f"ground {args.ground}, engine {args.engine}, NatNet {args.version} on command port "
        f"{server.command_port}, "
        f"servo state on udp {listener.port}"
        + (f"; {reset_service.service} serves the start pose" if reset_service is not None else ""),
        flush=True,
    )
    try:
        mock.run(listener, stop)
    finally:
        if reset_service is not None:
            reset_service.close()
        server.stop()
        listener.close()
        if loads is not None:
            loads.close()
        if truth is not None:
            truth.close()
    pose = world.state.pose
    print(
        f"mock world stopped after {mock.steps} steps at pose x={pose[0]:.4f} y={pose[1]:.4f} "
        f"heading={pose[2]:.4f}; max penetration {mock.max_penetration_m * 1000:.2f} mm; "
        f"{mock.refined_steps} intervals re-solved in finer steps; markers shown behind the body in "
        f"{markers.behind_frames} frames, at most {markers.max_lag_s * 1000:.0f} ms"
        + (
            f"; {loads.sent} load datagrams, max |joint torque| {mock.max_torque_nm:.3f} N m" if loads else ""
        )
        + (f"; {world.physics_steps} MuJoCo steps, {world.rest_intervals} intervals at rest"
           if not isinstance(world, World) else ""),
        flush=True,
    )
    return 0


def _start_reset_service(mock: MockWorld, arena_name: str) -> ResetService:
    """Serve /mock_world/reset: the body back at the start; the answer names the pose."""
    from oal_sim.reset_service import ResetService

    def reset() -> str:
        import time

        x, y, h = mock.request_reset()
        t0 = time.monotonic()
        while not mock.markers.reached(mock.reset_mark) and time.monotonic() - t0 < 8.0:
            time.sleep(0.02)  # the markers travel back at their speed bound
        back = (f"markers back in {time.monotonic() - t0:.2f} s" if mock.markers.reached(mock.reset_mark)
                else "markers still on their way after 8 s")
        return (f"mock world reset to the start of arena {arena_name}: x={x:.4f} y={y:.4f} "
                f"heading={h:.4f} (reset {mock.resets}, {back})")

    return ResetService(reset).start()
