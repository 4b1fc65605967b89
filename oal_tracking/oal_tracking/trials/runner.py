"""`oal trial`: run the lab protocol - repeats of a few gait cycles, each recorded into its own bag.

The steps of a repeat: docs/recording.md; the ROS side is :mod:`oal_tracking.trials.runner_node`.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import yaml

from oal_description.arena import ArenaConfigError, load_arena
from oal_description.params import ParameterError
from oal_gait.gaits.schedule import PARAMETERS as GENERATOR_PARAMETERS
from oal_gait.gaits.state_codec import IDLE, RAMP_OUT, RUNNING, GaitState, parse_fields
from oal_tracking.trials.sidecar import read_sidecar, write_sidecar

GAIT_NODE = "gait_generator"
#: gait_generator parameters a parameter file may set (start_on_launch is the runner's business).
SETTABLE = ("gait", "gait_file", "period_s", "cycles", "rate_hz", "amplitude_scale", "ramp_s",
            "joint_limit_rad")
#: The service (std_srvs/Trigger) of a simulated world that puts the robot at the arena's start.
WORLD_RESET_SERVICE = "/mock_world/reset"
#: Components whose streams a trial needs (the recorder is always needed).
COMPONENTS = ("driver", "mocap")


class TrialError(RuntimeError):
    """The protocol cannot go on; the message says which step failed and why."""


class TrialAborted(TrialError):
    """A stream stopped during a recorded trial; the trial was stopped and its sidecar marked."""


def _component(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-.") or "none"


def bag_name(date: str, gait: str, arena: str, n: int) -> str:
    """``<date>_<gait>_<arena>_<n>`` with the names as they are (path-unsafe characters become ``-``).

    Gait and arena names contain ``_`` themselves, so the name is for people; the
    sidecar (trial.yaml) is what says which gait and arena a bag holds.
    """
    return f"{_component(date)}_{_component(gait)}_{_component(arena)}_{int(n)}"


def next_index(output_dir: Path, date: str, gait: str, arena: str) -> int:
    """1 + the highest n of existing bags of this date, gait and arena (1 when none)."""
    prefix = bag_name(date, gait, arena, 0)[:-1]
    taken = [int(m.group(1)) for p in Path(output_dir).glob(prefix + "*")
             if (m := re.fullmatch(re.escape(prefix) + r"(\d+)", p.name))]
    return max(taken, default=0) + 1


def load_parameter_file(path: str | Path) -> dict[str, Any]:
    """gait_generator parameters from a ROS parameter file (``gait_generator: ros__parameters:``)."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise TrialError(f"cannot read parameter file {p}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise TrialError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise TrialError(f"{p}: expected a mapping `{GAIT_NODE}: ros__parameters: ...`")
    section = data.get(GAIT_NODE, data.get("/" + GAIT_NODE, data.get("/**")))
    params = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(params, dict):
        raise TrialError(f"{p}: no `{GAIT_NODE}: ros__parameters:` mapping (top-level keys: {sorted(data)})")
    unknown = sorted(set(params) - set(SETTABLE) - {"start_on_launch"})
    if unknown:
        raise TrialError(f"{p}: unknown gait_generator parameters {unknown}; allowed: {list(SETTABLE)}")
    out = {k: v for k, v in params.items() if k in SETTABLE}
    check_generator_parameters(out, f"{p}: ")
    return out


def check_generator_parameters(values: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """The values by the gait generator's own table (types, ranges: ``cycles: 3.5`` is no integer),
    before anything is sent, so that a refused trial leaves the generator as it was."""
    try:
        GENERATOR_PARAMETERS.refuse_unknown(values)
        return {name: GENERATOR_PARAMETERS[name].check(v) for name, v in values.items()}
    except ParameterError as exc:
        raise TrialError(f"{where}gait_generator parameter {exc}") from None


@dataclass(frozen=True)
class TrialPlan:
    """What to run: a gait and its generator parameters, cycles per trial, repeats."""

    gait: str
    parameters: dict[str, Any]
    output_dir: Path
    arena: str = "none"
    cycles: int = 3
    repeats: int = 6
    date: str = field(default_factory=lambda: time.strftime("%Y%m%d", time.gmtime()))
    settle_s: float = 1.0
    tail_s: float = 0.5
    prompt: bool = False
    allow_missing: tuple[str, ...] = ()
    stale_s: float = 1.0  # a stream silent this long has stopped
    live_wait_s: float = 5.0  # how long the pre-trial check waits for every stream

    def __post_init__(self) -> None:
        unknown = sorted(set(self.allow_missing) - set(COMPONENTS))
        if unknown:
            raise TrialError(
                f"allow_missing: unknown components {unknown}; components: {', '.join(COMPONENTS)}"
            )
        if not self.stale_s > 0 or not self.live_wait_s > 0:
            raise TrialError(f"stale_s and live_wait_s must be > 0, got {self.stale_s}, {self.live_wait_s}")
        if not isinstance(self.cycles, int) or self.cycles < 1:
            raise TrialError(f"cycles must be an integer >= 1, got {self.cycles!r}")
        if not isinstance(self.repeats, int) or self.repeats < 1:
            raise TrialError(f"repeats must be an integer >= 1, got {self.repeats!r}")
        for name in ("settle_s", "tail_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise TrialError(f"{name} must be a number >= 0, got {v!r}")
        if not self.gait:
            raise TrialError("no gait given (a name, or a parameter file that sets `gait`)")

    @property
    def required(self) -> tuple[str, ...]:
        """The components this plan checks before and during each trial."""
        return tuple(c for c in COMPONENTS if c not in self.allow_missing)

    def generator_parameters(self) -> dict[str, Any]:
        """What is sent to set_parameters: the file's/given values, the gait and the cycle count
        (checked by the generator's table here; the node checks them again, all or none)."""
        return check_generator_parameters({**self.parameters, "gait": self.gait, "cycles": self.cycles})


def make_plan(
    output_dir: str | Path, gait: str | None = None, params_file: str | Path | None = None, **kw: Any
) -> TrialPlan:
    """A plan from a gait name and/or a parameter file (the name wins over the file's `gait`)."""
    params = load_parameter_file(params_file) if params_file else {}
    name = gait or params.get("gait")
    if not name:
        raise TrialError("no gait given: pass a gait name or a parameter file that sets `gait`")
    params.pop("cycles", None)  # the plan's cycle count is what the trial runs (checked an integer above)
    params.update(check_generator_parameters(kw.pop("overrides", None) or {}))
    arena = kw.get("arena", "none")
    if arena and arena != "none":
        try:
            load_arena(arena)
        except ArenaConfigError as exc:
            raise TrialError(f"arena: {exc}") from None
    return TrialPlan(gait=str(name), parameters=params, output_dir=Path(output_dir), **kw)


@dataclass
class GaitStateView:
    """The latest ``gait_state`` of the generator, and the cycles seen running since a reset."""

    state: str | None = None
    cycle: int = -1
    phase: float = 0.0
    period_s: float = math.nan
    gait: str = ""
    max_running_cycle: int = -1
    was_running: bool = False
    updates: int = 0

    def update(self, values: GaitState | Mapping[str, str] | Iterable[Any]) -> None:
        """Take a decoded state, or the keys present in a status's values (state_codec; bad values raise)."""
        f = vars(values) if isinstance(values, GaitState) else parse_fields(values)
        self.state = f.get("state") or self.state
        self.cycle = f.get("cycle", self.cycle)
        self.phase = f.get("phase", self.phase)
        self.period_s = f.get("period_s", self.period_s)
        self.gait = f.get("gait", self.gait)
        if self.state == RUNNING:
            self.was_running = True
            self.max_running_cycle = max(self.max_running_cycle, self.cycle)
        self.updates += 1

    def reset_run(self) -> None:
        self.was_running = False
        self.max_running_cycle = -1

    def cycles_done(self, cycles: int) -> bool:
        """The run has completed ``cycles`` cycles: it left 'running' after them, or began one more."""
        if not self.was_running:
            return False
        if self.state == RUNNING:
            return self.cycle >= cycles
        return self.state in (RAMP_OUT, IDLE) and self.max_running_cycle >= cycles - 1


class Stack(Protocol):
    """The running nodes, as the protocol needs them (implemented over ROS in trial_runner_node)."""

    gait_state: GaitStateView

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool: ...
    def set_gait_parameters(self, values: dict[str, Any]) -> None: ...
    def start_gait(self) -> str: ...
    def stop_gait(self) -> str: ...
    def start_recorder(self, output_dir: Path, name: str, info: dict[str, Any], arena: str | None) -> Any: ...
    def stop_recorder(self, handle: Any) -> int: ...
    def log(self, text: str) -> None: ...
    def stream_problems(self, required: tuple[str, ...], stale_s: float) -> list[str]:
        """What is missing now among the required components' streams (empty: all live)."""
        ...

    def recorder_problem(self, handle: Any, stale_s: float) -> str | None:
        """Why the running recorder is not recording (None: it is)."""
        ...

    def reset_world(self) -> str | None:
        """Put a simulated robot back at the arena's start (its answer); None when none can (real robot)."""
        ...

    def start_pose(self, newer_than: float) -> dict[str, Any] | None:
        """The mocap's body pose (x, y, heading; world frame) of a frame exposed after ``newer_than``
        (time.time(), the ROS clock the bridge stamps with), None when none comes."""
        ...


@dataclass
class TrialOutcome:
    bag: Path
    repeat: int
    cycles_seen: int
    recorder_exit: int
    duration_s: float


def _return_to_start(stack: Stack, timeout_s: float) -> None:
    gs = stack.gait_state
    if not stack.wait(lambda: gs.updates > 0, 5.0):
        raise TrialError(f"no gait_state from {GAIT_NODE} within 5 s: is the gait generator running?")
    if gs.state != IDLE:
        stack.log(f"gait generator is {gs.state}: stopping it to return to the start pose")
        stack.stop_gait()
    if not stack.wait(lambda: gs.state == IDLE, timeout_s):
        raise TrialError(
            f"{GAIT_NODE} did not return to idle (straight pose) within {timeout_s:.0f} s (state {gs.state})"
        )


def _check_live(stack: Stack, plan: TrialPlan, n: int) -> None:
    """Refuse to start trial ``n`` unless every required stream is live (waits up to live_wait_s)."""
    problems: list[str] = []

    def live() -> bool:
        problems[:] = stack.stream_problems(plan.required, plan.stale_s)
        return not problems

    if not stack.wait(live, plan.live_wait_s):
        raise TrialError(f"not starting trial {n}: " + "; ".join(problems))


def mark_sidecar(bag: Path, **values: Any) -> None:
    """Add ``values`` to the trial's sidecar (written by the recorder); nothing when it has none."""
    side = read_sidecar(bag)
    if side is not None:
        write_sidecar(bag, {**side, **values})


def run_trial(plan: TrialPlan, stack: Stack, n: int, ask: Callable[[str], Any] = input) -> TrialOutcome:
    """One repeat: start pose, check the stack, record, gait for plan.cycles cycles, stop
    (docs/recording.md)."""
    gs = stack.gait_state
    params = plan.generator_parameters()
    ramp = float(params.get("ramp_s", 2.0))
    tag = f"trial {n}/{plan.repeats}"
    _return_to_start(stack, timeout_s=2 * ramp + 10.0)
    stack.set_gait_parameters(params)
    reset = stack.reset_world()  # a simulated robot goes back to the start as a real one is carried
    if reset is not None:
        stack.log(f"{tag}: {reset}")
    placed = time.time()  # a frame exposed after this shows the robot where it was placed
    stack.wait(lambda: False, plan.settle_s)  # hold the straight pose
    if plan.prompt:
        ask(f"trial {n}: place the robot at the start of arena {plan.arena!r}, then press Enter ")
        placed = time.time()
    _check_live(stack, plan, n)
    start = stack.start_pose(placed)
    name = bag_name(plan.date, plan.gait, plan.arena, n)
    info = {
        "gait": plan.gait,
        "gait_parameters": params,
        "cycles": plan.cycles,
        "repeat": n,
        "repeats": plan.repeats,
        "protocol": "oal trial",
        "checks_skipped": list(plan.allow_missing),
        # where this repeat began: measured by the mocap; `reset` says who put it there
        "start_pose": None if start is None else {**start,
                                                  "reset": reset or "placed by the experimenter"},
    }
    arena = plan.arena if plan.arena != "none" else None
    handle = None
    t0 = time.monotonic()
    shown = [-1]

    def watched(predicate: Callable[[], bool], timeout_s: float) -> bool:
        """stack.wait that aborts the trial when a stream or the recorder stops; shows cycle progress."""
        problems: list[str] = []

        def check() -> bool:
            if gs.state == RUNNING and gs.cycle != shown[0] and 0 <= gs.cycle < plan.cycles:
                shown[0] = gs.cycle
                stack.log(f"{tag}: cycle {gs.cycle + 1}/{plan.cycles}")
            if predicate():
                return True
            problems[:] = stack.stream_problems(plan.required, plan.stale_s)
            why = stack.recorder_problem(handle, plan.stale_s)
            if why:
                problems.append(why)
            return bool(problems)

        ok = stack.wait(check, timeout_s)
        if problems:
            raise TrialAborted(f"{tag} aborted: " + "; ".join(problems))
        return ok

    try:
        handle = stack.start_recorder(plan.output_dir, name, info, arena)
        gs.reset_run()
        stack.log(
            f"{tag}: {plan.gait} for {plan.cycles} cycles -> {name} "
            f"(live: {', '.join([*plan.required, 'recorder'])})"
        )
        stack.start_gait()
        if not watched(lambda: gs.was_running, ramp + 10.0):
            raise TrialError(f"{GAIT_NODE} did not reach 'running' within {ramp + 10:.0f} s of start")
        period = gs.period_s if math.isfinite(gs.period_s) else float(params.get("period_s", 4.0))
        budget = (plan.cycles + 1) * period + ramp + 10.0
        if not watched(lambda: gs.cycles_done(plan.cycles), budget):
            raise TrialError(
                f"{plan.cycles} cycles not done within {budget:.0f} s (state {gs.state}, cycle {gs.cycle})"
            )
        seen = gs.max_running_cycle + 1
        if gs.state == RUNNING:  # a generator that would run on: stop it after the cycles
            stack.stop_gait()
        if not watched(lambda: gs.state == IDLE, ramp + 10.0):
            raise TrialError(f"{GAIT_NODE} did not ramp out to idle within {ramp + 10:.0f} s")
        watched(lambda: False, plan.tail_s)
    except BaseException as exc:
        if handle is None:  # the recorder did not start (it cleans up after itself): no gait started
            raise
        first = next(iter(str(exc).splitlines()), "")
        why = str(exc) if isinstance(exc, TrialError) else f"interrupted ({type(exc).__name__}: {first})"
        # the error is raised on and said (whole, once) by the caller: the log names only its kind
        stack.log(
            f"trial {n} interrupted ({type(exc).__name__}): stopping the gait and the recorder; "
            f"{name} is incomplete"
        )
        try:
            try:
                stack.stop_gait()
                # keep recording the ramp-out to the straight pose (a second interrupt cuts it short)
                stack.wait(lambda: gs.state == IDLE, ramp + 2.0)
                stack.wait(lambda: False, 0.3)
            except TrialError as stop_exc:
                # e.g. the generator stopped with its launch when the driver died: the trial's own
                # reason stays the error; this is a note, not a second error
                stack.log(f"trial {n}: the gait could not be stopped ({stop_exc}); the generator is gone too")
        finally:
            stack.stop_recorder(handle)
            mark_sidecar(plan.output_dir / name, complete=False, aborted=why)
        raise
    code = stack.stop_recorder(handle)
    if code != 0:
        mark_sidecar(plan.output_dir / name, complete=False, aborted=f"recorder exited with {code}")
        raise TrialError(f"recorder of {name} exited with {code}: the bag may be incomplete")
    mark_sidecar(plan.output_dir / name, complete=True, aborted=None)
    out = TrialOutcome(
        bag=plan.output_dir / name,
        repeat=n,
        cycles_seen=min(seen, plan.cycles),
        recorder_exit=code,
        duration_s=time.monotonic() - t0,
    )
    stack.log(f"{tag} done: {out.cycles_seen} cycles in {out.duration_s:.1f} s -> {out.bag}")
    return out


def run_trials(plan: TrialPlan, stack: Stack, ask: Callable[[str], Any] = input) -> list[TrialOutcome]:
    """All repeats of the plan; bag numbers continue after any bags of the same day/gait/arena."""
    first = next_index(plan.output_dir, plan.date, plan.gait, plan.arena)
    return [run_trial(plan, stack, n, ask) for n in range(first, first + plan.repeats)]
