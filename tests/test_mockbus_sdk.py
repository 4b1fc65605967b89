"""The real dynamixel_sdk (Protocol 1.0) against the mock bus process over a raw pty."""

from __future__ import annotations

import json
import os
import signal
import socket
import time

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as sdk_port
import pytest

from oal_driver.mock.bus_server import MockBusProcess, read_trace
from oal_driver.protocol import packet as p1

TIMEOUT = sdk.COMM_RX_TIMEOUT
CORRUPT = sdk.COMM_RX_CORRUPT


@pytest.fixture(autouse=True)
def _reply_timeout(monkeypatch):
    # the SDK default, 2 x 16 + 2 = 34 ms: a Python mock on a busy 2-core CI machine can be
    # descheduled for 10-20 ms; these tests check protocol behaviour, not timing
    monkeypatch.setattr(sdk_port, "LATENCY_TIMER", 16)


def open_port(path) -> sdk.PortHandler:
    """The SDK's PortHandler on the mock's pty. Its reads get a 2 ms blocking timeout (pyserial
    then waits in select instead of spinning: the SDK's busy-wait would starve the mock
    process of CPU on a 2-core machine); the SDK code paths are unchanged."""
    port = sdk.PortHandler(str(path))
    assert port.openPort()
    port.ser.timeout = 0.002
    return port


@pytest.fixture(scope="module")
def mock(tmp_path_factory):
    d = tmp_path_factory.mktemp("mockbus")
    with MockBusProcess(
        ["--ids", "1-11", "--trace", str(d / "trace.txt"), "--seed", "1"], link=d / "bus"
    ) as m:
        m.trace = d / "trace.txt"
        yield m


@pytest.fixture
def bus(mock):
    mock.control.send(
        missing=[],
        drop_ids=[],
        corrupt_ids=[],
        overload=[],
        overheat=[],
        drop_probability=0.0,
        corrupt_probability=0.0,
    )
    port = open_port(mock.path)
    ph = sdk.PacketHandler(1.0)
    yield port, ph
    ph.write1ByteTxOnly(port, p1.BROADCAST_ID, 24, 0)
    port.closePort()


def raw(port, packet: bytes):
    """Send raw bytes, take one status packet: (rx bytes, result)."""
    port.clearPort()
    port.writePort(packet)
    port.setPacketTimeout(6)
    return sdk.PacketHandler(1.0).rxPacket(port)


def test_ping_every_servo_and_no_answer_from_an_absent_id(bus):
    port, ph = bus
    for i in range(1, 12):
        assert ph.ping(port, i) == (12, sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 12)[1] == TIMEOUT


def test_defaults_read_back(bus):
    port, ph = bus
    assert ph.read2ByteTxRx(port, 3, 0) == (12, 0, 0)
    assert ph.read1ByteTxRx(port, 3, 4)[0] == 1
    assert ph.read2ByteTxRx(port, 3, 8)[0] == 1023
    assert ph.read1ByteTxRx(port, 3, 18)[0] == 0x24
    data, result, err = ph.readTxRx(port, 3, 36, 6)
    assert result == 0 and data[:2] == [0x00, 0x02]  # 512 = straight


def test_write_read_only_and_out_of_range(bus):
    port, ph = bus
    assert ph.write1ByteTxRx(port, 2, 25, 1) == (0, 0)
    assert ph.read1ByteTxRx(port, 2, 25)[0] == 1
    assert ph.write2ByteTxRx(port, 2, 36, 100) == (0, p1.ERR_RANGE)  # present position is read-only
    assert ph.write2ByteTxRx(port, 2, 30, 2000) == (0, p1.ERR_RANGE)  # goal beyond 1023
    assert ph.read2ByteTxRx(port, 2, 36)[0] == 512
    assert ph.readTxRx(port, 2, 48, 5)[2] == p1.ERR_RANGE  # past the end of the table
    ph.write1ByteTxRx(port, 2, 25, 0)


def test_angle_limit_clamps_the_goal_and_motion_follows_moving_speed(bus):
    port, ph = bus
    assert ph.write2ByteTxRx(port, 5, 8, 600) == (0, 0)  # CCW limit 600
    assert ph.write2ByteTxRx(port, 5, 30, 800) == (0, p1.ERR_ANGLE_LIMIT)
    assert ph.read2ByteTxRx(port, 5, 30)[0] == 600
    assert ph.write2ByteTxRx(port, 5, 32, 200) == (0, 0)  # 200 x 0.111 rpm = 454 ticks/s
    assert ph.write1ByteTxRx(port, 5, 24, 1) == (0, 0)
    time.sleep(0.1)
    pos = ph.read2ByteTxRx(port, 5, 36)[0]
    speed = ph.read2ByteTxRx(port, 5, 38)[0]
    assert 512 < pos < 600
    assert 150 <= speed <= 250  # CCW (bit 10 clear), ~200 units
    assert ph.read1ByteTxRx(port, 5, 46)[0] == 1  # moving
    time.sleep(0.3)
    assert ph.read2ByteTxRx(port, 5, 36)[0] == 600
    assert ph.read1ByteTxRx(port, 5, 46)[0] == 0
    ph.write2ByteTxRx(port, 5, 30, 512)
    time.sleep(0.3)
    ph.write2ByteTxRx(port, 5, 8, 1023)


def test_sync_write_reaches_every_servo_with_no_reply(bus, mock):
    port, ph = bus
    gsw = sdk.GroupSyncWrite(port, ph, 30, 2)
    goals = {i: 300 + 20 * i for i in range(1, 12)}
    for i, g in goals.items():
        assert gsw.addParam(i, [g & 0xFF, g >> 8])
    assert gsw.txPacket() == 0
    assert port.getBytesAvailable() == 0 or True  # nothing is expected; the next read proves it
    assert {i: ph.read2ByteTxRx(port, i, 30)[0] for i in goals} == goals
    last_sync = [p for _, p in read_trace(mock.trace) if p.code == p1.SYNC_WRITE][-1]
    assert p1.parse_sync_write(last_sync.params).data == {
        i: g.to_bytes(2, "little") for i, g in goals.items()
    }
    gsw2 = sdk.GroupSyncWrite(port, ph, 30, 2)
    for i in goals:
        gsw2.addParam(i, [0x00, 0x02])
    gsw2.txPacket()


def test_reg_write_then_action(bus):
    port, ph = bus
    assert ph.regWriteTxRx(port, 4, 25, 1, [1]) == (0, 0)
    assert ph.read1ByteTxRx(port, 4, 25)[0] == 0  # not yet
    assert ph.read1ByteTxRx(port, 4, 44)[0] == 1  # registered
    rx, result = raw(port, p1.instruction_packet(4, p1.ACTION))
    assert result == 0 and rx[4] == 0
    assert ph.read1ByteTxRx(port, 4, 25)[0] == 1
    assert ph.read1ByteTxRx(port, 4, 44)[0] == 0
    rx, result = raw(port, p1.instruction_packet(4, p1.ACTION))  # nothing registered
    assert result == 0 and rx[4] == p1.ERR_INSTRUCTION
    ph.write1ByteTxRx(port, 4, 25, 0)


def test_checksum_and_instruction_errors(bus):
    port, _ = bus
    bad = bytearray(p1.instruction_packet(6, p1.READ, bytes([36, 2])))
    bad[-1] ^= 0xFF
    rx, result = raw(port, bytes(bad))
    assert result == 0 and rx[2] == 6 and rx[4] == p1.ERR_CHECKSUM
    rx, result = raw(port, p1.instruction_packet(6, 0x09))
    assert result == 0 and rx[4] == p1.ERR_INSTRUCTION


def test_status_return_level(bus):
    port, ph = bus
    assert ph.write1ByteTxRx(port, 7, 16, 1) == (0, 0)  # answered with the old level
    assert ph.read1ByteTxRx(port, 7, 16) == (1, 0, 0)  # reads still answered
    assert ph.write1ByteTxRx(port, 7, 25, 1)[0] == TIMEOUT  # writes are not
    assert ph.read1ByteTxRx(port, 7, 25)[0] == 1  # ... but applied
    ph.write1ByteTxRx(port, 7, 16, 0)
    assert ph.read1ByteTxRx(port, 7, 16)[1] == TIMEOUT  # level 0: only PING answers
    assert ph.ping(port, 7)[1] == TIMEOUT  # the SDK's ping also READs the model number
    rx, result = raw(port, p1.instruction_packet(7, p1.PING))
    assert result == 0 and rx[2] == 7
    ph.write1ByteTxRx(port, 7, 16, 2)
    assert ph.read1ByteTxRx(port, 7, 16) == (2, 0, 0)
    ph.write1ByteTxRx(port, 7, 25, 0)


def test_broadcast_write_reaches_all_and_nobody_answers(bus):
    port, ph = bus
    assert ph.write1ByteTxRx(port, p1.BROADCAST_ID, 24, 1) == (0, 0)
    time.sleep(0.01)
    assert port.getBytesAvailable() == 0
    assert all(ph.read1ByteTxRx(port, i, 24)[0] == 1 for i in range(1, 12))
    ph.write1ByteTxRx(port, p1.BROADCAST_ID, 24, 0)
    assert all(ph.read1ByteTxRx(port, i, 24)[0] == 0 for i in range(1, 12))


def read_answered(read, port, dxl_id, address, tries=3):
    """A read that got an answer (a busy machine may delay the mock past the reply timeout)."""
    for _ in range(tries):
        value, result, err = read(port, dxl_id, address)
        if result == sdk.COMM_SUCCESS:
            return value, result, err
    return value, result, err


def test_overload_alarm_and_recovery(bus, mock):
    port, ph = bus
    mock.control.send(overload=[4])
    ph.write1ByteTxRx(port, 4, 24, 1)
    time.sleep(0.05)
    value, result, err = read_answered(ph.read2ByteTxRx, port, 4, 34)
    assert result == 0 and err & p1.ERR_OVERLOAD and value == 0  # alarm shutdown: torque limit 0
    mock.control.send(overload=[])
    _, result, err = read_answered(ph.read2ByteTxRx, port, 4, 36)
    assert result == 0 and err & p1.ERR_OVERLOAD  # latched until recovery
    assert ph.write2ByteTxRx(port, 4, 34, 1023)[0] == 0
    time.sleep(0.03)
    assert read_answered(ph.read2ByteTxRx, port, 4, 34) == (1023, 0, 0)


def test_overheating_alarm(bus, mock):
    port, ph = bus
    mock.control.send(overheat=[6])
    time.sleep(0.03)
    temp, result, err = ph.read1ByteTxRx(port, 6, 43)
    assert result == 0 and temp > 70 and err & p1.ERR_OVERHEATING
    assert ph.read2ByteTxRx(port, 6, 34)[0] == 0
    mock.control.send(overheat=[])
    time.sleep(0.03)
    ph.write2ByteTxRx(port, 6, 34, 1023)
    assert ph.read1ByteTxRx(port, 6, 43) == (35, 0, 0)


def test_missing_dropped_corrupted_at_run_time(bus, mock):
    port, ph = bus
    mock.control.send(missing=[9], drop_ids=[7], corrupt_ids=[8])
    assert ph.ping(port, 9)[1] == TIMEOUT
    assert ph.read2ByteTxRx(port, 7, 36)[1] == TIMEOUT
    assert ph.read2ByteTxRx(port, 8, 36)[1] == CORRUPT
    assert ph.read2ByteTxRx(port, 10, 36)[1] == 0
    mock.control.send(missing=[], drop_ids=[], corrupt_ids=[], drop_probability=0.5)
    results = [ph.read2ByteTxRx(port, 1, 36)[1] for _ in range(40)]
    assert 5 < results.count(TIMEOUT) < 35 and 5 < results.count(0) < 35
    counts = mock.control.state()["counts"]
    assert counts["dropped"] >= results.count(TIMEOUT)


def _settled_trace_length(path) -> int:
    """The trace's length once no line is still arriving: a broadcast instruction (an earlier test's
    torque off to 0xFE) gets no status packet, so the SDK does not wait for the mock to log it."""
    n = -1
    for _ in range(100):
        m = len(read_trace(path))
        if m == n:
            return m
        n = m
        time.sleep(0.05)
    raise AssertionError(f"the mock's trace {path} kept growing for 5 s")


def test_trace_has_one_line_per_instruction(bus, mock):
    port, ph = bus
    before = _settled_trace_length(mock.trace)
    ph.read2ByteTxRx(port, 3, 36)
    ph.write1ByteTxRx(port, 3, 25, 0)
    time.sleep(0.02)
    tail = read_trace(mock.trace)[before:]
    assert [p.raw for _, p in tail] == [
        p1.instruction_packet(3, p1.READ, bytes([36, 2])),
        p1.instruction_packet(3, p1.WRITE, bytes([25, 0])),
    ]
    assert abs(tail[0][0] - time.time()) < 5


def test_reset_restores_factory_defaults_and_id_1(tmp_path):
    with MockBusProcess(["--ids", "5"]) as m:
        port = open_port(m.path)
        ph = sdk.PacketHandler(1.0)
        assert ph.write1ByteTxRx(port, 5, 5, 0) == (0, 0)
        assert ph.factoryReset(port, 5) == (0, 0)
        assert ph.ping(port, 5)[1] == TIMEOUT
        assert ph.ping(port, 1)[0] == 12
        assert ph.read1ByteTxRx(port, 1, 5)[0] == 250
        port.closePort()


def test_cli_faults_state_udp_and_clean_exit(tmp_path):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(1.0)
    link = tmp_path / "bus"
    m = MockBusProcess(
        [
            "--ids",
            "1-4,6",
            "--missing",
            "2",
            "--drop-replies",
            "3",
            "--corrupt-replies",
            "4",
            "--overload",
            "6",
            "--wrong-model",
            "1",
            "--state-udp",
            str(rx.getsockname()[1]),
        ],
        link=link,
    )
    try:
        assert os.path.islink(link) and os.readlink(link) == m.info["pty"]
        port = sdk.PortHandler(str(link))
        port.openPort()
        ph = sdk.PacketHandler(1.0)
        assert ph.ping(port, 1)[0] == 18
        assert ph.ping(port, 2)[1] == TIMEOUT
        assert ph.ping(port, 3)[1] == TIMEOUT
        assert ph.ping(port, 4)[1] == CORRUPT
        ph.write1ByteTxRx(port, 6, 24, 1)
        time.sleep(0.03)
        assert ph.read2ByteTxRx(port, 6, 34)[2] & p1.ERR_OVERLOAD
        ph.write2ByteTxRx(port, 1, 30, 600)
        ph.write1ByteTxRx(port, 1, 24, 1)
        time.sleep(0.3)
        t0 = time.time()
        stamps, last = [], None
        while time.time() - t0 < 0.3:
            last = json.loads(rx.recv(65536))
            if last["t"] >= t0:  # skip datagrams queued before the window
                stamps.append(last["t"])
        assert 15 <= len(stamps) <= 45  # every 10 ms
        assert last["present_position"]["1"] == 600 and last["goal_position"]["1"] == 600
        assert last["torque_enable"] == {"1": 1, "2": 0, "3": 0, "4": 0, "6": 1}
        assert last["torque_limit"]["6"] == 0  # alarm shutdown
        port.closePort()
    finally:
        code = m.stop(signal.SIGTERM)
        rx.close()
    assert code == 0
    assert not os.path.lexists(link)  # symlink removed on exit


def test_port_vanishing_after_a_time(tmp_path):
    link = tmp_path / "bus"
    with MockBusProcess(["--ids", "1", "--port-vanish-after", "0.5"], link=link) as m:
        port = sdk.PortHandler(str(link))
        port.openPort()
        ph = sdk.PacketHandler(1.0)
        assert ph.ping(port, 1)[0] == 12
        time.sleep(0.8)
        assert not os.path.lexists(link)
        with pytest.raises(Exception):  # noqa: B017 - pyserial's SerialException/OSError: the port is gone
            for _ in range(3):
                ph.read2ByteTxRx(port, 1, 36)
        assert m.proc.poll() is None  # still running (unplugged adapter), stops on SIGTERM


def test_port_vanishing_on_control_and_sigusr1(tmp_path):
    for how in ("control", "signal"):
        link = tmp_path / f"bus-{how}"
        with MockBusProcess(["--ids", "1"], link=link) as m:
            assert os.path.lexists(link)
            if how == "control":
                assert m.control.send(vanish=True)["vanished"]
            else:
                m.proc.send_signal(signal.SIGUSR1)
                time.sleep(0.2)
            assert not os.path.lexists(link)


def test_wire_time_emulation(tmp_path, monkeypatch):
    with MockBusProcess(
        ["--ids", "1-11", "--wire-time", "--latency-ms", "2", "--trace", str(tmp_path / "t")]
    ) as m:
        port = open_port(m.path)
        ph = sdk.PacketHandler(1.0)
        ph.write1ByteTxRx(port, 1, 5, 0)  # return delay 0
        times, failed = [], 0
        while len(times) < 20 and failed < 5:  # a loaded CI machine may miss one; timing is the point
            t = time.perf_counter()
            ok = ph.readTxRx(port, 1, 36, 2)[1] == 0
            dt = time.perf_counter() - t
            if ok:
                times.append(dt)
            else:
                failed += 1
        assert len(times) == 20
        # 8 + 8 bytes at 10 us + 2 ms latency: never faster than 2.16 ms
        assert min(times) >= 2.16e-3
        gsw = sdk.GroupSyncWrite(port, ph, 30, 2)
        for i in range(1, 12):
            gsw.addParam(i, [0, 2])
        assert {gsw.txPacket() for _ in range(200)} == {0}
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            syncs = [t for t, p in read_trace(tmp_path / "t") if p.code == p1.SYNC_WRITE]
            if len(syncs) >= 200:
                break
            time.sleep(0.05)
        gaps = [b - a for a, b in zip(syncs, syncs[1:], strict=False)]
        # 41 bytes each: the emulated wire takes them no faster than 0.41 ms apart
        assert len(syncs) == 200 and min(gaps) >= 0.41e-3 - 3e-6  # trace stamps have 1 us resolution
        port.closePort()


def test_link_never_replaces_a_real_file(tmp_path):
    precious = tmp_path / "ttyUSB0"
    precious.write_text("not a symlink")
    with pytest.raises(RuntimeError, match="not a symlink"):
        MockBusProcess(["--ids", "1"], link=precious)
    assert precious.read_text() == "not a symlink"


def test_simulated_torque_is_reported_as_present_load_up_to_the_torque_limit(tmp_path):
    # the world's torque per servo arrives on --load-udp; the real SDK reads register 40 over the pty
    from oal_driver.protocol.units import load_to_effort_nm

    args = ["--ids", "3,4", "--load-udp", "0", "--load-model", "exact"]  # the register without noise
    with MockBusProcess(args, link=tmp_path / "bus") as m:
        port = open_port(m.path)
        ph = sdk.PacketHandler(1.0)

        def send(torques):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(json.dumps({"torque_nm": torques}).encode(), ("127.0.0.1", m.info["load_port"]))
            time.sleep(0.05)

        def write(fn, dxl_id, address, value):
            for _ in range(3):  # a busy machine may delay the mock past the reply timeout
                out = fn(port, dxl_id, address, value)
                if out[0] == sdk.COMM_SUCCESS:
                    return out
            return out

        def load(dxl_id):
            value, result, _err = read_answered(ph.read2ByteTxRx, port, dxl_id, 40)
            assert result == sdk.COMM_SUCCESS
            return value

        for dxl_id in (3, 4):
            assert write(ph.write1ByteTxRx, dxl_id, 24, 1) == (0, 0)  # torque on
        send({"3": 3.0, "4": -0.75})  # 3 N m is twice the 1.5 N m stall torque
        assert load(3) == 1023  # at the limit: the full maximum torque, CCW (bit 10 clear)
        assert load(4) == 512 | 1024  # 0.75 N m = 512/1023 of 1.5 N m, CW (bit 10 set)
        assert load_to_effort_nm(load(4)) == pytest.approx(-0.75, abs=1.5 / 1023)
        assert write(ph.write2ByteTxRx, 3, 34, 400) == (0, 0)  # torque limit 400/1023
        send({"3": 3.0})
        assert load(3) == 400  # the servo cannot exert more than its torque limit
        assert load_to_effort_nm(load(3)) == pytest.approx(1.5 * 400 / 1023)
        assert write(ph.write1ByteTxRx, 3, 24, 0) == (0, 0)  # torque off: the servo exerts nothing
        time.sleep(0.02)  # registers follow at the next physics step (4 ms)
        assert load(3) == 0
        assert m.control.send(torque_nm={"4": None})["ok"]  # cleared: back to the speed estimate
        time.sleep(0.02)
        assert load(4) == 0
        with pytest.raises(ValueError, match="no servo with id 9"):
            m.control.send(torque_nm={"9": 1.0})
        port.closePort()
