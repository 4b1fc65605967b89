"""The mock world: simulated servos -> simulated body among posts -> simulated Motive.

Closes the loop of the simulated stack. The mock bus process streams its servos'
present positions (JSON over UDP, see :mod:`oal_driver.mock.bus_server`); this process
turns them into yaw joint angles with the one tick convention
(:mod:`oal_driver.protocol.units`, directions and offsets from the robot description),
steps the quasi-static body among the arena's obstacles (:class:`oal_sim.world.World`)
and serves the eight midline markers to the mocap bridge through an embedded NatNet
server (:class:`oal_tracking.natnet.sim.NatNetServer`). The commands therefore take
exactly the robot's path: gait node -> driver -> serial bus -> servos -> body -> mocap.

Load feedback: after every reading the servo torques of the last step
(``StepResult.joint_torque_nm``, N m, + = driving the joint angle positive) go back to the mock
bus (:class:`ServoLoadSender`, the bus's ``--load-udp`` port) in each servo's own sense
(``direction`` of the robot description), so the servos' present load register and the
driver's ``joint_states`` effort carry the simulated torque.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import queue
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

from oal_description.compliance import NAMES as COMPLIANCE_NAMES
from oal_description.compliance import Compliance, ComplianceError
from oal_description.robot import Robot
from oal_driver.protocol.units import ticks_to_rad
from oal_sim.lcp import ContactSolveError
from oal_sim.world import StepResult, World, WorldError

if TYPE_CHECKING:
    from oal_sim.mujoco_world import MujocoStepper


class MockWorldError(RuntimeError):
    """The mock world cannot run (bad servo state, a robot inside an obstacle, ...)."""


@dataclass(frozen=True)
class ServoReading:
    """One state datagram of the mock bus: its send time, each servo's present position and (when the
    bus sends them) its compliance registers."""

    t: float
    present_ticks: dict[int, int]
    compliance: dict[int, tuple[int, ...]] | None = None  # register values in COMPLIANCE_NAMES order


def parse_state_datagram(data: bytes) -> ServoReading:
    """Decode the mock bus's state datagram; raises MockWorldError on anything malformed."""
    try:
        msg = json.loads(data)
        t = float(msg["t"])
        present = {int(k): int(v) for k, v in msg["present_position"].items()}
        compliance = None
        if all(n in msg for n in COMPLIANCE_NAMES):  # checked when they change (MockWorld)
            compliance = {int(k): tuple(int(msg[n][k]) for n in COMPLIANCE_NAMES)
                          for k in msg["present_position"]}
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise MockWorldError(f"malformed mock-bus state datagram: {exc}") from None
    if not math.isfinite(t):
        raise MockWorldError("mock-bus state datagram has a non-finite time")
    return ServoReading(t, present, compliance)


def yaw_angles(robot: Robot, present_ticks: dict[int, int]) -> np.ndarray:
    """Yaw joint angles (rad, head to tail) of the servos' present positions."""
    missing = [j.servo_id for j in robot.yaw_joints if j.servo_id not in present_ticks]
    if missing:
        raise MockWorldError(f"mock-bus state lacks yaw servo ids {missing}")
    return np.array([ticks_to_rad(present_ticks[j.servo_id], j.direction, j.offset_ticks)
                     for j in robot.yaw_joints])


class ServoStateListener:
    """Receives the mock bus's state datagrams on a loopback UDP port; keeps the newest."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.1)
        self.malformed = 0

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def receive(self, timeout_s: float) -> ServoReading | None:
        """The newest reading that arrives within timeout_s (older queued ones are skipped)."""
        queued = self.receive_all(timeout_s)
        return queued[-1] if queued else None

    def receive_all(self, timeout_s: float) -> list[ServoReading]:
        """Every reading queued, oldest first (waits up to timeout_s for the first)."""
        self.sock.settimeout(timeout_s)
        queued: list[ServoReading] = []
        try:
            while True:
                data = self.sock.recv(65536)
                try:
                    queued.append(parse_state_datagram(data))
                except MockWorldError:
                    self.malformed += 1
                self.sock.settimeout(0.0)  # drain what is queued, then return
        except (TimeoutError, BlockingIOError):
            pass
        return queued

    def close(self) -> None:
        self.sock.close()


class ServoLoadSender:
    """Sends the yaw joint torques (N m, joint sense) to the mock bus's load port, per servo id."""

    def __init__(self, robot: Robot, port: int, host: str = "127.0.0.1") -> None:
        self.robot = robot
        self.dest = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent = 0

    def datagram(self, t: float, torque_nm: np.ndarray) -> bytes:
        """JSON {"t", "torque_nm": {servo id: N m in the servo's CCW (increasing ticks) sense}}."""
        joints = self.robot.yaw_joints
        if len(torque_nm) != len(joints):
            raise MockWorldError(f"need {len(joints)} yaw joint torques, got {len(torque_nm)}")
        return json.dumps({"t": t, "torque_nm": {str(j.servo_id): float(j.direction * tau)
                                                 for j, tau in zip(joints, torque_nm, strict=True)}}).encode()

    def send(self, t: float, torque_nm: np.ndarray) -> None:
        try:
            self.sock.sendto(self.datagram(t, torque_nm), self.dest)
            self.sent += 1
        except OSError:
            pass  # the bus went away: the supervisor reports its exit

    def close(self) -> None:
        self.sock.close()


class LatestMarkers:
    """Marker source for the NatNet server: the newest simulated markers, thread safe."""

    def __init__(self, markers_xy: np.ndarray, height_m: float) -> None:
        self._lock = threading.Lock()
        self.height_m = height_m
        self._pos = self._lift(markers_xy)

    def _lift(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return np.column_stack([xy, np.full(len(xy), self.height_m)])

    def update(self, markers_xy: np.ndarray) -> None:
        pos = self._lift(markers_xy)
        with self._lock:
            self._pos = pos

    def reset(self, markers_xy: np.ndarray) -> None:
        """Show these markers at once (the body was put there, it did not move there)."""
        self.update(markers_xy)

    def follow(self, t: np.ndarray, markers_xy: np.ndarray) -> None:
        """The body's path since the last update: (K,) times, (K, N, 2) markers; shows the last."""
        self.update(markers_xy[-1])

    def mark(self) -> int:
        """A mark of the path given so far: reached(mark) once all of it has been shown."""
        return 0

    def reached(self, mark: int) -> bool:
        """This source shows a path at once."""
        return True

    def markers(self, frame_index: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            pos = self._pos.copy()
        return pos, np.ones(len(pos), dtype=bool)


class MarkerPlayback(LatestMarkers):
    """Marker source that plays the body's path back with no marker moving more than max_move_m per frame.

    The quasi-static world has no time scale for a snap (a preloaded body released at once) and the
    mock world can fall behind the servo stream: either would make one frame's markers jump by
    centimetres. A real body passes through the states between; this source shows them, each frame
    advancing along the queued path as far as the bound allows (then it catches up): docs/simulator.md.
    """

    def __init__(self, markers_xy: np.ndarray, height_m: float, max_move_m: float) -> None:
        if not (math.isfinite(max_move_m) and max_move_m > 0):
            raise MockWorldError(f"max_move_m must be a finite length > 0, got {max_move_m}")
        super().__init__(markers_xy, height_m)
        self.max_move_m = float(max_move_m)
        self._queue: deque[tuple[float, np.ndarray]] = deque()
        self._shown_t = -math.inf
        self.max_lag_s = 0.0  # the longest the shown body was behind the simulated one (s of its time)
        self._pieces_in = self._pieces_out = 0  # pieces of path queued and shown (mark, reached)
        self.behind_frames = 0  # frames that ended still behind the simulated body

    def reset(self, markers_xy: np.ndarray) -> None:
        with self._lock:
            self._queue.clear()
            self._pieces_out = self._pieces_in
        self.update(markers_xy)

    def follow(self, t: np.ndarray, markers_xy: np.ndarray) -> None:
        pieces = [(float(tk), self._lift(xy)) for tk, xy in zip(t, markers_xy, strict=True)]
        with self._lock:
            self._queue.extend(pieces)
            self._pieces_in += len(pieces)

    def mark(self) -> int:
        with self._lock:
            return self._pieces_in

    def reached(self, mark: int) -> bool:
        with self._lock:
            return self._pieces_out >= mark

    def markers(self, frame_index: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            start = self._pos
            shown = start
            while self._queue:
                t_next, nxt = self._queue[0]
                d = float(np.max(np.linalg.norm(nxt[:, :2] - start[:, :2], axis=1)))
                if d <= self.max_move_m:
                    shown = nxt
                    self._shown_t = t_next
                    self._queue.popleft()
                    self._pieces_out += 1
                    continue
                if shown is start:  # a piece longer than the bound: go part of the way (straight)
                    shown = start + (nxt - start) * (self.max_move_m / d)
                break
            if self._queue:
                self.behind_frames += 1
                if math.isfinite(self._shown_t):
                    self.max_lag_s = max(self.max_lag_s, self._queue[-1][0] - self._shown_t)
            self._pos = shown
            pos = shown.copy()
        return pos, np.ones(len(pos), dtype=bool)


class MockWorld:
    """Steps the world from servo readings and keeps the marker source current."""

    def __init__(self, robot: Robot, world: World | MujocoStepper, markers: LatestMarkers,
                 truth_csv: IO[str] | None = None, max_step_s: float = 0.05, hold_start_shape: bool = False,
                 loads: ServoLoadSender | None = None, piece_m: float = 0.002) -> None:
        self.robot = robot
        # the path shown to the markers is cut in pieces no marker moves more than piece_m along
        self.piece_m = piece_m
        # hold_start_shape: the body starts in the world's shape (e.g. --post-at) and the servos
        # drive it from there; otherwise the first reading puts the body in the servos' shape
        self.hold_start_shape = hold_start_shape
        self.joint_torque_nm = np.zeros(len(robot.yaw_joints))  # the servos' simulated torque (N m), newest
        self.world = world
        self.markers = markers
        self.max_step_s = max_step_s
        self.steps = 0
        self.refined_steps = 0  # intervals that needed finer steps to solve their contacts
        self.max_penetration_m = 0.0
        self.loads = loads
        self.max_torque_nm = 0.0
        self._last: tuple[float, np.ndarray] | None = None
        # the state a trial starts from (reset_to_start); resets asked for from another thread wait in
        # a queue for the stepping loop (a lock would starve: the loop takes it back at once)
        self._initial_state = copy.deepcopy(world.state)
        self._reset_requests: queue.SimpleQueue[tuple[threading.Event, list[np.ndarray]]]
        self._reset_requests = queue.SimpleQueue()
        self.resets = 0
        self.reset_mark = 0
        self._reset_t = -math.inf  # servo readings sent before the last reset are not applied
        # the last state whose markers went to the marker source: (time, pose, actual joint angles)
        self._shown: tuple[float, np.ndarray, np.ndarray] = (0.0, world.state.pose.copy(),
                                                             world.state.r.copy())
        self._csv = csv.writer(truth_csv) if truth_csv is not None else None
        # the servos' compliance registers as first seen (the World's law stands for them) and now
        self._compliance0: tuple[tuple[int, ...], ...] | None = None
        self._compliance: tuple[tuple[int, ...], ...] | None = None
        self.compliance_changes = 0
        if self._csv is not None:
            n_markers = len(robot.marker_s_m)
            self._csv.writerow(["t", "x", "y", "heading", "n_contacts", "min_gap_m",
                                *[f"r{j.name.split('_')[-1]}" for j in robot.yaw_joints],
                                *[f"m{k}_{c}" for k in range(1, n_markers + 1) for c in "xy"],
                                *[f"tau{j.name.split('_')[-1]}_nm" for j in robot.yaw_joints], "t_sent"])

    def apply(self, reading: ServoReading) -> StepResult | None:
        """Advance the body with the servos following this reading (the first one only sets the shape).

        The servos' present positions are their set points (the mock bus moves them at the moving
        speed); the world's AX-12A model adds compliance and the torque limit, so the body's
        actual joint angles can lag them (the markers show the actual body)."""
        r = yaw_angles(self.robot, reading.present_ticks)
        self._follow_compliance(reading)
        if self._last is None:
            if not self.hold_start_shape:
                self.world.set_shape(r)
            self._last = (reading.t, r)
            if self.resets:  # carried back: the markers go on from where the reset's path takes them
                st = self.world.state
                self.markers.follow(*self._marker_path([(reading.t, st.pose.copy(), st.r.copy())]))
                return None
            self._shown = (reading.t, self.world.state.pose.copy(), self.world.state.r.copy())
            self.markers.reset(self.world.markers())
            return None
        t0, r0 = self._last
        dt = reading.t - t0
        if dt <= 0:
            return None
        saved = copy.deepcopy(self.world.state)
        # A gap in the stream (start-up, a paused process) is taken in bounded sub-steps.
        n = max(1, math.ceil(dt / self.max_step_s))
        try:
            result, path = self._advance(t0, r0, r, dt, n)
        except (ContactSolveError, WorldError):
            # many simultaneous contacts can defeat one contact solve; retry the interval from
            # the same state in finer steps, and fail loudly if that does not help either
            self.world.state = saved
            self.refined_steps += 1
            result, path = self._advance(t0, r0, r, dt, 8 * n)
        if not np.all(np.isfinite(self.world.state.pose)):
            raise MockWorldError(f"the simulated body left the plane of numbers at t={reading.t:.3f}: "
                                 f"pose {self.world.state.pose.tolist()}")
        self._last = (reading.t, r)
        if self.world.servo.stiff:
            self.world.set_shape(r)
        self.steps += 1
        self.joint_torque_nm = result.joint_torque_nm.copy()
        path[-1] = (reading.t, self.world.state.pose.copy(), self.world.state.r.copy())
        self.markers.follow(*self._marker_path(path))
        tau: np.ndarray | None = None
        t_sent: float | None = None  # wall time the torques went to the bus (t is the reading's)
        if result is not None:
            if self.loads is not None:
                tau = result.joint_torque_nm
                self.max_torque_nm = max(self.max_torque_nm, float(np.max(np.abs(tau))))
                t_sent = time.time()
                self.loads.send(reading.t, tau)
            self.max_penetration_m = max(self.max_penetration_m, -min(0.0, result.min_gap))
            if self._csv is not None:
                pose = result.pose
                gap = result.min_gap if math.isfinite(result.min_gap) else ""
                self._csv.writerow([f"{reading.t:.6f}", f"{pose[0]:.6f}", f"{pose[1]:.6f}", f"{pose[2]:.6f}",
                                    int(np.count_nonzero(result.force > 0)), gap, *[f"{x:.5f}" for x in r],
                                    *[f"{v:.6f}" for v in self.world.markers().reshape(-1)],
                                    *([f"{x:.5f}" for x in tau] if tau is not None else [""] * len(r)),
                                    "" if t_sent is None else f"{t_sent:.6f}"])
        return result

    def _follow_compliance(self, reading: ServoReading) -> None:
        """The World's servo law follows the yaw servos' compliance registers once they change from
        those first seen (which the World's own law stands for: robot.yaml's servo, docs/compliance.md)."""
        if reading.compliance is None or self.world.servo.stiff:
            return
        try:
            now = tuple(reading.compliance[j.servo_id] for j in self.robot.yaw_joints)
        except KeyError as exc:
            raise MockWorldError(f"mock-bus state lacks the compliance of servo {exc}") from None
        if self._compliance0 is None:
            self._compliance0 = self._compliance = now
            return
        if now == self._compliance:
            return
        try:
            regs = [Compliance.from_mapping(dict(zip(COMPLIANCE_NAMES, v, strict=True)),
                                            f"servo {j.servo_id}")
                    for v, j in zip(now, self.robot.yaw_joints, strict=True)]
        except ComplianceError as exc:
            raise MockWorldError(f"mock-bus compliance registers: {exc}") from None
        if not isinstance(self.world, World):  # MuJoCo builds its servos once, from robot.yaml
            raise MockWorldError("the servos' compliance registers changed at run time: the mujoco "
                                 "engine keeps robot.yaml's servo law; run-time compliance needs the "
                                 "quasistatic engine")
        self._compliance = now
        self.compliance_changes += 1
        self.world.set_servo(regs)

    def _advance(self, t0: float, r0: np.ndarray, r: np.ndarray, dt: float,
                 n: int) -> tuple[StepResult, list[tuple[float, np.ndarray, np.ndarray]]]:
        """Move the body from servo angles r0 to r over dt seconds in n exponential-midpoint steps;
        also returns (time, pose, actual joint angles) at the end of each step."""
        h = dt / n
        rdot = (r - r0) / dt
        result: StepResult | None = None
        path = []
        for k in range(n):
            r_start = r0 + rdot * (k * h)
            result = self.world.step(r_start + 0.5 * h * rdot, rdot, h, r_start=r_start)
            path.append((t0 + (k + 1) * h, result.pose.copy(), result.r.copy()))
        assert result is not None
        return result, path

    def _marker_path(self, path: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """Times and markers of the body passing from the last shown state through ``path``, in
        pieces along which no marker moves more than piece_m (pose and joint angles interpolated)."""
        t_prev, pose_prev, r_prev = self._shown
        m_prev = self.world.markers_at(r_prev[None, :], pose_prev[None, :])[0]
        times, marks = [], []
        for t, pose, r in path:
            m = self.world.markers_at(r[None, :], pose[None, :])[0]
            k = max(1, math.ceil(float(np.max(np.linalg.norm(m - m_prev, axis=1))) / self.piece_m))
            s = np.arange(1, k + 1)[:, None] / k
            times.append(t_prev + s[:, 0] * (t - t_prev))
            marks.append(self.world.markers_at(r_prev + s * (r - r_prev), pose_prev + s * (pose - pose_prev)))
            t_prev, pose_prev, r_prev, m_prev = t, pose, r, m
        self._shown = (t_prev, pose_prev, r_prev)
        return np.concatenate(times), np.concatenate(marks)

    def run(self, listener: ServoStateListener, stop: threading.Event, idle_timeout_s: float = 0.5) -> None:
        """Follow the servo stream until stop is set (checked between readings: a world far behind
        the stream, e.g. MuJoCo's on a loaded machine, still stops at once)."""
        while not stop.is_set():
            for reading in self.catch_up(listener.receive_all(idle_timeout_s)):
                if stop.is_set():
                    break
                self._serve_resets()
                if reading.t >= self._reset_t:  # sent after the last reset
                    self.apply(reading)
            self._serve_resets()

    def request_reset(self, timeout_s: float = 10.0) -> np.ndarray:
        """reset_to_start from another thread (the reset service): done by the stepping loop of run
        between two readings; returns the pose, MockWorldError if the loop did not get to it."""
        done, box = threading.Event(), list[np.ndarray]()
        self._reset_requests.put((done, box))
        if not done.wait(timeout_s):
            raise MockWorldError(f"the mock world did not get to the reset within {timeout_s:g} s")
        return np.asarray(box[0])

    def _serve_resets(self) -> None:
        while not self._reset_requests.empty():
            done, box = self._reset_requests.get()
            box.append(self.reset_to_start())
            done.set()

    def reset_to_start(self) -> np.ndarray:
        """Put the body back in its start state (the arena's start pose, the start shape), as an
        experimenter carries the robot back before a trial: the markers travel there (the marker
        source's speed bound: no jump for the bridge's continuity gate), in the servos' present shape
        as at launch (the start shape with hold_start_shape). In the stepping thread (from another one:
        request_reset). Returns the pose."""
        self.world.state = copy.deepcopy(self._initial_state)
        self.world.set_shape(self.world.state.r)  # also drops the world's caches of the old state
        # the world may lag the servo stream: readings sent before now belong to the last trial
        self._reset_t = time.time()  # the mock bus stamps its readings with time.time()
        self._last = None  # the next reading sets the servos' shape, as at launch
        st = self.world.state
        self.markers.follow(*self._marker_path([(self._shown[0], st.pose.copy(), st.r.copy())]))
        self.reset_mark = self.markers.mark()  # the markers are back at the start once this is reached
        self.resets += 1
        return np.asarray(st.pose.copy())

    def catch_up(self, queued: list[ServoReading]) -> list[ServoReading]:
        """The queued readings to step through: when the world fell behind the stream, every one at
        least max_step_s after the one before, and the newest (the body follows the servos' path, not
        a straight line from where it was to where the servos are now)."""
        t = -math.inf if self._last is None else self._last[0]
        out = []
        for k, reading in enumerate(queued):
            if reading.t - t >= self.max_step_s or k == len(queued) - 1:
                out.append(reading)
                t = reading.t
        return out


def open_truth_csv(path: str | Path | None) -> IO[str] | None:
    if path is None:
        return None
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return open(p, "w", newline="", buffering=1)  # noqa: SIM115 - closed by the caller
