"""The mock bus's command-line options, shared by `oal mockbus` and `python -m oal_driver.mock.bus_server`."""

from __future__ import annotations

import argparse

#: After SIGINT the mock bus serves on at most this long (bus_server.QUIET_S: until its host is quiet).
LINGER_S = 4.0

#: The launch files' value for "no port": `ros2 launch` refuses an empty `name:=` on its command line.
NO_PORT = "none"


def parse_optional_port(text: str) -> int | None:
    """A UDP port 0..65535 (0: any free one), or None for ``none`` (and for '', a launch file's
    empty default)."""
    if text.strip().lower() in ("", NO_PORT):
        return None
    port = int(text)
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} is not in 0..65535")
    return port


def optional_port(text: str) -> int | None:
    """:func:`parse_optional_port` as an argparse type (one line naming what is allowed)."""
    try:
        return parse_optional_port(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"need a port 0..65535 or {NO_PORT}, got {text!r}") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ids",
        default="1-11",
        help="servo ids on the bus: ranges and lists, e.g. 1-11 or 1,3,5-7 (default 1-11)",
    )
    p.add_argument("--link", help="make PATH a symlink to the pty (removed on exit)")
    p.add_argument(
        "--trace", help="write every received instruction packet to FILE: '<unix time> <hex>' per line"
    )
    p.add_argument(
        "--baud",
        type=int,
        default=1_000_000,
        help="bus baud rate for the wire-time emulation (default 1000000)",
    )
    p.add_argument(
        "--wire-time",
        action="store_true",
        help="emulate byte time (10 bits/byte at --baud), one packet on the bus at a time",
    )
    p.add_argument(
        "--latency-ms",
        type=float,
        default=0.0,
        help="USB adapter latency added before each reply reaches the host (with --wire-time)",
    )
    p.add_argument(
        "--initial-ticks", type=float, default=512.0, help="present position of every servo at start"
    )
    p.add_argument(
        "--missing",
        default="",
        help="ids on the bus (--ids) that do not answer (e.g. 3 or 3,7); other ids are an error",
    )
    p.add_argument(
        "--drop-replies",
        default="",
        help="drop replies: a probability with a '.', e.g. 0.2, or ids, e.g. 5 or 4-6",
    )
    p.add_argument(
        "--corrupt-replies",
        default="",
        help="corrupt the checksum of replies: a probability with a '.', or ids",
    )
    p.add_argument(
        "--overload", default="", help="ids whose horn is blocked (overload alarm when torque is on)"
    )
    p.add_argument(
        "--overheat", default="", help="ids whose temperature is above the limit (overheating alarm)"
    )
    p.add_argument(
        "--undervolt",
        default="",
        help="ids whose supply reads 5.5 V, below the minimum voltage limit (input voltage error)",
    )
    p.add_argument("--wrong-model", default="", help="ids that report model 18 (AX-18A) instead of 12")
    p.add_argument(
        "--port-vanish-after",
        type=float,
        metavar="S",
        help="the port disappears S seconds after start (pty closed, link removed)",
    )
    p.add_argument(
        "--state-udp",
        type=int,
        metavar="PORT",
        help="every 10 ms send a JSON state datagram to 127.0.0.1:PORT",
    )
    p.add_argument(
        "--control-udp",
        type=int,
        metavar="PORT",
        help="take run-time fault control on 127.0.0.1:PORT (0 = any free port, see the ready line)",
    )
    p.add_argument(
        "--load-udp",
        type=optional_port,
        metavar="PORT",
        help="take the simulated world's torque per servo on this loopback UDP port (JSON "
        '{"torque_nm": {"<id>": N m}}), reported as present load up to the torque limit '
        "('' = none)",
    )
    p.add_argument(
        "--load-model",
        default="config",
        metavar="PATH",
        help="present load reading of the world's torque: 'config' = the AX-12A figures of "
        "config/servo_load.yaml (offset, noise, dead band), a file of that format, or 'exact' "
        "(quantised only)",
    )
    p.add_argument(
        "--linger",
        type=float,
        default=LINGER_S,
        metavar="S",
        help="after SIGINT, serve on until the host has been quiet for 1 s, at most S seconds (the "
        "servos outlive the driver's shutdown writes; 0 = stop at once); SIGTERM stops at once "
        "(default %(default)s)",
    )
    p.add_argument("--seed", type=int, help="random seed for probabilistic faults")
