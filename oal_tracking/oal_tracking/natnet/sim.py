"""A stand-in Motive server: speaks NatNet (handshake, MODELDEF, frames) on UDP, with faults.

What it streams, unicast/multicast and the faults: docs/mocap.md.
"""

from __future__ import annotations

import contextlib
import csv
import math
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from oal_description.chain import Chain
from oal_description.modes import serpenoid_basis
from oal_description.robot import load_robot
from oal_tracking.frames import ros_to_motive
from oal_tracking.midline import markers_on_chain
from oal_tracking.natnet import codec as nn

if TYPE_CHECKING:
    from oal_description.robot import Robot


class MarkerSource(Protocol):
    def markers(self, frame_index: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(positions (M, 3) ROS world m, valid (M,) bool) at frame ``frame_index``, time ``t`` (s)."""
        ...


class SimError(ValueError):
    """Bad simulator configuration or source data; the message says what is allowed."""


# ---------------------------------------------------------------------------------------------
# Sources


class ScriptedSerpenoid:
    """The robot description's chain in a travelling serpenoid wave, sliding forward.

    Joint angles ``r_i(t) = A sin(2 pi t / T + 2 pi f_s i / (N - 1))`` (i head to tail,
    ``oal_description.modes``); the body frame "com-mean" moves at ``speed`` along ``heading``
    from ``start``; markers sit at the robot's ``marker_s_m`` at height ``z``.
    """

    def __init__(self, amplitude: float = 0.5, period_s: float = 2.0, fs: float = 1.0, speed: float = 0.05,
                 start: tuple[float, float] = (0.0, 0.0), heading: float = 0.0, z: float = 0.02,
                 robot: Robot | None = None) -> None:

        self.robot = robot if robot is not None else load_robot()
        self.chain = Chain.from_robot(self.robot)
        n_yaw = len(self.robot.yaw_joints)
        self.basis = serpenoid_basis(n_yaw, fs)
        self.amplitude, self.period_s, self.speed = float(amplitude), float(period_s), float(speed)
        self.start, self.heading, self.z = start, float(heading), float(z)
        self.marker_s = np.asarray(self.robot.marker_s_m, dtype=float)
        if period_s <= 0:
            raise SimError(f"period_s must be > 0, got {period_s}")

    def joint_angles(self, t: float) -> np.ndarray:
        ph = 2 * math.pi * t / self.period_s
        w = self.amplitude * np.array([math.cos(ph), math.sin(ph)])
        return np.asarray(self.basis @ w)

    def markers(self, frame_index: int, t: float) -> tuple[np.ndarray, np.ndarray]:

        g = np.array([self.start[0] + self.speed * t * math.cos(self.heading),
                      self.start[1] + self.speed * t * math.sin(self.heading), self.heading])
        xy = markers_on_chain(self.chain, self.joint_angles(t), g, self.marker_s)
        pos = np.column_stack([xy, np.full(len(xy), self.z)])
        return pos, np.ones(len(xy), dtype=bool)


class CsvSource:
    """Recorded marker positions: a CSV with ``t`` and ``m<k>_x, m<k>_y, m<k>_z`` (ROS world, m).

    An empty or NaN cell marks a marker not seen. Row ``i`` is frame ``i`` (the file's own
    times are kept for reference); past the last row the source repeats the last row.
    """

    def __init__(self, path: str | Path) -> None:
        p = Path(path)
        try:
            with p.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as exc:
            raise SimError(f"cannot read marker CSV {p}: {exc}") from exc
        if not rows:
            raise SimError(f"{p}: no data rows")
        cols = list(rows[0].keys())
        n = 0
        while f"m{n + 1}_x" in cols:
            n += 1
        if n < 2:
            raise SimError(f"{p}: expected columns m1_x, m1_y, m1_z, m2_x, ... (got {cols[:6]})")
        data = np.full((len(rows), n, 3), np.nan)
        for i, row in enumerate(rows):
            for k in range(n):
                for j, ax in enumerate("xyz"):
                    cell = (row.get(f"m{k + 1}_{ax}") or "").strip()
                    if cell:
                        try:
                            data[i, k, j] = float(cell)
                        except ValueError:
                            raise SimError(
                                f"{p}: row {i + 2}, column m{k + 1}_{ax}: not a number: {cell!r}"
                            ) from None
        self.positions = data
        self.path = p

    def markers(self, frame_index: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        pos = self.positions[min(frame_index, len(self.positions) - 1)].copy()
        return pos, np.all(np.isfinite(pos), axis=1)


def write_marker_csv(path: str | Path, times: Iterable[float], positions: Iterable[np.ndarray]) -> None:
    """Write positions (per row (M, 3), NaN = not seen) in the :class:`CsvSource` format."""
    rows = list(zip(times, positions, strict=True))
    n = np.asarray(rows[0][1]).shape[0]
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t"] + [f"m{k + 1}_{ax}" for k in range(n) for ax in "xyz"])
        for t, pos in rows:
            w.writerow(
                [f"{t:.6f}"]
                + ["" if not math.isfinite(v) else f"{v:.6f}" for v in np.asarray(pos).reshape(-1)]
            )


# ---------------------------------------------------------------------------------------------
# Configuration and faults


@dataclass
class Faults:
    """Fault injection (frame indices count frames generated since start, from 0)."""

    drop_frames: frozenset[int] = frozenset()
    drop_probability: float = 0.0
    occlude: dict[int, tuple[int, ...]] = field(default_factory=dict)  # frame index -> marker slots
    occlude_probability: float = 0.0  # per marker and frame
    swap: dict[int, tuple[int, int]] = field(default_factory=dict)  # frame index -> slots exchanged
    jitter_s: float = 0.0  # std of the send time around the schedule (clipped at 0)
    restart_at: int | None = None  # frame index at which the server restarts
    restart_pause_s: float = 0.3
    restart_frame_number: int = 0  # first frame number after the restart
    restart_clock: bool = True  # the high-resolution clock starts again too
    seed: int = 0


@dataclass
class ServerConfig:
    version: str = "4.1"
    rate_hz: float = 120.0
    frames: int = 0  # 0: run until stop()
    address: str = "127.0.0.1"
    command_port: int = 0  # 0: any free port (see NatNetServer.command_port)
    multicast: bool = False
    multicast_group: str = nn.DEFAULT_MULTICAST_GROUP
    data_port: int = nn.DEFAULT_DATA_PORT
    marker_set: str = "snake"
    model_id: int = 1
    labels: str = "markerset"  # or "unlabeled"
    # static unlabeled markers besides the robot's (ROS world, m): e.g. one on top of each post
    extra_markers: tuple[tuple[float, float, float], ...] = ()
    clock_frequency: int = 10_000_000
    exposure_latency_s: float = 0.004  # mid-exposure -> transmit
    start_frame_number: int = 1000
    client_timeout_s: float = 10.0
    keep_log: bool = True  # ground truth per frame in NatNetServer.log (tests, benchmarks)
    log_limit: int = 200_000  # frames logged at most (about 9 min at 360 FPS), then logging stops
    faults: Faults = field(default_factory=Faults)
    application: str = "Motive"
    app_version: tuple[int, int, int, int] = (3, 1, 0, 0)

    def check(self) -> nn.Version:
        v = nn.Version.parse(self.version)
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 2000):
            raise SimError(f"rate_hz must be in (0, 2000], got {self.rate_hz}")
        if self.frames < 0:
            raise SimError(f"frames must be >= 0, got {self.frames}")
        if self.labels not in ("markerset", "unlabeled"):
            raise SimError(f"labels must be 'markerset' or 'unlabeled', got {self.labels!r}")
        if not 0 <= self.command_port <= 65535 or not 0 < self.data_port <= 65535:
            raise SimError(
                f"ports must be in 0..65535 (command) / 1..65535 (data), got "
                f"{self.command_port}, {self.data_port}"
            )
        if not self.clock_frequency > 0:
            raise SimError(f"clock_frequency must be > 0, got {self.clock_frequency}")
        if not 0 <= self.model_id < 0x7FFF:
            raise SimError(f"model_id must be in 0..32766, got {self.model_id}")
        return v


@dataclass(frozen=True)
class SentFrame:
    """What the server sent (or skipped) for one generated frame: the ground truth for tests."""

    index: int
    frame_number: int
    sent: bool  # False for a dropped frame
    positions: np.ndarray  # (N, 3) ROS world, slot order (head to tail), NaN where not seen
    valid: np.ndarray  # (N,)
    stream_order: np.ndarray  # (N,) slot streamed at each marker-set position (swaps)
    mid_exposure_ticks: int
    transmit_ticks: int
    transmit_wall_ns: int  # wall clock (time.time_ns) at the transmit ticks
    epoch: int  # 0 before a restart, 1 after the first, ...


class NatNetServer:
    """The simulated Motive server (see docs/mocap.md)."""

    def __init__(
        self, config: ServerConfig, source: MarkerSource, wall_ns: Callable[[], int] = time.time_ns
    ) -> None:
        self.config = config
        self.version = config.check()
        self.source = source
        self.wall_ns = wall_ns
        self.log: list[SentFrame] = []
        self.frames_generated = 0
        self.frames_sent = 0  # generated and not dropped by a fault
        self.clients: dict[tuple[str, int], float] = {}
        self.commands_received: dict[int, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._cmd: socket.socket | None = None
        self._mcast: socket.socket | None = None
        self._rng = np.random.default_rng(config.faults.seed)
        self._epoch = 0
        self._clock_base = int(self._rng.integers(10**9, 10**12))
        self._clock_t0 = time.perf_counter_ns()
        self._frame_base = config.start_frame_number
        self._frame_offset = 0
        self._n_markers = 0
        self.finished = threading.Event()

    # -- clock -------------------------------------------------------------------------------
    def ticks(self) -> int:
        dt = time.perf_counter_ns() - self._clock_t0
        return self._clock_base + dt * self.config.clock_frequency // 1_000_000_000

    # -- life cycle --------------------------------------------------------------------------
    @property
    def command_port(self) -> int:
        if self._cmd is None:
            raise SimError("server not started")
        return int(self._cmd.getsockname()[1])

    def start(self) -> NatNetServer:
        pos, _ = self.source.markers(0, 0.0)
        self._n_markers = int(np.asarray(pos).shape[0])
        self._cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._cmd.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self._cmd.bind((self.config.address, self.config.command_port))
        self._cmd.settimeout(0.05)
        if self.config.multicast:
            m = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            m.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            m.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            m.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(self.config.address))
            self._mcast = m
        self._stop.clear()
        self._threads = [
            threading.Thread(target=self._command_loop, name="natnet-sim-cmd", daemon=True),
            threading.Thread(target=self._frame_loop, name="natnet-sim-frames", daemon=True),
        ]
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        for s in (self._cmd, self._mcast):
            if s is not None:
                s.close()
        self._cmd = self._mcast = None

    def __enter__(self) -> NatNetServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- protocol ----------------------------------------------------------------------------
    def server_info(self) -> nn.ServerInfo:
        v = self.version
        return nn.ServerInfo(
            self.config.application,
            self.config.app_version,
            (v.major, v.minor, 0, 0),
            self.config.clock_frequency,
            self.config.data_port,
            self.config.multicast,
            self.config.multicast_group,
        )

    def model_definitions(self) -> nn.ModelDefinitions:
        names = tuple(f"m{k + 1}" for k in range(self._n_markers))
        descs: list[nn.Description] = []
        if self.config.labels == "markerset":
            descs.append(nn.MarkerSetDescription(self.config.marker_set, names))
        descs.append(nn.RigidBodyDescription(f"{self.config.marker_set}_body", 1, -1, (0.0, 0.0, 0.0)))
        return nn.ModelDefinitions(tuple(descs))

    def _command_loop(self) -> None:
        assert self._cmd is not None
        sock = self._cmd
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(65536)
            except TimeoutError:
                self._expire_clients()
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            try:
                msg_id, payload = nn.split_packet(data, allow_trailing=True)
            except nn.NatNetError:
                continue
            with self._lock:
                self.commands_received[msg_id] = self.commands_received.get(msg_id, 0) + 1
                restarting = self._epoch < 0
            if restarting:
                continue  # a restarting server answers nothing
            reply: bytes | None = None
            if msg_id == nn.NAT_CONNECT:
                with self._lock:
                    self.clients[addr] = time.monotonic()
                reply = nn.encode_server_info(self.server_info())
            elif msg_id == nn.NAT_KEEPALIVE:
                with self._lock:
                    if addr in self.clients:
                        self.clients[addr] = time.monotonic()
            elif msg_id == nn.NAT_REQUEST_MODELDEF:
                reply = nn.encode_model_definitions(self.model_definitions(), self.version)
            elif msg_id == nn.NAT_DISCONNECT:
                with self._lock:
                    self.clients.pop(addr, None)
            elif msg_id == nn.NAT_REQUEST:
                reply = nn.encode_packet(nn.NAT_UNRECOGNIZED_REQUEST)
            else:
                reply = nn.encode_packet(nn.NAT_UNRECOGNIZED_REQUEST)
            if reply is not None:
                with contextlib.suppress(OSError):
                    sock.sendto(reply, addr)

    def _expire_clients(self) -> None:
        now = time.monotonic()
        with self._lock:
            for addr, seen in list(self.clients.items()):
                if now - seen > self.config.client_timeout_s:
                    del self.clients[addr]

    def _restart(self) -> None:
        f = self.config.faults
        with self._lock:
            self._epoch = -abs(self._epoch) - 1  # negative while down
            self.clients.clear()
        time.sleep(f.restart_pause_s)
        with self._lock:
            self._epoch = -self._epoch
            if f.restart_clock:
                self._clock_base = int(self._rng.integers(10**6, 10**8))
                self._clock_t0 = time.perf_counter_ns()

    # -- frames ------------------------------------------------------------------------------
    def _frame_loop(self) -> None:
        cfg, f = self.config, self.config.faults
        period = 1.0 / cfg.rate_hz
        t0 = time.perf_counter()
        index = 0
        number = cfg.start_frame_number
        try:
            while not self._stop.is_set() and (cfg.frames == 0 or index < cfg.frames):
                if f.restart_at is not None and index == f.restart_at:
                    self._restart()
                    number = f.restart_frame_number
                    t0 = time.perf_counter() - index * period
                due = t0 + index * period
                if f.jitter_s > 0:
                    due += abs(float(self._rng.normal(0.0, f.jitter_s)))
                while True:
                    left = due - time.perf_counter()
                    if left <= 0 or self._stop.is_set():
                        break
                    time.sleep(min(left, 0.002) if left > 0.0005 else 0)
                self._send_frame(index, number, index * period)
                index += 1
                number += 1
        finally:
            self.finished.set()

    def _send_frame(self, index: int, number: int, t: float) -> None:
        cfg, f = self.config, self.config.faults
        pos, valid = self.source.markers(index, t)
        pos = np.array(pos, dtype=float)
        valid = np.asarray(valid, dtype=bool) & np.all(np.isfinite(pos), axis=1)
        n = pos.shape[0]
        occl = list(f.occlude.get(index, ()))
        if f.occlude_probability > 0:
            occl += np.flatnonzero(self._rng.random(n) < f.occlude_probability).tolist()
        valid[[k for k in occl if 0 <= k < n]] = False
        pos[~valid] = np.nan
        order = np.arange(n)
        if index in f.swap:
            a, b = f.swap[index]
            order[[a, b]] = order[[b, a]]
        drop = index in f.drop_frames or (f.drop_probability > 0 and self._rng.random() < f.drop_probability)
        with self._lock:
            epoch = self._epoch
            clients = list(self.clients)
        # The transmit ticks and the wall clock are read together (bracketed, retried if the
        # thread was preempted in between), so the log's wall time is the transmit time stamped
        # in the frame (encoding then counts as transit delay).
        for _ in range(5):
            w0 = self.wall_ns()
            tx = self.ticks()
            w1 = self.wall_ns()
            if w1 - w0 < 100_000:
                break
        wall = (w0 + w1) // 2
        mid = tx - int(cfg.exposure_latency_s * cfg.clock_frequency)
        self.frames_generated += 1
        if not drop:
            frame = self._frame(number, pos, valid, order, mid, tx, t)
            self._send(nn.encode_frame(frame, self.version), clients)
            self.frames_sent += 1
        if cfg.keep_log and len(self.log) < cfg.log_limit:
            self.log.append(SentFrame(index, number, not drop, pos, valid, order, mid, tx, wall, epoch))

    def _send(self, data: bytes, clients: list[tuple[str, int]]) -> None:
        try:
            if self.config.multicast:
                assert self._mcast is not None
                self._mcast.sendto(data, (self.config.multicast_group, self.config.data_port))
            else:
                assert self._cmd is not None
                for addr in clients:
                    self._cmd.sendto(data, addr)
        except OSError:
            pass  # a vanished client or a full buffer: UDP semantics

    def _frame(
        self, number: int, pos: np.ndarray, valid: np.ndarray, order: np.ndarray, mid: int, tx: int, t: float
    ) -> nn.Frame:
        cfg = self.config
        n = pos.shape[0]
        motive = ros_to_motive(np.where(valid[:, None], pos, 0.0)).astype(np.float32)
        motive[~valid] = 0.0
        streamed = motive[order]
        streamed_valid = valid[order]
        residual = np.where(streamed_valid, 0.0002 + 0.0001 * self._rng.random(n), 0.0).astype(np.float32)
        marker_sets: tuple[nn.MarkerSet, ...] = ()
        if cfg.labels == "markerset":
            ids = ((cfg.model_id << 16) | (np.arange(n) + 1)).astype(np.int32)
            params = np.where(
                streamed_valid,
                nn.MARKER_MODEL_SOLVED | nn.MARKER_HAS_MODEL,
                nn.MARKER_OCCLUDED | nn.MARKER_HAS_MODEL,
            ).astype(np.int16)
            labeled = nn.LabeledMarkers(ids, streamed, np.full(n, 0.012, np.float32), params, residual)
            marker_sets = (
                nn.MarkerSet(cfg.marker_set, streamed),
                nn.MarkerSet("all", streamed[streamed_valid]),
            )
        else:
            seen = np.flatnonzero(valid)
            perm = self._rng.permutation(seen)
            ids = (50_000 + self._rng.permutation(len(perm))).astype(np.int32)
            labeled = nn.LabeledMarkers(
                ids,
                motive[perm],
                np.full(len(perm), 0.012, np.float32),
                np.full(len(perm), nn.MARKER_UNLABELED | nn.MARKER_PC_SOLVED, np.int16),
                residual[: len(perm)],
            )
        if cfg.extra_markers:
            labeled = _with_unlabeled(labeled, ros_to_motive(np.asarray(cfg.extra_markers, dtype=float)))
        rigid: tuple[nn.RigidBody, ...] = ()
        if np.any(valid):
            c = motive[valid].mean(axis=0)
            rigid = (nn.RigidBody(1, c.astype(np.float32), np.array([0, 0, 0, 1], np.float32), 0.0003, 1),)
        secs = t
        return nn.Frame(
            number,
            marker_sets,
            np.zeros((0, 3), np.float32),
            rigid,
            (),
            (),
            labeled,
            (),
            (),
            timecode=0,
            timecode_sub=0,
            timestamp=secs,
            mid_exposure_ticks=mid,
            data_received_ticks=mid + int(0.001 * cfg.clock_frequency),
            transmit_ticks=tx,
            precision_seconds=int(secs),
            precision_fraction=int((secs % 1.0) * 2**32) & 0x7FFFFFFF,
            params=0,
        )


def _with_unlabeled(labeled: nn.LabeledMarkers, motive: np.ndarray) -> nn.LabeledMarkers:
    """The frame's labeled-marker list with static unlabeled markers (Motive axes) appended."""
    m = len(motive)
    return nn.LabeledMarkers(
        np.concatenate([labeled.ids, (60_000 + np.arange(m)).astype(np.int32)]),
        np.concatenate([labeled.positions, motive.astype(np.float32)]),
        np.concatenate([labeled.sizes, np.full(m, 0.012, np.float32)]),
        np.concatenate([labeled.params, np.full(m, nn.MARKER_UNLABELED | nn.MARKER_PC_SOLVED, np.int16)]),
        np.concatenate([labeled.residuals, np.full(m, 0.0002, np.float32)]),
    )


def free_udp_port(address: str = "127.0.0.1") -> int:
    """A UDP port free right now (bind 0, read, close): for a multicast data port in tests."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])


def multicast_loopback_works(
    group: str = nn.DEFAULT_MULTICAST_GROUP, address: str = "127.0.0.1", timeout_s: float = 0.5
) -> tuple[bool, str]:
    """Probe: can a datagram sent to ``group`` on the loopback interface be received here?"""
    port = free_udp_port(address)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        rx.bind(("", port))
        rx.setsockopt(
            socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + socket.inet_aton(address)
        )
        rx.settimeout(timeout_s)
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(address))
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        tx.sendto(b"probe", (group, port))
        data, _ = rx.recvfrom(16)
        return data == b"probe", "ok"
    except OSError as exc:
        return False, f"{type(exc).__name__}: {exc}"
    finally:
        rx.close()
        tx.close()
