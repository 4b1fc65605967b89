"""`oal doctor` findings that said the wrong thing (issue 23): /dev/null taken for a serial port, the
servo finding's fix naming a --skip nobody gave, the Motive fix without --local-address."""

from __future__ import annotations

import subprocess
import sys

from oal_bringup.doctor import (
    FAIL,
    OK,
    MotiveSpec,
    check_motive,
    check_serial_port,
    check_servos,
    config_from,
)
from oal_description.robot import load_robot
from oal_driver.bus import BusError
from oal_driver.mock.bus_server import MockBusProcess
from oal_tracking.natnet.sim import free_udp_port

ROBOT = load_robot()


def test_a_readable_character_device_that_is_no_tty_is_no_serial_port():
    null = check_serial_port("/dev/null")
    assert null.status == FAIL and "not a terminal (tty): not a serial port" in null.message
    with MockBusProcess(["--ids", "1"]) as mb:  # a pty is a tty: the mock bus still passes
        assert check_serial_port(mb.path).status == OK
    res = subprocess.run([sys.executable, "-m", "oal_bringup.cli", "doctor", "--port", "/dev/null",
                          "--skip", "motive", "--skip", "disk", "--skip", "ros"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1 and "FAIL  serial port: /dev/null" in res.stdout
    assert "SKIP  servos: not checked: /dev/null is not usable" in res.stdout


class _Unopenable:
    def __init__(self, *a, **k) -> None:
        pass

    def open(self) -> None:
        raise BusError("cannot open /dev/ttyUSB0: [Errno 5] Input/output error")


def test_the_servo_finding_names_a_skip_only_when_there_was_one():
    spec = MotiveSpec(marker_s_m=tuple(ROBOT.marker_s_m))
    (f,) = check_servos(config_from(ROBOT, {}, spec), bus_factory=_Unopenable)
    assert f.status == FAIL and "--skip" not in f.fix and "serial port finding" in f.fix
    (f,) = check_servos(config_from(ROBOT, {}, spec, skip=frozenset({"serial"})), bus_factory=_Unopenable)
    assert "run oal doctor without --skip serial" in f.fix


def test_no_answer_from_motive_names_local_address():
    spec = MotiveSpec(command_port=free_udp_port(), marker_s_m=tuple(ROBOT.marker_s_m), listen_s=0.3)
    (f,) = check_motive(spec)
    assert f.status == FAIL and "no answer from a NatNet server" in f.message
    assert "--local-address <this PC's address on the Motive network> (now 127.0.0.1)" in f.fix
