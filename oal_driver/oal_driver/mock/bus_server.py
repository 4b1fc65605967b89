"""A simulated AX-12A bus behind a raw pseudo-terminal, served by its own process.

Wire-time emulation, faults, trace and UDP state/control: docs/driver.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import time
import tty
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any

from oal_description.compliance import NAMES as COMPLIANCE_NAMES
from oal_driver.mock.load_register import LoadRegisterModel, load_noise
from oal_driver.mock.options import LINGER_S, add_arguments
from oal_driver.mock.servo import SimServo
from oal_driver.protocol import packet as p1
from oal_driver.protocol.units import STALL_TORQUE_NM, baud_register, byte_time_s

STATE_PERIOD_S = 0.010
STEP_S = 0.004  # physics resolution of the simulated servos
OTHER_MODEL = 18  # AX-18A: what --wrong-model servos report
PARSER_RESET_S = 0.050  # a packet left incomplete this long is dropped (servo rx timeout)
#: After SIGINT the bus serves on until its host has been quiet this long (the driver has done its
#: shutdown writes and closed the port), at most ``linger_s``: the servos outlive the driver, as
#: powered servos do when `ros2 launch` signals every node at once. SIGTERM (or a second SIGINT)
#: ends it at once, as pulling the adapter does.
QUIET_S = 1.0


def parse_ids(spec: str | Iterable[int]) -> list[int]:
    """'1-11', '1,3,5-7' or an iterable of ints -> sorted unique servo ids (0..253)."""
    if not isinstance(spec, str):
        ids = [int(i) for i in spec]
    else:
        ids = []
        for part in spec.replace(" ", "").split(","):
            if not part:
                continue
            lo, sep, hi = part.partition("-")
            try:
                a = int(lo)
                b = int(hi) if sep else a
            except ValueError:
                raise ValueError(f"bad id list {spec!r}: {part!r} is not N or N-M") from None
            if b < a:
                raise ValueError(f"bad id list {spec!r}: range {part!r} runs backwards")
            ids.extend(range(a, b + 1))
    for i in ids:
        if not 0 <= i <= 253:
            raise ValueError(f"servo id {i} outside 0..253 (254 is the broadcast id)")
    return sorted(set(ids))


def format_ids(ids: Iterable[int]) -> str:
    """Sorted ids as ranges: [1, 2, 3, 5] -> '1-3,5'."""
    out: list[str] = []
    run: list[int] = []
    for i in sorted(set(ids)):
        if run and i != run[-1] + 1:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
            run = []
        run.append(i)
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out) or "none"


def parse_ids_or_probability(spec: str) -> tuple[set[int], float]:
    """'0.25' (has a '.') -> every reply with that probability; '3,5-6' -> those ids always."""
    if "." in spec:
        p = float(spec)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"probability {spec!r} outside 0..1")
        return set(), p
    return set(parse_ids(spec)), 0.0


@dataclass
class Faults:
    """Run-time fault settings of the bus (overload/overheat live on the servos)."""

    missing: set[int] = field(default_factory=set)
    drop_ids: set[int] = field(default_factory=set)
    drop_probability: float = 0.0
    corrupt_ids: set[int] = field(default_factory=set)
    corrupt_probability: float = 0.0


@dataclass
class Reply:
    servo_id: int
    data: bytes
    return_delay_s: float


class MockBus:
    """The servos and the packet semantics, without any I/O (usable in-process)."""

    def __init__(self, ids: Iterable[int], seed: int | None = None, initial_ticks: float = 512.0) -> None:
        self.servos = [SimServo(i, initial_ticks=initial_ticks) for i in parse_ids(ids)]
        self.faults = Faults()
        self.rng = random.Random(seed)
        self.counts = {"packets": 0, "bad_checksum": 0, "replies": 0, "dropped": 0, "corrupted": 0}
        self.vanish_requested = False

    # -- lookup and simulation ----------------------------------------------------------
    def present(self, servo_id: int) -> list[SimServo]:
        """Servos answering to an id now (broadcast: all), missing ones excluded."""
        return [s for s in self.servos if (servo_id == p1.BROADCAST_ID or s.id == servo_id)
                and s.servo_id not in self.faults.missing]

    def _index(self) -> dict[int, list[SimServo]]:
        """Present servos by their current id (ids can be rewritten, so built per packet)."""
        index: dict[int, list[SimServo]] = {}
        for s in self.servos:
            if s.servo_id not in self.faults.missing:
                index.setdefault(s.id, []).append(s)
        return index

    def step(self, dt: float) -> None:
        for s in self.servos:
            s.step(dt)

    def present_positions(self) -> dict[int, int]:
        """Present position (ticks) of every simulated servo, by current id."""
        return {s.id: s.present_position() for s in self.servos}

    def state(self) -> dict[str, Any]:
        """Snapshot for the state datagram: register values by id (string keys, JSON)."""
        def col(name: str) -> dict[str, int]:
            return {str(s.id): s.table.get(name) for s in self.servos}
        return {
            "t": time.time(),
            "present_position": col("present_position"),
            "goal_position": col("goal_position"),
            "torque_enable": col("torque_enable"),
            "moving": col("moving"),
            "torque_limit": col("torque_limit"),
            "present_load": col("present_load"),
            # the compliance registers (the mock world's servo law follows them)
            **{name: col(name) for name in COMPLIANCE_NAMES if name != "torque_limit"},
        }

    # -- packets ----------------------------------------------------------------------------
    def handle(self, packet: p1.Packet) -> list[Reply]:
        """Execute one instruction packet; return the status packets to send (maybe none)."""
        self.counts["packets"] += 1
        targets = self.present(packet.servo_id)
        broadcast = packet.servo_id == p1.BROADCAST_ID
        if not packet.checksum_ok:
            self.counts["bad_checksum"] += 1
            return [] if broadcast else [self._status(s, p1.ERR_CHECKSUM) for s in targets
                                          if s.status_return_level > 0]
        inst, params = packet.code, packet.params
        replies: list[Reply] = []
        if inst == p1.SYNC_WRITE:
            self._sync_write(params)
            return []
        for s in targets:
            if inst == p1.PING:
                replies.append(self._status(s, 0))
            elif inst == p1.READ:
                if len(params) != 2:
                    err, data = p1.ERR_INSTRUCTION, b""
                else:
                    err, data = s.read(params[0], params[1])
                if s.status_return_level >= 1:
                    replies.append(self._status(s, err, data))
            elif inst in (p1.WRITE, p1.REG_WRITE):
                level = s.status_return_level  # the level in force when the write arrived
                if len(params) < 2:
                    err = p1.ERR_INSTRUCTION
                elif inst == p1.WRITE:
                    err = s.write(params[0], params[1:])
                else:
                    err = s.reg_write(params[0], params[1:])
                if level >= 2:
                    replies.append(self._status(s, err))
            elif inst == p1.ACTION:
                err = s.action()
                if s.status_return_level >= 2:
                    replies.append(self._status(s, err))
            elif inst == p1.RESET:
                if s.status_return_level >= 2:
                    replies.append(self._status(s, 0))  # answered with the old id, then reset
                s.reset()
            else:
                replies.append(self._status(s, p1.ERR_INSTRUCTION))
        return [] if broadcast else replies

    def _status(self, s: SimServo, extra: int, data: bytes = b"") -> Reply:
        return Reply(s.id, p1.status_packet(s.id, s.error_bits() | extra, data), s.return_delay_s)

    def _sync_write(self, params: bytes) -> None:
        try:
            sw = p1.parse_sync_write(params)
        except ValueError:
            return  # malformed: a broadcast has nobody to answer with an error
        index = self._index()
        for sid, values in sw.data.items():
            for s in index.get(sid, ()):
                s.write(sw.address, values)

    def deliver(self, reply: Reply) -> bytes | None:
        """Apply reply faults: None = dropped, else the (maybe corrupted) bytes."""
        f = self.faults
        if reply.servo_id in f.drop_ids or (f.drop_probability and self.rng.random() < f.drop_probability):
            self.counts["dropped"] += 1
            return None
        self.counts["replies"] += 1
        by_chance = bool(f.corrupt_probability) and self.rng.random() < f.corrupt_probability
        if reply.servo_id in f.corrupt_ids or by_chance:
            self.counts["corrupted"] += 1
            return reply.data[:-1] + bytes([reply.data[-1] ^ 0x5A])  # checksum no longer matches
        return reply.data

    def set_output_torques(self, torques: Any) -> None:
        """Torque (N m, + = CCW) each listed servo id must exert for the simulated world; null clears."""
        if not isinstance(torques, dict):
            raise ValueError(f"torque_nm must be a mapping of servo id to N m, got {torques!r}")
        by_id = {s.id: s for s in self.servos}
        parsed: dict[int, float | None] = {}
        for key, value in torques.items():
            try:
                sid = int(key)
                tau = None if value is None else float(value)
            except (TypeError, ValueError):
                raise ValueError(f"torque_nm: bad entry {key!r}: {value!r} (need id: N m)") from None
            if sid not in by_id:
                raise ValueError(f"torque_nm: no servo with id {sid} on this bus (ids {sorted(by_id)})")
            if tau is not None and not math.isfinite(tau):
                raise ValueError(f"torque_nm: servo {sid}: torque must be finite, got {value!r}")
            parsed[sid] = tau
        for sid, tau in parsed.items():
            by_id[sid].output_torque_nm = tau

    # -- run-time control ---------------------------------------------------------------
    def fault_summary(self) -> dict[str, Any]:
        f = self.faults
        return {
            "missing": sorted(f.missing),
            "drop_ids": sorted(f.drop_ids),
            "drop_probability": f.drop_probability,
            "corrupt_ids": sorted(f.corrupt_ids),
            "corrupt_probability": f.corrupt_probability,
            "overload": sorted(s.id for s in self.servos if s.external_overload),
            "overheat": sorted(s.id for s in self.servos if s.overheated),
            "undervolt": sorted(s.id for s in self.servos if s.undervolted),
        }

    def on_bus(self, ids: str | Iterable[int], what: str) -> set[int]:
        """The parsed ids of a fault setting; ValueError naming those that are not on the bus."""
        parsed = set(parse_ids(ids))
        configured = {s.servo_id for s in self.servos}
        stray = sorted(parsed - configured)
        if stray:
            raise ValueError(
                f"{what}: servo id(s) {stray} are not on the bus (ids on the bus: "
                f"{format_ids(sorted(configured))})"
            )
        return parsed

    def apply_control(self, cmd: dict[str, Any]) -> dict[str, Any]:
        """Change faults at run time. Keys (each optional, each replaces that setting):
        ``missing``, ``drop_ids``, ``corrupt_ids``, ``overload``, ``overheat``, ``undervolt``
        (lists of ids on the bus),
        ``drop_probability``, ``corrupt_probability`` (0..1), ``vanish`` (true: the port
        disappears). ``{}`` just queries. The answer holds the faults, counters and state.
        """
        known = {
            "missing",
            "drop_ids",
            "corrupt_ids",
            "overload",
            "overheat",
            "undervolt",
            "drop_probability",
            "corrupt_probability",
            "vanish",
            "torque_nm",
        }
        unknown = set(cmd) - known
        if unknown:
            raise ValueError(f"unknown control keys {sorted(unknown)}; known: {sorted(known)}")
        f = self.faults
        ids = {
            key: self.on_bus(cmd[key], key)
            for key in known - {"drop_probability", "corrupt_probability", "vanish", "torque_nm"}
            if key in cmd
        }
        for key in ("missing", "drop_ids", "corrupt_ids"):
            if key in ids:
                setattr(f, key, ids[key])
        for key in ("drop_probability", "corrupt_probability"):
            if key in cmd:
                p = float(cmd[key])
                if not 0.0 <= p <= 1.0:
                    raise ValueError(f"{key} must be within 0..1, got {p}")
                setattr(f, key, p)
        for s in self.servos:
            if "overload" in ids:
                s.external_overload = s.id in ids["overload"]
            if "overheat" in ids:
                s.overheated = s.id in ids["overheat"]
            if "undervolt" in ids:
                s.undervolted = s.id in ids["undervolt"]
        if "torque_nm" in cmd:
            self.set_output_torques(cmd["torque_nm"])
        if cmd.get("vanish"):
            self.vanish_requested = True
        return {
            "ok": True,
            "faults": self.fault_summary(),
            "counts": dict(self.counts),
            "state": self.state(),
        }


class MockBusServer:
    """Serves a :class:`MockBus` on a raw pty until stopped (SIGINT/SIGTERM via :meth:`stop`)."""

    def __init__(
        self,
        bus: MockBus,
        baud: int = 1_000_000,
        wire_time: bool = False,
        latency_s: float = 0.0,
        link: str | None = None,
        trace: str | None = None,
        state_udp: int | None = None,
        control_udp: int | None = None,
        vanish_after_s: float | None = None,
        load_udp: int | None = None,
        linger_s: float = LINGER_S,
    ) -> None:
        self.bus = bus
        self.linger_s = linger_s
        self._stop_at: float | None = None  # monotonic time of the SIGINT that began the linger
        self.byte_s = byte_time_s(baud)
        self.wire_time = wire_time
        self.latency_s = latency_s
        self.link = Path(link) if link else None
        self.vanish_after_s = vanish_after_s
        self._trace: IO[str] | None = open(trace, "w", buffering=1) if trace else None  # noqa: SIM115
        self._state_dest = ("127.0.0.1", state_udp) if state_udp else None
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._ctl: socket.socket | None = None
        if control_udp is not None:
            self._ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._ctl.bind(("127.0.0.1", control_udp))
        self._load: socket.socket | None = None
        if load_udp is not None:
            self._load = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._load.bind(("127.0.0.1", load_udp))
        self.bad_load_datagrams = 0
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)  # raw: no echo, no line discipline, 8 bit clean
        self.pty_path = os.ttyname(self.slave)
        if self.link:
            if self.link.is_symlink():
                self.link.unlink()  # a stale link of an earlier run
            elif self.link.exists():
                os.close(self.master)
                os.close(self.slave)
                raise ValueError(f"--link {self.link}: exists and is not a symlink; not replacing it")
            self.link.symlink_to(self.pty_path)
        self.parser = p1.PacketParser()
        self.vanished = False
        self._running = True
        self._pending: list[tuple[float, bytes]] = []  # (monotonic due time, bytes) replies to write
        self._bus_free = 0.0

    @property
    def control_port(self) -> int | None:
        return self._ctl.getsockname()[1] if self._ctl else None

    def stop(self, *_: object) -> None:
        self._running = False

    def stop_when_quiet(self) -> None:
        """Serve on until the host has sent nothing for QUIET_S (at most linger_s); a second call stops."""
        if self._stop_at is not None or self.linger_s <= 0:
            self.stop()
        else:
            self._stop_at = time.monotonic()

    def _lingered(self, now: float, last_rx: float) -> bool:
        if self._stop_at is None:
            return False
        quiet = now - max(last_rx, self._stop_at) >= QUIET_S and not self._pending
        return quiet or now - self._stop_at >= self.linger_s

    def vanish(self) -> None:
        """The adapter is unplugged: pty closed, link removed (the process keeps running)."""
        if self.vanished:
            return
        self.vanished = True
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._remove_link()

    def _remove_link(self) -> None:
        if self.link and self.link.is_symlink():
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()

    def close(self) -> None:
        self.vanish()
        if self._trace:
            self._trace.close()
        self._udp.close()
        if self._ctl:
            self._ctl.close()
        if self._load:
            self._load.close()

    # -- main loop ---------------------------------------------------------------------------
    def serve_forever(self) -> None:
        start = last_step = last_rx = time.monotonic()
        next_state = start
        wall_offset = time.time() - start
        while self._running:
            now = time.monotonic()
            if self._lingered(now, last_rx):
                break
            if self.bus.vanish_requested or (
                self.vanish_after_s is not None and now - start >= self.vanish_after_s
            ):
                self.vanish()
            due = [t for t, _ in self._pending] + [next_state]  # (the linger is checked every 10 ms too)
            if self.wire_time and self._bus_free > now:
                due.append(self._bus_free)
            timeout = max(0.0, min(due) - now)
            rlist: list[Any] = [sock for sock in (self._ctl, self._load) if sock]
            can_read = not self.vanished and (not self.wire_time or self._bus_free <= now)
            if can_read:
                rlist.append(self.master)
            try:
                ready, _, _ = select.select(rlist, [], [], timeout)
            except InterruptedError:
                continue
            now = time.monotonic()
            if now - last_step >= STEP_S:
                self.bus.step(now - last_step)
                last_step = now
            if self._ctl and self._ctl in ready:
                self._control()
            if self._load and self._load in ready:
                self._take_load()
            if can_read and self.master in ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    data = b""
                if data:
                    last_rx = now
                    for packet in self.parser.feed(data):
                        self._take(packet, now, wall_offset)
            elif can_read and self.parser.pending and now - last_rx > PARSER_RESET_S:
                # nothing more came for a packet left incomplete: drop it (servo rx timeout)
                self.parser = p1.PacketParser()
            self._flush_replies(time.monotonic())
            if now >= next_state:
                self._send_state()
                next_state = now + STATE_PERIOD_S

    def _take(self, packet: p1.Packet, now: float, wall_offset: float) -> None:
        """One instruction: trace it, run it, schedule its replies on the emulated wire."""
        start = max(now, self._bus_free) if self.wire_time else now
        if self._trace:
            self._trace.write(f"{start + wall_offset:.6f} {packet.raw.hex()}\n")
        replies = self.bus.handle(packet)
        t = start + (len(packet.raw) * self.byte_s if self.wire_time else 0.0)
        for reply in replies:
            t += reply.return_delay_s
            if self.wire_time:
                t += len(reply.data) * self.byte_s
            data = self.bus.deliver(reply)
            if data is not None:
                self._pending.append((t + (self.latency_s if self.wire_time else 0.0), data))
        if self.wire_time:
            self._bus_free = t

    def _flush_replies(self, now: float) -> None:
        if not self._pending:
            return
        keep: list[tuple[float, bytes]] = []
        for due, data in self._pending:
            if due <= now and not self.vanished:
                with contextlib.suppress(OSError):
                    os.write(self.master, data)
            elif not self.vanished:
                keep.append((due, data))
        self._pending = keep

    def _send_state(self) -> None:
        if self._state_dest:
            with contextlib.suppress(OSError):
                self._udp.sendto(json.dumps(self.bus.state()).encode(), self._state_dest)

    @property
    def load_port(self) -> int | None:
        return self._load.getsockname()[1] if self._load else None

    def _take_load(self) -> None:
        """One torque datagram of the simulated world (one way: a bad one is counted and logged)."""
        assert self._load is not None
        try:
            data = self._load.recv(65536)
            msg = json.loads(data)
            if not isinstance(msg, dict) or set(msg) - {"t", "torque_nm"}:
                raise ValueError(
                    f"need {{'torque_nm': {{id: N m}}}}, got keys "
                    f"{sorted(msg) if isinstance(msg, dict) else msg!r}"
                )
            self.bus.set_output_torques(msg.get("torque_nm", {}))
        except OSError:
            return
        except (ValueError, TypeError) as exc:
            self.bad_load_datagrams += 1
            if self.bad_load_datagrams <= 5:
                print(f"mock bus: ignored a bad load datagram: {exc}", file=sys.stderr, flush=True)

    def _control(self) -> None:
        assert self._ctl is not None
        try:
            data, addr = self._ctl.recvfrom(65536)
        except OSError:
            return
        try:
            cmd = json.loads(data)
            if not isinstance(cmd, dict):
                raise ValueError("control message must be a JSON object")
            answer = self.bus.apply_control(cmd)
            if self.bus.vanish_requested:
                self.vanish()
            answer["vanished"] = self.vanished
            answer["pty"] = self.pty_path
        except (ValueError, TypeError) as exc:
            answer = {"ok": False, "error": str(exc)}
        with contextlib.suppress(OSError):
            self._ctl.sendto(json.dumps(answer).encode(), addr)


class MockBusClient:
    """Talk to a running mock bus's control port (tests, benchmarks)."""

    def __init__(self, port: int, timeout: float = 2.0) -> None:
        self.port = port
        self.timeout = timeout

    def send(self, **cmd: Any) -> dict[str, Any]:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(self.timeout)
            s.sendto(json.dumps(cmd).encode(), ("127.0.0.1", self.port))
            answer: dict[str, Any] = json.loads(s.recv(65536))
        if not answer.get("ok"):
            raise ValueError(f"mock bus refused {cmd}: {answer.get('error')}")
        return answer

    def state(self) -> dict[str, Any]:
        return self.send()

    def present_positions(self) -> dict[int, int]:
        return {int(k): v for k, v in self.send()["state"]["present_position"].items()}


class MockBusProcess:
    """Start ``python -m oal_driver.mock.bus_server`` as a child process; use as a context manager.

    Waits for its ready line (pty path, control port); :meth:`stop` sends SIGTERM.
    """

    def __init__(self, args: list[str], link: str | Path | None = None, ready_timeout: float = 10.0) -> None:
        cmd = [sys.executable, "-m", "oal_driver.mock.bus_server", *args, "--control-udp", "0"]
        if link is not None:
            cmd += ["--link", str(link)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready = self._ready_line(ready_timeout)
        self.info: dict[str, Any] = json.loads(ready)
        self.path: str = self.info["link"] or self.info["pty"]
        self.control = MockBusClient(int(self.info["control_port"]))
        self.control.state()  # the serving loop answers: it is running

    def _ready_line(self, timeout: float) -> str:
        assert self.proc.stdout is not None
        r, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if r else ""
        if not line:
            self.proc.kill()
            _, err = self.proc.communicate()
            raise RuntimeError(f"mock bus did not start: {err.strip()}")
        return line

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 5.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream:
                stream.close()
        return int(self.proc.returncode)

    def __enter__(self) -> MockBusProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def read_trace(path: str | Path) -> list[tuple[float, p1.Packet]]:
    """The trace file as (unix time, packet) pairs, in order."""
    out: list[tuple[float, p1.Packet]] = []
    for line in Path(path).read_text().splitlines():
        stamp, _, hexdata = line.partition(" ")
        packets = p1.parse_packets(bytes.fromhex(hexdata))
        if len(packets) != 1:
            raise ValueError(f"trace line is not exactly one packet: {line!r}")
        out.append((float(stamp), packets[0]))
    return out


def iter_sync_writes(trace: Iterable[tuple[float, p1.Packet]]) -> Iterator[tuple[float, p1.SyncWrite]]:
    for t, packet in trace:
        if packet.code == p1.SYNC_WRITE and packet.servo_id == p1.BROADCAST_ID:
            yield t, p1.parse_sync_write(packet.params)


def serve(args: Any) -> int:
    """Run a server from parsed `oal mockbus` arguments (blocks until SIGINT/SIGTERM)."""
    ids = parse_ids(args.ids)
    if args.latency_ms and not args.wire_time:
        raise ValueError("--latency-ms needs --wire-time (latency is part of the wire-time emulation)")
    if args.latency_ms < 0:
        raise ValueError(f"--latency-ms must be >= 0, got {args.latency_ms}")
    if not (math.isfinite(args.linger) and args.linger >= 0):
        raise ValueError(f"--linger must be a number >= 0, got {args.linger}")
    baud_value = baud_register(args.baud)  # the servos' EEPROM 4 matches the bus rate
    bus = MockBus(ids, seed=args.seed, initial_ticks=args.initial_ticks)
    bus.faults.missing = bus.on_bus(args.missing or "", "--missing")
    if args.drop_replies:
        bus.faults.drop_ids, bus.faults.drop_probability = parse_ids_or_probability(args.drop_replies)
        bus.on_bus(bus.faults.drop_ids, "--drop-replies")
    if args.corrupt_replies:
        bus.faults.corrupt_ids, bus.faults.corrupt_probability = parse_ids_or_probability(
            args.corrupt_replies
        )
        bus.on_bus(bus.faults.corrupt_ids, "--corrupt-replies")
    overload = bus.on_bus(args.overload or "", "--overload")
    overheat = bus.on_bus(args.overheat or "", "--overheat")
    undervolt = bus.on_bus(getattr(args, "undervolt", "") or "", "--undervolt")
    wrong_model = bus.on_bus(args.wrong_model or "", "--wrong-model")
    load_spec = getattr(args, "load_model", "exact")
    noise = None if load_spec == "exact" else load_noise(None if load_spec == "config" else load_spec)
    for s in bus.servos:
        if noise is not None:  # each servo its own offset and noise stream, seeded by its id
            seed = (args.seed or 0) * 1000 + s.servo_id
            s.load_model = LoadRegisterModel(STALL_TORQUE_NM, 1, noise, seed=seed)
        s.external_overload = s.id in overload
        s.overheated = s.id in overheat
        s.undervolted = s.id in undervolt
        s.table.set("baud_rate", baud_value)
        if s.id in wrong_model:
            s.table.set("model_number", OTHER_MODEL)
    server = MockBusServer(
        bus,
        baud=args.baud,
        wire_time=args.wire_time,
        latency_s=args.latency_ms / 1000.0,
        link=args.link,
        trace=args.trace,
        state_udp=args.state_udp,
        control_udp=args.control_udp,
        vanish_after_s=args.port_vanish_after,
        load_udp=args.load_udp,
        linger_s=args.linger,
    )

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if signum == signal.SIGINT:
            server.stop_when_quiet()  # what launch sends every node at once: let the driver finish
        else:
            server.stop()

    def on_vanish(signum: int, frame: FrameType | None) -> None:
        bus.vanish_requested = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGUSR1, on_vanish)
    ready = {
        "event": "ready",
        "pty": server.pty_path,
        "link": str(server.link) if server.link else None,
        "control_port": server.control_port,
        "load_port": server.load_port,
        "ids": ids,
        "pid": os.getpid(),
    }
    print(json.dumps(ready), flush=True)
    try:
        server.serve_forever()
    finally:
        server.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m oal_driver.mock.bus_server",
        description="Simulated AX-12A bus behind a pseudo-terminal.",
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return serve(args)
    except ValueError as exc:
        parser.error(str(exc))
        return 2


if __name__ == "__main__":
    sys.exit(main())
