"""`oal doctor`: a preflight of the lab set-up, one finding (with its fix) per check.

Checks, in order: the serial port (present, a character device, readable and writable,
else the group to join), the FTDI adapter's latency timer in sysfs against the driver's
``latency_timer_ms``, every configured servo over the real dynamixel_sdk (PING, then the
EEPROM and the present voltage/temperature: model, firmware, error bits, voltage and
temperature against the servo's own limits, angle limits against the driver's), Motive (a
short NatNet session: SERVERINFO, the marker set in MODELDEF, frames in which every marker
of the set is valid, as the mocap bridge extracts them), free disk for bags, and the ROS
domain. No rclpy: the core is plain Python; ``oal doctor`` is its command.
"""

from __future__ import annotations

import grp
import importlib.metadata as md
import importlib.util
import math
import os
import pwd
import shutil
import stat
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import oal_driver.protocol.control_table as ct
import oal_driver.protocol.packet as p1
from oal_driver.bus import Ax12Bus, BusError, ServoJoint
from oal_driver.protocol.units import ticks_to_rad
from oal_tracking.bridge import BridgeConfig, MidlineExtractor
from oal_tracking.natnet.client import ClientConfig, NatNetClient, NatNetClientError
from oal_tracking.post_check import DEFAULT_TOLERANCE_M, PostMatch, PostOffset, post_candidates

OK, WARN, FAIL, SKIP = "ok", "warn", "fail", "skip"
DRIVER_NODE = "ax12_driver"
#: Keys of the driver's parameter file the doctor uses (the driver validates the rest itself).
DRIVER_KEYS = ("port", "baud", "latency_timer_ms", "robot_file")
JOINT_KEYS = ("servo_id", "direction", "offset_ticks", "limit_rad")
EEPROM_LENGTH = 19  # addresses 0..18: model .. alarm shutdown
HEALTH_ADDRESS, HEALTH_LENGTH = 42, 2  # present voltage (0.1 V), present temperature (C)
#: ROS_DOMAIN_ID values that work with the default DDS port mapping on Linux (ROS 2 docs, "The
#: ROS_DOMAIN_ID").
DOMAIN_RANGES = (range(102), range(215, 233))
DISCOVERY_RANGES = ("SUBNET", "LOCALHOST", "OFF", "SYSTEM_DEFAULT")
#: dynamixel_sdk releases before this can take a late reply for the next request's answer (clearPort)
SDK_MIN = (4, 0, 5)
UDEV_RULE = 'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", ATTR{{latency_timer}}="{ms}"'


class DoctorError(ValueError):
    """Bad doctor input (a parameter file, an option); the message names it."""


@dataclass(frozen=True)
class Finding:
    """One check's result: what was found and, unless it is fine, how to fix it."""

    check: str
    status: str  # ok | warn | fail | skip
    message: str
    fix: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class ServoSpec:
    """A servo as the driver will drive it."""

    joint: str
    servo_id: int
    direction: int
    offset_ticks: int
    limit_rad: float


@dataclass(frozen=True)
class MotiveSpec:
    """Where the mocap bridge expects Motive and the marker set it extracts."""

    server_address: str = "127.0.0.1"
    command_port: int = 1510
    local_address: str = "127.0.0.1"
    multicast: bool = False
    multicast_group: str = "239.255.42.99"
    data_port: int = 1511
    marker_set: str = "snake"
    marker_s_m: tuple[float, ...] = ()
    listen_s: float = 2.0
    min_valid_fraction: float = 0.95


@dataclass(frozen=True)
class PostSpec:
    """The arena whose posts Motive should see (a marker on top of each post), and how close."""

    arena: str
    centers: tuple[tuple[float, float], ...]  # world frame, m
    tolerance_m: float = DEFAULT_TOLERANCE_M
    up_axis: str = "y"


@dataclass(frozen=True)
class DoctorConfig:
    port: str
    baud: int
    latency_timer_ms: int
    servos: tuple[ServoSpec, ...]
    motive: MotiveSpec
    bag_dir: Path = Path(".")
    min_free_mb: float = 1024.0
    sysfs: Path = Path("/sys")
    skip: frozenset[str] = frozenset()
    posts: PostSpec | None = None  # check the post markers against this arena (oal doctor --arena)


# ---------------------------------------------------------------------------------------------
# configuration: robot description + the driver's parameter file
def load_driver_parameters(path: str | Path | None) -> dict[str, Any]:
    """The ``ax12_driver: ros__parameters:`` mapping of a params file ({} for None)."""
    if path is None:
        return {}
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise DoctorError(f"cannot read driver parameter file {p}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise DoctorError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from None
    section = (
        data.get(DRIVER_NODE, data.get("/" + DRIVER_NODE, data.get("/**")))
        if isinstance(data, dict)
        else None
    )
    params = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(params, dict):
        raise DoctorError(f"{p}: no `{DRIVER_NODE}: ros__parameters:` mapping")
    return params


def config_from(robot: Any, driver_params: dict[str, Any], motive: MotiveSpec, **kw: Any) -> DoctorConfig:
    """Port, baud, latency timer and servos as the driver would take them from these inputs."""
    servos = []
    for j in robot.joints:
        o = driver_params.get(j.name, {})
        o = o if isinstance(o, dict) else {}
        for k in JOINT_KEYS:
            dotted = driver_params.get(f"{j.name}.{k}")
            if dotted is not None:
                o = {**o, k: dotted}
        servos.append(
            ServoSpec(
                j.name,
                int(o.get("servo_id", j.servo_id)),
                int(o.get("direction", j.direction)),
                int(o.get("offset_ticks", j.offset_ticks)),
                float(o.get("limit_rad", j.limit_rad)),
            )
        )
    latency = driver_params.get("latency_timer_ms", 1)
    if not isinstance(latency, int) or not 1 <= latency <= 255:
        raise DoctorError(f"driver parameter latency_timer_ms: need an integer 1..255, got {latency!r}")
    return DoctorConfig(
        port=str(driver_params.get("port", robot.port)),
        baud=int(driver_params.get("baud", robot.baud)),
        latency_timer_ms=latency,
        servos=tuple(servos),
        motive=motive,
        **kw,
    )


# ---------------------------------------------------------------------------------------------
# serial port
def _group_members(gid: int) -> tuple[str, list[str]]:
    try:
        g = grp.getgrgid(gid)
        return g.gr_name, list(g.gr_mem)
    except KeyError:
        return str(gid), []


def is_terminal(device: str) -> bool:
    """The device is a tty (a serial adapter, a pty), not e.g. /dev/null: opened without becoming
    the controlling terminal and without waiting for carrier, then closed (nothing is sent)."""
    try:
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        return os.isatty(fd)
    finally:
        os.close(fd)


def check_serial_port(port: str, access: Callable[[str, int], bool] = os.access) -> Finding:
    """The port exists, is a character device, this user may read and write it (``access``) and it
    is a terminal (a serial port: /dev/null is a readable character device too)."""
    name = "serial port"
    real = os.path.realpath(port)
    if not os.path.exists(port):
        return Finding(
            name,
            FAIL,
            f"{port} does not exist",
            "plug in the USB serial adapter (U2D2 / USB2Dynamixel) and find it with "
            "`ls -l /dev/serial/by-id/`; set `port:` in config/robot.yaml or the driver's params file",
            {"port": port},
        )
    st = os.stat(real)
    if not stat.S_ISCHR(st.st_mode):
        return Finding(
            name,
            FAIL,
            f"{port} ({real}) is not a character device",
            "point `port` at the adapter's tty (/dev/ttyUSB0 or /dev/serial/by-id/...)",
            {"port": port, "device": real},
        )
    details = {"port": port, "device": real}
    if access(real, os.R_OK | os.W_OK):
        if not is_terminal(real):
            return Finding(
                name,
                FAIL,
                f"{port} ({real}) is a character device but not a terminal (tty): not a serial port",
                "point `port` at the adapter's tty (/dev/ttyUSB0 or /dev/serial/by-id/...)",
                details,
            )
        return Finding(name, OK, f"{port} ({real}) is a readable and writable tty", details=details)
    group, members = _group_members(st.st_gid)
    user = pwd.getpwuid(os.getuid()).pw_name
    details.update(group=group, user=user)
    if user in members and st.st_gid not in os.getgroups():
        fix = (
            f"{user} is in group {group} but this session is not: log out and in again (or `newgrp {group}`)"
        )
    else:
        fix = f"sudo usermod -aG {group} {user}, then log out and in again"
    return Finding(name, FAIL, f"{real} is not readable and writable by {user} (group {group})", fix, details)


def check_latency_timer(port: str, setting_ms: int, sysfs: Path = Path("/sys")) -> Finding:
    """The adapter's latency timer (sysfs ``latency_timer``) against the driver's ``latency_timer_ms``."""
    name = "latency timer"
    dev = os.path.basename(os.path.realpath(port))
    node = sysfs / "bus" / "usb-serial" / "devices" / dev / "latency_timer"
    details: dict[str, Any] = {"sysfs": str(node), "driver_latency_timer_ms": setting_ms}
    if not node.is_file():
        return Finding(
            name,
            SKIP,
            f"{port} has no FTDI latency timer ({node} absent): not a USB serial adapter",
            details=details,
        )
    try:
        actual = int(node.read_text().strip())
    except (OSError, ValueError) as exc:
        return Finding(
            name, FAIL, f"cannot read {node}: {exc}", "check the adapter's driver (ftdi_sio)", details
        )
    details["adapter_latency_timer_ms"] = actual
    fix_adapter = (
        f"echo {setting_ms} | sudo tee {node} (until unplugged); for good, the udev rule "
        f"{UDEV_RULE.format(ms=setting_ms)} in /etc/udev/rules.d/99-ftdi-latency.rules"
    )
    if actual > setting_ms:
        return Finding(
            name,
            FAIL,
            f"adapter latency timer {actual} ms > the driver's latency_timer_ms {setting_ms}: "
            f"replies arrive after the SDK's timeout ({2 * setting_ms + 2} ms), reads fail",
            fix_adapter,
            details,
        )
    if actual < setting_ms:
        return Finding(
            name,
            WARN,
            f"adapter latency timer {actual} ms < the driver's latency_timer_ms {setting_ms}: "
            f"works, but a missing reply costs {2 * setting_ms + 2} ms instead of {2 * actual + 2} ms",
            f"set latency_timer_ms: {actual} in the driver's params file",
            details,
        )
    return Finding(
        name, OK, f"adapter latency timer {actual} ms = the driver's latency_timer_ms", details=details
    )


# ---------------------------------------------------------------------------------------------
# servos
def _u16(d: Sequence[int], a: int) -> int:
    return int(d[a]) | int(d[a + 1]) << 8


def servo_finding(
    spec: ServoSpec, model: int | None, eeprom: Sequence[int] | None, health: Sequence[int] | None, error: int
) -> Finding:
    """Judge one servo from its PING answer, EEPROM 0..18, present voltage/temperature and error byte."""

    name = f"servo {spec.joint} (id {spec.servo_id})"
    if model is None:
        return Finding(
            name,
            FAIL,
            "no answer to PING",
            f"check power and the daisy-chain cable up to {spec.joint}; if the servo was replaced, "
            f"set its id to {spec.servo_id} (and baud 1 Mbps) with Dynamixel Wizard",
            {"id": spec.servo_id},
        )
    if model != ct.AX12A_MODEL:
        return Finding(
            name,
            FAIL,
            f"model {model} answers, expected AX-12A ({ct.AX12A_MODEL})",
            f"fit an AX-12A at {spec.joint} or correct servo_id",
            {"id": spec.servo_id, "model": model},
        )
    if eeprom is None or health is None:
        return Finding(
            name,
            FAIL,
            "answers PING but not READ",
            "check the cable and status return level (16) >= 1",
            {"id": spec.servo_id, "model": model},
        )
    volts, temp = health[0] / 10.0, int(health[1])
    vmin, vmax, tmax = eeprom[12] / 10.0, eeprom[13] / 10.0, int(eeprom[11])
    cw, ccw = _u16(eeprom, 6), _u16(eeprom, 8)
    want_cw, want_ccw = ServoJoint(
        spec.joint, spec.servo_id, "", spec.direction, spec.offset_ticks, spec.limit_rad
    ).angle_limit_ticks()
    d = {
        "id": spec.servo_id,
        "model": model,
        "firmware": int(eeprom[2]),
        "voltage_v": volts,
        "temperature_c": temp,
        "error_bits": p1.error_names(error),
        "min_voltage_v": vmin,
        "max_voltage_v": vmax,
        "temperature_limit_c": tmax,
        "angle_limits_ticks": [cw, ccw],
        "angle_limits_rad": [round(ticks_to_rad(t, spec.direction, spec.offset_ticks), 4) for t in (cw, ccw)],
        "driver_angle_limits_ticks": [want_cw, want_ccw],
        "return_delay_us": 2 * int(eeprom[5]),
        "status_return_level": int(eeprom[16]),
        "shutdown": int(eeprom[18]),
    }
    problems, fixes, warnings = [], [], []
    if error & p1.ERR_VOLTAGE or not vmin <= volts <= vmax:
        problems.append(f"supply {volts:.1f} V outside {vmin:.1f}..{vmax:.1f} V")
        fixes.append(
            "check the supply (AX-12A: 9..12 V, 11.1 V recommended) and the power wiring to this servo"
        )
    if error & p1.ERR_OVERHEATING or temp >= tmax:
        problems.append(f"temperature {temp} C (limit {tmax} C)")
        fixes.append("let it cool with torque off; look for a stalled or blocked joint")
    if error & p1.ERR_OVERLOAD:
        problems.append("overload alarm (torque limit set to 0)")
        fixes.append("free the joint, then call /ax12_driver/recover or power-cycle the servo")
    other = error & ~(p1.ERR_VOLTAGE | p1.ERR_OVERHEATING | p1.ERR_OVERLOAD)
    if other:
        problems.append("error bits " + ", ".join(p1.error_names(other)))
        fixes.append("power-cycle the servo; if it stays, replace it")
    if (cw, ccw) == (0, 0):
        warnings.append("wheel mode (both angle limits 0)")
    summary = f"AX-12A fw {d['firmware']}, {volts:.1f} V, {temp} C, angle limits {cw}..{ccw}"
    if (cw, ccw) != (want_cw, want_ccw):
        summary += f" (the driver writes {want_cw}..{want_ccw} at start-up)"
    if problems:
        return Finding(name, FAIL, summary + ": " + "; ".join(problems), "; ".join(fixes), d)
    if warnings:
        return Finding(
            name,
            WARN,
            summary + ": " + "; ".join(warnings),
            "nothing to do if the driver runs next: it writes the angle limits (EEPROM) at start-up",
            d,
        )
    return Finding(name, OK, summary, details=d)


def check_sdk() -> Finding:
    """The dynamixel_sdk the driver will import: where it is and that it is >= SDK_MIN."""

    spec = importlib.util.find_spec("dynamixel_sdk")
    if spec is None:
        return Finding(
            "dynamixel_sdk",
            FAIL,
            "not importable",
            "rosdep install (ros-jazzy-dynamixel-sdk), or pip install -r requirements-robot.txt in the venv",
        )
    where = str(Path(spec.origin or "").parent)
    dists = md.packages_distributions().get("dynamixel_sdk", [])
    version = md.version(dists[0]) if dists else ""
    d = {"path": where, "version": version or None, "minimum": ".".join(map(str, SDK_MIN))}
    if not version:
        return Finding(
            "dynamixel_sdk",
            WARN,
            f"{where}: version unknown (no package metadata)",
            f"make sure it is >= {d['minimum']} (apt-cache policy ros-jazzy-dynamixel-sdk)",
            d,
        )
    try:
        parts = tuple(int(x) for x in version.split(".")[:3])
    except ValueError:
        parts = ()
    if parts and parts < SDK_MIN:
        return Finding(
            "dynamixel_sdk",
            FAIL,
            f"{version} at {where} is older than {d['minimum']} (a late reply "
            "can be taken for the next request's answer)",
            f"pip install 'dynamixel-sdk>={d['minimum']}' in the venv; if this copy is ROS's "
            "(/opt/ros/...), remove ros-jazzy-dynamixel-sdk so the venv's is imported",
            d,
        )
    return Finding("dynamixel_sdk", OK, f"{version} at {where}", details=d)


def check_servos(cfg: DoctorConfig, bus_factory: Callable[..., Any] | None = None) -> list[Finding]:
    """Ping and read every configured servo over dynamixel_sdk (oal_driver.bus.Ax12Bus)."""

    joints = [
        ServoJoint(s.joint, s.servo_id, "", s.direction, s.offset_ticks, s.limit_rad) for s in cfg.servos
    ]
    make = bus_factory or Ax12Bus
    bus = make(cfg.port, cfg.baud, joints, latency_timer_ms=cfg.latency_timer_ms, retries=2)
    try:
        bus.open()
    except BusError as exc:
        return [
            Finding(
                "servos",
                FAIL,
                str(exc),
                "run oal doctor without --skip serial to check the port"
                if "serial" in cfg.skip
                else "see the serial port finding; check the adapter's cable and power",
                {"port": cfg.port},
            )
        ]
    out = []
    try:
        for s in cfg.servos:
            try:
                model = bus.ping(s.servo_id, tries=3)
                eeprom = health = None
                error = 0
                if model is not None:
                    got = bus.read(s.servo_id, 0, EEPROM_LENGTH)
                    hv = bus.read(s.servo_id, HEALTH_ADDRESS, HEALTH_LENGTH)
                    if got is not None and hv is not None:
                        eeprom, health, error = got[0], hv[0], got[1] | hv[1]
                out.append(servo_finding(s, model, eeprom, health, error))
            except BusError as exc:
                out.append(
                    Finding(
                        f"servo {s.joint} (id {s.servo_id})",
                        FAIL,
                        str(exc),
                        "reconnect the adapter and run oal doctor again",
                    )
                )
                break
    finally:
        bus.close()
    return out


# ---------------------------------------------------------------------------------------------
# Motive
def check_motive(spec: MotiveSpec) -> list[Finding]:
    """A short NatNet session: handshake, marker set definition, frames with every marker valid."""

    where = f"{spec.server_address}:{spec.command_port}"
    mode = f"multicast {spec.multicast_group}:{spec.data_port}" if spec.multicast else "unicast"
    ccfg = _client_config(spec)
    n = len(spec.marker_s_m)
    extractor = MidlineExtractor(
        BridgeConfig(marker_s_m=spec.marker_s_m, marker_set=spec.marker_set, expected_marker_count=n)
    )
    frames = 0
    valid = [0] * n
    problems: dict[str, int] = {}
    t_first = t_last = math.nan
    try:
        client = NatNetClient(ccfg)
        client.start()
    except NatNetClientError as exc:
        return [
            Finding(
                "motive", FAIL, str(exc), "set the local address to this PC's address on the Motive network"
            )
        ]
    try:
        deadline = time.monotonic() + spec.listen_s
        while time.monotonic() < deadline:
            for rf in client.poll(0.05):
                try:
                    res = extractor.extract(rf.frame)
                except (ValueError, IndexError) as exc:  # as the bridge: a frame it cannot use is counted
                    problems[str(exc)] = problems.get(str(exc), 0) + 1
                    continue
                frames += 1
                t_last = time.monotonic()
                if frames == 1:
                    t_first = t_last
                if res.reason:
                    problems[res.reason] = problems.get(res.reason, 0) + 1
                for k, ok in enumerate(res.midline.valid.tolist()):
                    valid[k] += int(ok)
        info, defs, st = client.server_info, client.model_definitions, client.stats
    finally:
        client.close()
    reach = "motive"
    if info is None:
        return [
            Finding(
                reach,
                FAIL,
                f"no answer from a NatNet server at {where} ({mode}) within {spec.listen_s:g} s",
                "start Motive on that PC; in its Streaming pane enable 'Broadcast Frame Data', set "
                "'Local Interface' to the network this PC is on, and allow UDP 1510/1511 through its "
                "firewall; check server_address; on a PC with several network cards give "
                f"--local-address <this PC's address on the Motive network> (now {spec.local_address})",
                {"server": where, "local_address": spec.local_address},
            )
        ]
    out = [
        Finding(
            reach,
            OK,
            f"{info.application} {'.'.join(map(str, info.app_version))} at {where}, "
            f"NatNet {'.'.join(map(str, info.natnet_version[:2]))}, {mode}",
            details={"server": where, "natnet": ".".join(map(str, info.natnet_version))},
        )
    ]
    sets = defs.marker_sets if defs else {}
    ms = sets.get(spec.marker_set)
    name = f"marker set {spec.marker_set!r}"
    if defs is None:
        out.append(
            Finding(
                name,
                FAIL,
                "Motive sent no model definitions (MODELDEF)",
                "update Motive / check that the Streaming pane sends asset definitions",
            )
        )
    elif ms is None:
        out.append(
            Finding(
                name,
                FAIL,
                f"not defined in Motive (marker sets: {sorted(sets) or 'none'})",
                f"create a marker set named {spec.marker_set!r} from the robot's {n} markers, head to "
                "tail (Assets pane), and enable 'Marker sets' in the Streaming pane; or set marker_set",
            )
        )
    elif len(ms.marker_names) != n:
        out.append(
            Finding(
                name,
                FAIL,
                f"has {len(ms.marker_names)} markers, the robot description has {n}",
                f"put exactly the robot's {n} markers in the set, head to tail",
                {"markers": list(ms.marker_names)},
            )
        )
    else:
        out.append(Finding(name, OK, f"{n} markers: {', '.join(ms.marker_names)}"))
    stream = "motive frames"
    if frames == 0:
        why = (
            f"; {st.bad_packets} datagrams did not decode (last: {st.messages[-1]})"
            if st.bad_packets and st.messages
            else ""
        )
        out.append(
            Finding(
                stream,
                FAIL,
                f"no frames in {spec.listen_s:g} s{why}",
                "in Motive's Streaming pane check 'Broadcast Frame Data' is on and the transmission "
                f"type is {'Multicast' if spec.multicast else 'Unicast'}, as the bridge expects",
                {"datagrams": st.datagrams, "bad_packets": st.bad_packets},
            )
        )
        return out
    rate = (frames - 1) / (t_last - t_first) if frames > 1 and t_last > t_first else math.nan
    frac = [v / frames for v in valid]
    low = [k for k, f in enumerate(frac) if f < spec.min_valid_fraction]
    d = {
        "frames": frames,
        "rate_hz": round(rate, 1),
        "valid_fraction": [round(f, 3) for f in frac],
        "dropped": st.dropped,
        "bad_packets": st.bad_packets,
        "problems": problems,
    }
    if low:
        which = ", ".join(
            f"marker {k + 1} (s = {spec.marker_s_m[k]:.2f} m) valid in {100 * frac[k]:.0f} %" for k in low
        )
        reason = f" ({'; '.join(problems)})" if problems else ""
        out.append(
            Finding(
                stream,
                FAIL,
                f"{frames} frames at {rate:.0f} Hz; {which}{reason}",
                "check that marker is on the robot and seen by the cameras (place the robot in the "
                "capture volume); re-create the marker set if it was labelled wrongly",
                d,
            )
        )
    else:
        out.append(
            Finding(
                stream,
                OK,
                f"{frames} frames at {rate:.0f} Hz, all {n} markers valid in "
                f">= {100 * min(frac):.0f} % of frames",
                details=d,
            )
        )
    return out


def _client_config(spec: MotiveSpec) -> ClientConfig:
    return ClientConfig(
        server_address=spec.server_address,
        command_port=spec.command_port,
        data_port=spec.data_port,
        multicast=spec.multicast,
        multicast_group=spec.multicast_group,
        local_address=spec.local_address,
        stale_s=0.5,
    )


def check_posts(spec: MotiveSpec, posts: PostSpec) -> Finding:
    """A short NatNet session: every arena post has a marker (unlabeled, or a rigid body) near its centre."""
    name = f"posts of {posts.arena}"
    match = PostMatch(np.asarray(posts.centers, dtype=float), posts.tolerance_m)
    try:
        client = NatNetClient(_client_config(spec))
        client.start()
    except NatNetClientError as exc:
        return Finding(name, FAIL, str(exc), "fix the Motive finding first")
    try:
        deadline = time.monotonic() + spec.listen_s
        while time.monotonic() < deadline:
            for rf in client.poll(0.05):
                match.add(post_candidates(rf.frame, posts.up_axis))
    finally:
        client.close()
    if match.frames == 0:
        return Finding(name, FAIL, f"no frames from Motive in {spec.listen_s:g} s",
                       "fix the Motive finding first")
    rows = match.summary()
    bad = [r for r in rows if r.within_fraction < 0.5]
    tol = f"{posts.tolerance_m * 1000:.0f} mm"
    details = {"frames": match.frames, "tolerance_m": posts.tolerance_m, "posts": [asdict(r) for r in rows]}
    if not bad:
        worst = max((r.offset_m or 0.0) for r in rows) if rows else 0.0
        return Finding(name, OK, f"all {len(rows)} posts within {tol} of `oal arena show {posts.arena}` "
                       f"(largest offset {worst * 1000:.1f} mm, {match.frames} frames)", details=details)

    def say(r: PostOffset) -> str:
        if r.offset_m is None or r.dx_m is None or r.dy_m is None:
            return f"post {r.id} not seen"
        return f"post {r.id} off by {r.offset_m * 1000:.0f} mm (dx {r.dx_m:+.3f}, dy {r.dy_m:+.3f} m)"

    shown = "; ".join(say(r) for r in bad[:8]) + (f"; and {len(bad) - 8} more" if len(bad) > 8 else "")
    return Finding(
        name, FAIL, f"{len(bad)} of {len(rows)} posts not within {tol}: {shown}",
        f"move each post to the centre `oal arena show {posts.arena}` prints (or its 1:1 template: "
        "--svg/--pdf), with one marker on top of it; the robot's start pose is the arena's origin",
        details,
    )


# ---------------------------------------------------------------------------------------------
# disk and ROS environment
def check_disk(bag_dir: Path, min_free_mb: float) -> Finding:
    """Free space on the disk the bags go to."""
    probe = Path(bag_dir).expanduser().resolve()
    while not probe.exists():
        probe = probe.parent
    usage = shutil.disk_usage(probe)
    free_mb = usage.free / 1e6
    d = {"bag_dir": str(bag_dir), "free_mb": round(free_mb, 1), "min_free_mb": min_free_mb}
    if free_mb < min_free_mb:
        return Finding(
            "disk",
            FAIL,
            f"{free_mb:.0f} MB free on the disk of {bag_dir} (< {min_free_mb:.0f} MB)",
            "free space or record to another disk (--output-dir)",
            d,
        )
    return Finding("disk", OK, f"{free_mb:.0f} MB free on the disk of {bag_dir}", details=d)


def check_ros_domain(env: dict[str, str]) -> Finding:
    """ROS_DOMAIN_ID set, in the usable range; discovery range valid."""
    raw = env.get("ROS_DOMAIN_ID", "")
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    d = {
        "ROS_DOMAIN_ID": raw or None,
        "ROS_AUTOMATIC_DISCOVERY_RANGE": rng or None,
        "RMW_IMPLEMENTATION": env.get("RMW_IMPLEMENTATION") or None,
    }
    if rng and rng not in DISCOVERY_RANGES:
        return Finding(
            "ros domain",
            FAIL,
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={rng!r} is not one of {DISCOVERY_RANGES}",
            "export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (robot and Motive PC on one network)",
            d,
        )
    if not raw:
        return Finding(
            "ros domain",
            WARN,
            "ROS_DOMAIN_ID is not set: domain 0, shared with every ROS 2 machine on the network",
            "pick one id for the lab and put `export ROS_DOMAIN_ID=<id>` in "
            "~/.bashrc of the robot PC and of every PC that records or views it",
            d,
        )
    try:
        domain = int(raw)
    except ValueError:
        domain = -1
    if not any(domain in r for r in DOMAIN_RANGES):
        return Finding(
            "ros domain",
            FAIL,
            f"ROS_DOMAIN_ID={raw!r} is not a usable domain (0..101, 215..232)",
            "export ROS_DOMAIN_ID=<0..101>",
            d,
        )
    if env.get("ROS_LOCALHOST_ONLY"):
        return Finding(
            "ros domain",
            WARN,
            f"domain {domain}; ROS_LOCALHOST_ONLY is deprecated in Jazzy",
            "unset ROS_LOCALHOST_ONLY; use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST if meant",
            d,
        )
    return Finding(
        "ros domain", OK, f"ROS_DOMAIN_ID={domain}, discovery {rng or 'SUBNET (default)'}", details=d
    )


# ---------------------------------------------------------------------------------------------
CHECKS = ("serial", "servos", "motive", "disk", "ros")


def run_doctor(
    cfg: DoctorConfig, env: dict[str, str] | None = None, progress: Callable[[str], None] = lambda _text: None
) -> list[Finding]:
    """Every check not in ``cfg.skip``, in order; servos are skipped when the port is unusable."""
    unknown = sorted(cfg.skip - set(CHECKS))
    if unknown:
        raise DoctorError(f"unknown checks to skip {unknown}; checks: {', '.join(CHECKS)}")
    out: list[Finding] = []
    port_ok = True
    if "serial" not in cfg.skip:
        progress(f"serial port {cfg.port}")
        port = check_serial_port(cfg.port)
        port_ok = port.status == OK
        out += [port, check_latency_timer(cfg.port, cfg.latency_timer_ms, cfg.sysfs)] if port_ok else [port]
    if "servos" not in cfg.skip:
        out.append(check_sdk())
        if port_ok and out[-1].status != FAIL:
            progress(f"{len(cfg.servos)} servos on {cfg.port}")
            out += check_servos(cfg)
        else:
            why = f"{cfg.port} is not usable" if not port_ok else "dynamixel_sdk is not usable"
            out.append(Finding("servos", SKIP, f"not checked: {why}", "fix that finding first"))
    if "motive" not in cfg.skip:
        progress(
            f"Motive at {cfg.motive.server_address}:{cfg.motive.command_port} ({cfg.motive.listen_s:g} s)"
        )
        out += check_motive(cfg.motive)
        if cfg.posts is not None:
            progress(f"the posts of {cfg.posts.arena}")
            out.append(check_posts(cfg.motive, cfg.posts))
    if "disk" not in cfg.skip:
        out.append(check_disk(cfg.bag_dir, cfg.min_free_mb))
    if "ros" not in cfg.skip:
        out.append(check_ros_domain(dict(os.environ) if env is None else env))
    return out


def failed(findings: Sequence[Finding]) -> bool:
    return any(f.status == FAIL for f in findings)
