"""The closed-loop simulated trial: every node of the robot stack, no hardware.

    gait_generator --joint_commands--> ax12_driver --Protocol 1.0 over a pty--> mock bus
    mock bus --servo positions (UDP)--> mock world (body among posts) --NatNet--> mocap_bridge
    mock world --joint torques (UDP)--> mock bus (present load -> joint_states effort)
    trial_recorder <-- joint_commands, joint_states, mocap/*, gait_state, diagnostics

The processes are those of the installed ``sim.launch.xml`` (oal_bringup), the file
``ros2 launch`` runs, with the demo's choices as its arguments (its recorder off: the
trial runner records the trial): the colcon workspace's installed executables, each its
own process under :class:`~.supervisor.Supervisor`, started in the file's order, each
waited for, on a ROS domain of their own. The trial itself (start the gait, wait for its
cycles, stop recording) goes through the nodes' services and topics, then the
analysis reads the bag back. Beside the trial's displacement per cycle the demo puts the
same gait on free ground (:func:`free_ground_reference`, a batch run of the simulator).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import rclpy.context
import rclpy.utilities
import yaml

from oal_bringup import launcher, rosenv
from oal_bringup.launch_xml import LaunchError, NodeLaunch, PackageIndex, load_launch
from oal_bringup.supervisor import Supervisor
from oal_control.controller import PLANNERS, ControllerError, DecisionSettings
from oal_description.arena import ArenaConfigError, load_arena
from oal_description.robot import load_robot
from oal_driver.mock.options import NO_PORT
from oal_gait.gaits.library import GaitLibraryError, find_gait
from oal_gait.gaits.min_period import default_period
from oal_sim.engines import EngineError, check_engine
from oal_sim.engines import run_trial as run_engine_trial
from oal_sim.world import ShapeDrive, World, simulate_gait
from oal_tracking.natnet.sim import free_udp_port
from oal_tracking.trials.analysis import analyze
from oal_tracking.trials.plots import write_report
from oal_tracking.trials.runner import TrialPlan, run_trial
from oal_tracking.trials.runner_node import RosStack

CONTROLLER_MODES = ("lab", "proprioceptive")


class DemoError(RuntimeError):
    """The demo could not run to the end (the message says which step and why)."""


@dataclass(frozen=True)
class DemoConfig:
    # obstacle-aided locomotion: the optimizer's head-contact gait among the sparse posts (the
    # arena file's seed) moves farther per cycle than on free ground (docs/simulator.md, the demo)
    gait: str = "head_contact_left_ellipse"
    arena: str = "sparse_posts"
    cycles: int = 3
    #: None: the gait's valid period (oal_gait.gaits.min_period.default_period: its measured
    #: min_period_s, at least 4 s), at which the quasi-static prediction holds in dynamics
    period_s: float | None = None
    ramp_s: float = 1.0
    seed: int | None = None
    ground: str = "coulomb"
    gait_rate_hz: float = 50.0
    natnet_version: str = "4.1"
    mocap_rate_hz: float = 120.0
    out_dir: Path = Path("out/demo")
    run_name: str | None = None
    analyze: bool = True
    repeats: int = 1  # trials in a row, each from the arena's start pose (the mock world's reset)
    engine: str = "quasistatic"  # the mock world's physics: quasistatic | mujoco
    allow_below_min_period: bool = False  # the gait generator's override (a period below min_period_s)

    def period(self) -> tuple[float, str]:
        """The gait period (s) and where it comes from."""
        if self.period_s is not None:
            return self.period_s, f"period {self.period_s:g} s (given)"
        try:
            return default_period(find_gait(self.gait))
        except (GaitLibraryError, KeyError) as exc:
            raise DemoError(f"--gait: {exc}") from None
    # closed loop: the controller node (lab | proprioceptive) switches the gait at run time; the gait
    # above is its start gait (ramp: half a period, as the batch closed loop `oal sim --controller`)
    controller: str | None = None
    atlas: Path | None = None  # the controller's atlas (None: config/control/atlas.json)
    planner: str = "atlas"  # the controller's planner: atlas | lookahead
    lookahead_delay_cycles: float | None = None  # the look-ahead's planning latency (None: one interval)
    # the batch run beside the ROS one: steps per cycle of its world. Among posts the quasi-static world
    # converges only near 200 steps per cycle (sparse_posts seed 101: 50 and 100 steps give -0.021 and
    # +0.220 BL/cycle open loop, 200 to 1600 steps +0.106 to +0.113; docs/controller-node.md); the mock
    # world steps at the servo stream's 50 Hz (800 per 16 s cycle)
    batch_steps_per_cycle: int = 400

    def check(self) -> None:
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 1:
            raise DemoError(f"cycles must be an integer >= 1, got {self.cycles!r}")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise DemoError(f"repeats must be an integer >= 1, got {self.repeats!r}")
        try:
            check_engine(self.engine)
        except EngineError as exc:
            raise DemoError(str(exc)) from None
        for name in ("gait_rate_hz", "mocap_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise DemoError(f"{name} must be a finite number > 0, got {value}")
        period = self.period()[0]
        if not (math.isfinite(period) and period > 0):
            raise DemoError(f"period_s must be a finite number > 0, got {period}")
        if not (math.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise DemoError(f"ramp_s must be >= 0, got {self.ramp_s}")
        spc = self.batch_steps_per_cycle
        if isinstance(spc, bool) or not isinstance(spc, int) or spc < 8:
            raise DemoError(f"batch_steps_per_cycle must be an integer >= 8, got {spc!r}")
        if self.controller is not None and self.controller not in CONTROLLER_MODES:
            raise DemoError(f"controller must be one of {CONTROLLER_MODES}, got {self.controller!r}")
        try:
            self.decision_settings()
        except ControllerError as exc:
            raise DemoError(f"--planner / --lookahead-delay-cycles: {exc}") from None

    def decision_settings(self) -> DecisionSettings:
        """The controller's decision settings as the node makes them from the demo's parameters."""
        if self.planner not in PLANNERS:
            raise ControllerError(f"planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        return replace(DecisionSettings.for_planner(self.planner),
                       lookahead_delay_cycles=self.lookahead_delay_cycles)

    def check_names(self) -> None:
        """The gait and the arena exist (one line naming what is allowed), before anything is made."""
        try:
            find_gait(self.gait)
        except (GaitLibraryError, KeyError) as exc:
            raise DemoError(f"--gait: {exc}") from None
        try:
            load_arena(self.arena, load_robot(), seed=self.seed)
        except ArenaConfigError as exc:
            raise DemoError(f"--arena: {exc}") from None


@dataclass
class DemoResult:
    run_dir: Path
    bag_dir: Path
    log_dir: Path
    arena_file: Path
    truth_csv: Path
    report: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    free_ground: dict[str, Any] = field(default_factory=dict)
    bags: list[Path] = field(default_factory=list)  # every trial's bag, in order (bag_dir: the first)
    batch_closed_loop: dict[str, Any] = field(default_factory=dict)
    batch_open_loop: dict[str, Any] = field(default_factory=dict)  # no controller: the same schedule in batch
    start_frame: dict[str, Any] = field(default_factory=dict)  # the ROS trial in the batch's metric
    plan_logs: dict[str, Path] = field(default_factory=dict)  # look-ahead: node / batch plan logs


def _readiness(tty: Path) -> dict[str, launcher.Readiness]:
    """What each process of sim.launch.xml shows once it is up (the next starts after it)."""
    return {
        "mockbus": launcher.Readiness(pattern=r'"event": "ready"', path=tty),
        "mock_world": launcher.Readiness(pattern="mock world ready"),
        "ax12_driver": launcher.Readiness(pattern="torque on, running", timeout_s=40.0),
        "mocap_bridge": launcher.Readiness(pattern="NatNet"),
        "gait_generator": launcher.Readiness(pattern="gait '"),
        "controller": launcher.Readiness(pattern="deciding at"),
    }


def _sim_nodes(cfg: DemoConfig, env: dict[str, str], run_dir: Path, tty: Path, state_port: int,
               natnet_port: int, arena_file: Path, truth_csv: Path, load_port: int) -> list[NodeLaunch]:
    """The nodes of the installed sim.launch.xml for this run (the experiment's params file
    is written into the run directory, as a lab experiment's is in config/params)."""
    params = run_dir / "experiment.yaml"
    params.write_text(yaml.safe_dump({"gait_generator": {"ros__parameters": {
        "gait": cfg.gait, "period_s": cfg.period()[0], "cycles": cfg.cycles, "ramp_s": cfg.ramp_s,
        "rate_hz": cfg.gait_rate_hz, "start_on_launch": False,
        "allow_below_min_period": cfg.allow_below_min_period}}}, sort_keys=False))
    arguments = {
        "params": str(params), "arena": cfg.arena, "seed": "" if cfg.seed is None else str(cfg.seed),
        "ground": cfg.ground, "engine": cfg.engine, "tty": str(tty), "state_port": str(state_port),
        "natnet_port": str(natnet_port),
        "natnet_version": cfg.natnet_version, "mocap_rate_hz": str(cfg.mocap_rate_hz),
        "truth_csv": str(truth_csv), "arena_json": str(arena_file), "record": "false",
        # joint torques in N m need the dry-friction force scale: no load feedback on viscous ground
        "load_port": str(load_port) if cfg.ground == "coulomb" else NO_PORT,
        "controller": cfg.controller or "none", "post_map": cfg.arena,
        "post_map_seed": "-1" if cfg.seed is None else str(cfg.seed),
        **({} if cfg.atlas is None else {"atlas": str(Path(cfg.atlas).resolve())}),
        "planner": cfg.planner,
        "lookahead_delay_cycles": repr(-1.0 if cfg.lookahead_delay_cycles is None
                                       else float(cfg.lookahead_delay_cycles)),
        "plan_log": str(node_plan_log(cfg, run_dir) or ""),
    }
    try:
        sim = PackageIndex.from_env(env).share("oal_bringup") / "launch" / "sim.launch.xml"
        return load_launch(sim, arguments, env)
    except LaunchError as exc:
        raise DemoError(f"sim.launch.xml: {exc}") from None


def node_plan_log(cfg: DemoConfig, run_dir: Path) -> Path | None:
    """Where the controller node writes its look-ahead plans (None: no look-ahead in this run)."""
    return run_dir / "plans_node.jsonl" if cfg.controller is not None and cfg.planner == "lookahead" else None


def run_demo(cfg: DemoConfig, log: Any = print) -> DemoResult:
    """Run one complete simulated trial through every node; returns where everything is."""
    cfg.check()
    cfg.check_names()  # a refused run leaves no run folder behind
    log(f"{cfg.gait}: {cfg.period()[1]}; mock world engine {cfg.engine}")
    t_start = time.monotonic()
    stamp = time.strftime("%Y%m%d_%H%M%S", time.gmtime())
    name = cfg.run_name or f"{stamp}_{cfg.gait}_{cfg.arena}"
    run_dir = Path(cfg.out_dir).resolve() / name
    if run_dir.exists():
        raise DemoError(f"{run_dir} exists already; nothing is overwritten (choose another --name)")
    run_dir.mkdir(parents=True)
    result = DemoResult(run_dir=run_dir, bag_dir=run_dir / "bags", log_dir=run_dir / "logs",
                        arena_file=run_dir / "arena.json", truth_csv=run_dir / "truth.csv")
    claim = rosenv.claim_ros_domain()
    saved_env = dict(os.environ)
    try:
        env = rosenv.isolated_ros_env(rosenv.workspace_env(), claim)
        env["PYTHONUNBUFFERED"] = "1"
        os.environ.update(env)  # this process's own node (the trial runner) joins the same domain
        tty = run_dir / "ttyOAL"
        nodes = _sim_nodes(cfg, env, run_dir, tty, free_udp_port(), free_udp_port(), result.arena_file,
                           result.truth_csv, free_udp_port())
        specs = launcher.specs(nodes, env, _readiness(tty))
        with Supervisor(result.log_dir) as sup:
            for spec in specs:
                log(f"starting {spec.name}")
                sup.start(spec)
            result.bags = _run_trial(cfg, sup, run_dir / "bags", result.arena_file, log)
            result.bag_dir = result.bags[0]
            result.exit_codes.update(sup.stop_all())
        bad = {k: v for k, v in result.exit_codes.items() if v not in (0, None)}
        if bad:
            raise DemoError(f"nodes exited with errors {bad}; logs in {result.log_dir}")
    finally:
        os.environ.clear()
        os.environ.update(saved_env)
        claim.release()
    if cfg.analyze:
        result.report = _analyze(result)
        result.start_frame = ros_start_frame(result)
        result.free_ground = free_ground_reference(cfg)
        if cfg.controller is not None:
            batch_log = run_dir / "plans_batch.jsonl" if cfg.planner == "lookahead" else None
            result.batch_closed_loop = batch_closed_loop_reference(cfg, plan_log=batch_log)
            node_log = node_plan_log(cfg, run_dir)
            if node_log is not None and batch_log is not None:
                result.plan_logs = {"node": node_log, "batch": batch_log}
        else:
            result.batch_open_loop = batch_open_loop_reference(cfg)
    result.wall_time_s = time.monotonic() - t_start
    return result


class _SupervisedStack:
    """The trial runner's ROS stack, checking every supervised node while it waits."""

    def __init__(self, stack: Any, sup: Supervisor, arena_file: Path) -> None:
        self._stack = stack
        self._sup = sup
        self._arena_file = arena_file
        self.gait_state = stack.gait_state

    def wait(self, predicate: Any, timeout_s: float) -> bool:
        def checked() -> bool:
            self._sup.check()  # raises ProcessDied with the node's log
            return bool(predicate())

        return bool(self._stack.wait(checked, timeout_s))

    def start_recorder(self, output_dir: Path, name: str, info: dict[str, Any], arena: str | None) -> Any:
        # record the layout the mock world really uses (seeded arenas), not the name's default
        return self._stack.start_recorder(output_dir, name, {**info, "arena_name": arena, "simulated": True},
                                          str(self._arena_file))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stack, name)


def _run_trial(cfg: DemoConfig, sup: Supervisor, bags: Path, arena_file: Path, log: Any) -> list[Path]:
    """The trials by the lab protocol (oal trial's runner): start pose, record, run the cycles, stop."""
    plan = TrialPlan(gait=cfg.gait, output_dir=bags, arena=cfg.arena, cycles=cfg.cycles, repeats=cfg.repeats,
                     parameters={"period_s": cfg.period()[0], "ramp_s": cfg.ramp_s,
                                 "rate_hz": cfg.gait_rate_hz})
    recorder = [str(rosenv.installed_executable("oal_tracking", "trial_recorder"))]
    context = rclpy.context.Context()
    rclpy.init(context=context)
    stack = RosStack(context=context, recorder_cmd=recorder, log=log, world_reset="required")
    try:
        supervised = _SupervisedStack(stack, sup, arena_file)
        if not supervised.wait(lambda: stack.count_publishers("mocap/midline") > 0
                               and stack.count_publishers("joint_states") > 0, 30.0):
            raise DemoError("the bridge or the driver never published (see the logs)")
        # each trial logs "trial n/N done: ..." itself
        return [Path(run_trial(plan, supervised, n, ask=lambda _: None).bag)
                for n in range(1, plan.repeats + 1)]
    finally:
        stack.close()
        rclpy.utilities.try_shutdown(context=context)


def free_ground_reference(cfg: DemoConfig, arena: str = "free") -> dict[str, Any]:
    """The same gait (period, ramp, cycles) simulated in batch in ``arena`` (default free ground), on
    the demo's engine."""
    robot = load_robot()
    drive = ShapeDrive(find_gait(cfg.gait).evaluator(), cfg.period()[0], 1.0, cfg.ramp_s)
    a = load_arena(arena, robot, seed=cfg.seed)
    if cfg.engine == "mujoco":
        rec = run_engine_trial("mujoco", robot, a, drive, cfg.cycles, exact_clearance=False)
    else:
        world = World(robot, a, cfg.ground, r0=drive.angles(np.array(-cfg.ramp_s)))
        rec = simulate_gait(world, drive, cfg.cycles, exact_clearance=False)
    s = rec.summary(robot.body_length_m)
    return {
        "arena": arena,
        "displacement_per_cycle_bl": s["displacement_per_cycle_bl"],
        "mean_displacement_per_cycle_bl": s["mean_displacement_per_cycle_bl"],
        "post_contacts": s["post_contacts"],
    }


def ros_start_frame(result: DemoResult) -> dict[str, Any]:
    """The ROS trial's displacement per cycle in the batch's metric (each cycle along its own start
    heading, the body frame fitted to the bag's midline): what is compared with the batch run."""
    from oal_tracking.trials.analysis import AnalysisError, load_trial
    from oal_tracking.trials.metrics import MetricsError, cycles_from_gait_state
    from oal_tracking.trials.start_frame import StartFrameError, start_frame_displacement_per_cycle_bl

    robot = load_robot()
    try:
        data = load_trial(result.bag_dir, robot)
        if data.midline is None:
            return {"error": "the bag has no mocap/midline"}
        cycles = cycles_from_gait_state(data.gait_state)
        d = start_frame_displacement_per_cycle_bl(data.midline, cycles, robot)
    except (AnalysisError, MetricsError, StartFrameError) as exc:
        return {"error": str(exc)}
    return {"displacement_per_cycle_bl": d.tolist(), "mean_displacement_per_cycle_bl": float(d.mean())}


def plan_comparison(result: DemoResult) -> list[dict[str, Any]]:
    """The node's and the batch's look-ahead plans at the same decision points (the controller's tick):
    where their perceived states and predictions differ (oal_control.plan_log.compare_plans)."""
    from oal_control.plan_log import PlanLogError, compare_plans, read_plan_log

    if not result.plan_logs:
        return []
    try:
        node, batch = (read_plan_log(result.plan_logs[k]) for k in ("node", "batch"))
    except PlanLogError as exc:
        return [{"error": str(exc)}]
    by_tick = {r["tick"]: r for r in batch}
    return [{"tick": r["tick"], **compare_plans(r, by_tick[r["tick"]])} for r in node if r["tick"] in by_tick]


def batch_open_loop_reference(cfg: DemoConfig) -> dict[str, Any]:
    """The demo's open-loop trial (gait, arena, seed, period, ramp, cycles, start phase 0) in batch: the
    gait generator's schedule driving the quasi-static world (oal_sim.closed_loop with no controller):
    the floor of any ROS-against-batch comparison, where no decision is made."""
    from oal_sim.closed_loop import ClosedLoopConfig, run_closed_loop

    robot = load_robot()
    if cfg.engine != "quasistatic":
        return {"error": f"the batch reference runs the quasistatic world, not {cfg.engine}"}
    world = World(robot, load_arena(cfg.arena, robot, seed=cfg.seed), cfg.ground)
    run = run_closed_loop(world, None, ClosedLoopConfig(
        period_s=cfg.period()[0], cycles=cfg.cycles, steps_per_cycle=cfg.batch_steps_per_cycle,
        start_gait=cfg.gait, ramp=cfg.ramp_s > 0, ramp_s=cfg.ramp_s if cfg.ramp_s > 0 else None))
    s = run.summary(robot.body_length_m)
    return {"displacement_per_cycle_bl": s["displacement_per_cycle_bl"],
            "mean_displacement_per_cycle_bl": s["mean_displacement_per_cycle_bl"],
            "steps_per_cycle": cfg.batch_steps_per_cycle}


def batch_closed_loop_reference(cfg: DemoConfig, plan_log: Path | None = None) -> dict[str, Any]:
    """The same closed loop (controller mode, start gait, arena, seed, period, cycles) run in batch by
    oal_sim.closed_loop as `oal sim --controller` runs it (``cfg.batch_steps_per_cycle``, start phase 0):
    what the ROS demo's displacement is compared with. ``plan_log``: its look-ahead plans, the record the
    node writes."""
    from oal_sim.closed_loop import closed_loop_trial  # the batch closed loop: only with --controller
    from oal_sim.lookahead import LookaheadSettings

    assert cfg.controller is not None
    robot = load_robot()
    arena = load_arena(cfg.arena, robot, seed=cfg.seed)
    world = World(robot, arena, cfg.ground)
    # the node's decision settings and its predictor (the quasi-static world at its own 50 steps per
    # cycle, oal_sim.lookahead.make_predictor), so the batch runs the controller the node runs
    run = closed_loop_trial(robot, world, cfg.controller, cfg.gait, cfg.period()[0], cfg.cycles,
                            cfg.batch_steps_per_cycle, 0.0, atlas=cfg.atlas, settings=cfg.decision_settings(),
                            lookahead=LookaheadSettings(), plan_log=plan_log)
    s = run.summary(robot.body_length_m)
    return {
        "displacement_per_cycle_bl": s["displacement_per_cycle_bl"],
        "mean_displacement_per_cycle_bl": s["mean_displacement_per_cycle_bl"],
        "decisions": s["decisions"],
        "switches_applied_t": s["switches_applied_t"],
        "steps_per_cycle": cfg.batch_steps_per_cycle,
        "planner": cfg.planner,
        "planning_latency_cycles": (cfg.decision_settings().delay_cycles if cfg.planner == "lookahead"
                                    else 0.0),
    }


def _analyze(result: DemoResult) -> dict[str, Any]:
    report_dir = result.run_dir / "report"
    metrics, kept = analyze(result.bags or [result.bag_dir], arena_file=result.arena_file)
    metrics["report"] = str(write_report(report_dir, metrics, kept))
    return metrics
