"""The driver's control logic over an :class:`~oal_driver.bus.Ax12Bus`. No rclpy.

Per cycle: the goals of ALL servos go out in one SYNC_WRITE (pitch joints at the
straight pose, yaw joints from the last accepted command, clamped and reported),
then the chosen servos are read back one READ each. :meth:`Controller.joint_state` is
every joint each cycle, whatever was read: the latest reading of each servo (flagged
stale in the diagnostics when older than ``stale_after_s``), a pitch joint that is
not read back at its held goal (0 rad). Commands are checked before
they can reach the bus: wrong or pitch joint names, NaN/inf and length mismatches
reject the whole message; angles beyond a joint's limit are clamped and reported.
No fresh command for ``command_timeout_s`` -> every yaw joint holds where it is.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from oal_description.compliance import Compliance
from oal_driver.bus import Ax12Bus, BusError, Feedback, ServoJoint
from oal_driver.protocol import packet as p1
from oal_driver.protocol.units import load_to_effort_nm, present_speed_to_rad_s, ticks_to_rad

if TYPE_CHECKING:
    from oal_description.robot import Robot

READ_MODES = ("all", "yaw", "rotating", "none")
OK, WARN, ERROR = 0, 1, 2


@dataclass
class CommandResult:
    accepted: bool
    message: str = ""
    clamped: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (asked, applied)


@dataclass
class JointSample:
    name: str
    position: float
    velocity: float
    effort: float


@dataclass
class Status:
    """One diagnostic status, independent of diagnostic_msgs."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str]


@dataclass(frozen=True)
class Reading:
    """The latest reading of one joint and when it was taken (controller clock)."""

    sample: JointSample
    at: float


class Controller:
    def __init__(self, bus: Ax12Bus, read_mode: str = "yaw", read_count: int = 3,
                 command_timeout_s: float = 0.5, health_every: int = 5, stale_after_s: float = 0.5,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if read_mode not in READ_MODES:
            raise ValueError(f"read mode {read_mode!r} is not one of {READ_MODES}")
        self.bus = bus
        self.joints = bus.joints
        self.yaw = {j.name: j for j in self.joints if j.axis == "yaw"}
        self.pitch = {j.name for j in self.joints if j.axis == "pitch"}
        self.read_mode = read_mode
        self.read_count = max(1, read_count)
        self.command_timeout_s = command_timeout_s
        self.health_every = health_every
        self.stale_after_s = stale_after_s
        self.clock = clock
        self.readings: dict[str, Reading] = {}  # latest reading per joint name
        self.goal_rad = dict.fromkeys(self.yaw, 0.0)
        self.goal_ticks = {j.servo_id: j.straight() for j in self.joints}
        self.last_command: float | None = None
        self.torque_requested = False
        self.holding = False
        self.cycles = 0
        self.rejected = 0
        self.clamped_total = 0
        self.last_clamped: dict[str, tuple[float, float]] = {}
        self.last_reject = ""
        self._rotor = 0
        self._health_rotor = 0
        self._rate_mark = (clock(), 0, 0)  # (t, cycles, wire bytes)
        self.loop_rate_hz = 0.0
        self.utilisation = 0.0
        self.compliance: Compliance | None = None  # the registers last written to every servo

    # -- start-up -----------------------------------------------------------------------------
    def start(self, startup_speed_rad_s: float, control_speed_rad_s: float, settle_timeout_s: float,
              log: Callable[[str], None] = print, compliance: Compliance | None = None) -> list[str]:
        """Ping + model check, configure (with the compliance registers, given), move slowly to the
        straight pose, torque on.

        Returns warnings (servos that did not settle); raises BusError/StartupError.
        """
        self.bus.check_servos()
        self.bus.configure(startup_speed_rad_s, compliance)
        self.compliance = compliance
        self.bus.sync_write_goals(self.goal_ticks)
        self.torque_requested = True  # from here on, exit paths must turn torque off
        failed = self.bus.set_torque(True)
        if failed:
            names = ", ".join(f"{self.bus.by_id[i].name} (id {i})" for i in failed)
            raise BusError(f"torque enable not acknowledged by {names}")
        log(f"moving to the straight pose at {startup_speed_rad_s:.2f} rad/s")
        warnings = self._settle(settle_timeout_s)
        self.bus.set_moving_speed(control_speed_rad_s)
        return warnings

    def _settle(self, timeout_s: float) -> list[str]:
        deadline = self.clock() + timeout_s
        pending = {j.servo_id for j in self.joints}
        while pending and self.clock() < deadline:
            for sid in sorted(pending):
                fb = self.bus.read_feedback(sid)
                if fb is not None:
                    self._remember(self._sample(sid, fb))
                if fb is not None and abs(fb.position - self.goal_ticks[sid]) <= 2:
                    pending.discard(sid)
            if pending:
                time.sleep(0.02)
        return [f"{self.bus.by_id[s].name} (id {s}) did not reach the straight pose within {timeout_s:.1f} s"
                for s in sorted(pending)]

    # -- commands -----------------------------------------------------------------------------
    def command(self, names: Sequence[str], positions: Sequence[float]) -> CommandResult:
        """Check a joint_commands message and take it (whole) or reject it (whole)."""
        result = self._check(list(names), [float(p) for p in positions])
        if not result.accepted:
            self.rejected += 1
            self.last_reject = result.message
            return result
        for name, pos in zip(names, positions, strict=True):
            j = self.yaw[name]
            self.goal_rad[name] = min(j.limit_rad, max(-j.limit_rad, float(pos)))
        self.last_clamped = result.clamped
        self.clamped_total += len(result.clamped)
        self.last_command = self.clock()
        self.holding = False
        return result

    def _check(self, names: list[str], positions: list[float]) -> CommandResult:
        yaw_list = ", ".join(self.yaw)
        if len(names) != len(positions):
            return CommandResult(False, f"rejected: {len(names)} names but {len(positions)} positions")
        if not names:
            return CommandResult(False, f"rejected: empty command (expected yaw joints {yaw_list})")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            return CommandResult(False, f"rejected: joint names repeated: {dup}")
        pitch = [n for n in names if n in self.pitch]
        if pitch:
            return CommandResult(False, f"rejected: {pitch} are pitch joints, held straight by the driver; "
                                        f"only yaw joints can be commanded ({yaw_list})")
        unknown = [n for n in names if n not in self.yaw]
        if unknown:
            return CommandResult(False, f"rejected: unknown joint names {unknown}; expected yaw joints "
                                        f"{yaw_list}")
        bad = [f"{n}={p}" for n, p in zip(names, positions, strict=True) if not math.isfinite(p)]
        if bad:
            return CommandResult(False, f"rejected: non-finite positions {bad}; nothing sent")
        clamped = {}
        for n, p in zip(names, positions, strict=True):
            lim = self.yaw[n].limit_rad
            if abs(p) > lim:
                clamped[n] = (p, math.copysign(lim, p))
        msg = ""
        if clamped:
            msg = "clamped to the joint limits: " + ", ".join(
                f"{n} {a:+.3f} -> {b:+.3f} rad" for n, (a, b) in clamped.items()
            )
        return CommandResult(True, msg, clamped)

    # -- the cycle ------------------------------------------------------------------------------
    def command_state(self) -> str:
        if self.last_command is None:
            return "waiting"
        return "timeout" if self.holding else "ok"

    def _watchdog(self) -> bool:
        """True when the command just timed out (switch to holding the present position)."""
        if self.last_command is None or self.holding:
            return False
        if self.clock() - self.last_command <= self.command_timeout_s:
            return False
        self.holding = True
        for name, j in self.yaw.items():
            fb = self.bus.counters[j.servo_id].last_feedback
            if fb is not None:
                self.goal_rad[name] = ticks_to_rad(fb.position, j.direction, j.offset_ticks)
        return True

    def _goals(self) -> dict[int, int]:
        goals = {}
        for j in self.joints:
            if j.axis == "yaw":
                goals[j.servo_id] = j.goal_ticks(self.goal_rad[j.name])[0]
            else:
                goals[j.servo_id] = j.straight()
        return goals

    def _ids_to_read(self) -> list[int]:
        if self.read_mode == "none":
            return []
        if self.read_mode == "all":
            return [j.servo_id for j in self.joints]
        if self.read_mode == "yaw":
            return [j.servo_id for j in self.yaw.values()]
        n = len(self.joints)
        ids = [self.joints[(self._rotor + k) % n].servo_id for k in range(min(self.read_count, n))]
        self._rotor = (self._rotor + self.read_count) % n
        return ids

    def cycle(self) -> tuple[list[JointSample], bool]:
        """One control cycle; returns (fresh joint samples, whether the command just timed out)."""
        timed_out = self._watchdog()
        self.goal_ticks = self._goals()
        self.bus.sync_write_goals(self.goal_ticks)
        samples = []
        for sid in self._ids_to_read():
            failing = self.bus.failing(sid)
            if failing and self.cycles % 10:
                continue  # persistently failing: try it only every 10th cycle, without retries
            fb = self.bus.read_feedback(sid, retries=0 if failing else None)
            if fb is not None:
                samples.append(self._remember(self._sample(sid, fb)))
        if self.health_every and self.cycles % self.health_every == 0:
            sid = self.joints[self._health_rotor % len(self.joints)].servo_id
            self._health_rotor += 1
            if not self.bus.failing(sid):
                self.bus.read_health(sid)
        self.cycles += 1
        self._update_rates()
        return samples, timed_out

    def _remember(self, sample: JointSample) -> JointSample:
        self.readings[sample.name] = Reading(sample, self.clock())
        return sample

    def _read_back(self, axis: str) -> bool:
        """Whether the read mode reads joints of this axis in the running loop."""
        return self.read_mode in ("all", "rotating") or (self.read_mode == "yaw" and axis == "yaw")

    def joint_state(self) -> list[JointSample]:
        """Every joint, head to tail: its latest reading; a pitch joint not read back (or not
        yet read) at its held goal, 0 rad, with velocity and effort NaN (not measured)."""
        out = []
        for j in self.joints:
            reading = self.readings.get(j.name)
            if j.axis == "pitch" and (reading is None or not self._read_back(j.axis)):
                out.append(JointSample(j.name, 0.0, math.nan, math.nan))
            elif reading is None:
                out.append(JointSample(j.name, self.goal_rad.get(j.name, 0.0), math.nan, math.nan))
            else:
                out.append(reading.sample)
        return out

    def feedback_status(self, name: str, axis: str) -> tuple[bool, str]:
        """(stale?, what joint_state reports for this joint) for the diagnostics."""
        reading = self.readings.get(name)
        if axis == "pitch" and (reading is None or not self._read_back(axis)):
            return False, f"held goal 0 rad (read_back={self.read_mode} does not read pitch joints)"
        if reading is None:
            return True, "never read: goal reported"
        age = self.clock() - reading.at
        if age > self.stale_after_s:
            return True, f"stale: last read {age:.2f} s ago (read_back={self.read_mode})"
        return False, f"read {age:.3f} s ago"

    def _sample(self, sid: int, fb: Feedback) -> JointSample:
        j = self.bus.by_id[sid]
        return JointSample(
            j.name,
            ticks_to_rad(fb.position, j.direction, j.offset_ticks),
            present_speed_to_rad_s(fb.speed, j.direction),
            load_to_effort_nm(fb.load, j.direction),
        )

    def _update_rates(self) -> None:
        now = self.clock()
        t0, c0, b0 = self._rate_mark
        if now - t0 >= 1.0:
            self.loop_rate_hz = (self.cycles - c0) / (now - t0)
            self.utilisation = self.bus.utilisation(b0, t0, now)
            self._rate_mark = (now, self.cycles, self.bus.bus.wire_bytes)

    # -- alarms and shutdown ----------------------------------------------------------------------
    def alarmed(self) -> list[int]:
        mask = p1.ERR_OVERLOAD | p1.ERR_OVERHEATING
        return [sid for sid, c in self.bus.counters.items() if c.error_bits & mask]

    def recover(self) -> dict[int, bool]:
        """Write the torque limit back (and torque on) on every servo reporting an alarm."""
        limit = None if self.compliance is None else self.compliance.torque_limit
        return {sid: self.bus.recover(sid, limit) for sid in self.alarmed()}

    def set_compliance(self, target: Compliance) -> list[str]:
        """Write the compliance registers that differ to every servo; the problems (empty = done)."""
        problems = self.bus.write_compliance(target, self.compliance)
        self.compliance = None if problems else target  # after a partial write: rewrite all next time
        return problems

    # -- diagnostics --------------------------------------------------------------------------------
    def statuses(self, node: str = "ax12_driver") -> list[Status]:
        out = []
        for j in self.joints:
            c = self.bus.counters[j.servo_id]
            errs = p1.error_names(c.error_bits)
            failing = self.bus.failing(j.servo_id)
            stale, feedback = self.feedback_status(j.name, j.axis)
            level = (
                ERROR
                if failing or ({"overload", "overheating"} & set(errs))
                else (WARN if errs or stale else OK)
            )
            if failing:
                msg = (f"not answering ({c.consecutive_failures} failed transactions in a row, "
                       f"last: {c.last_result})")
            elif errs:
                msg = "servo reports " + ", ".join(errs)
                if {"overload", "overheating"} & set(errs):
                    msg += " (alarm shutdown: torque off; call ~/recover after removing the cause)"
            elif stale:
                msg = f"joint_states {feedback}"
            else:
                msg = "ok"
            fb = c.last_feedback
            values = {
                "servo_id": str(j.servo_id),
                "axis": j.axis,
                "goal_ticks": str(self.goal_ticks[j.servo_id]),
                "present_ticks": str(fb.position) if fb else "unknown",
                "error_bits": str(c.error_bits),
                "errors": ",".join(errs) or "none",
                "temperature_c": "unknown" if c.temperature_c is None else str(c.temperature_c),
                "voltage_v": "unknown" if c.voltage_v is None else f"{c.voltage_v:.1f}",
                "transactions": str(c.transactions),
                "retries": str(c.retries),
                "comm_failures": str(c.failures),
                "consecutive_failures": str(c.consecutive_failures),
                "last_result": c.last_result,
                "joint_states": feedback,
            }
            out.append(Status(f"{node}: {j.name}", level, msg, f"AX-12A id {j.servo_id}", values))
        state = self.command_state()
        if state == "timeout":
            cmsg, clevel = (
                f"command timeout: no joint_commands for {self.command_timeout_s} s, holding position",
                WARN,
            )
        elif state == "waiting":
            cmsg, clevel = "waiting for joint_commands, holding the straight pose", OK
        elif self.last_clamped:
            cmsg, clevel = (
                "clamped to the joint limits: "
                + ", ".join(f"{n} {a:+.3f} -> {b:+.3f} rad" for n, (a, b) in self.last_clamped.items()),
                WARN,
            )
        else:
            cmsg, clevel = "ok", OK
        out.append(
            Status(
                f"{node}: commands",
                clevel,
                cmsg,
                "joint_commands",
                {
                    "state": state,
                    "rejected": str(self.rejected),
                    "last_rejected": self.last_reject or "none",
                    "clamped_total": str(self.clamped_total),
                    "clamped_last": ",".join(self.last_clamped) or "none",
                    "timeout_s": str(self.command_timeout_s),
                },
            )
        )
        b = self.bus.bus
        out.append(
            Status(
                f"{node}: bus",
                OK,
                f"{self.loop_rate_hz:.1f} Hz, bus {100 * self.utilisation:.1f} % busy",
                self.bus.port_name,
                {
                    "loop_rate_hz": f"{self.loop_rate_hz:.2f}",
                    "bus_utilisation": f"{self.utilisation:.4f}",
                    "cycles": str(self.cycles),
                    "sync_writes": str(b.sync_writes),
                    "reads": str(b.reads),
                    "writes": str(b.writes),
                    "baud": str(self.bus.baud),
                    "read_mode": self.read_mode,
                    "latency_timer_ms": str(self.bus.latency_timer_ms),
                },
            )
        )
        return out


def joints_from_robot(robot: Robot, overrides: dict[str, dict[str, float]] | None = None) -> list[ServoJoint]:
    """ServoJoints from the robot description with per-joint overrides (node parameters)."""
    overrides = overrides or {}
    out = []
    for j in robot.joints:
        o = overrides.get(j.name, {})
        out.append(
            ServoJoint(
                name=j.name,
                axis=j.axis,
                servo_id=int(o.get("servo_id", j.servo_id)),
                direction=int(o.get("direction", j.direction)),
                offset_ticks=int(o.get("offset_ticks", j.offset_ticks)),
                limit_rad=float(o.get("limit_rad", j.limit_rad)),
            )
        )
    return out
