"""The driver's AX-12A compliance registers (issue 20): written by the real dynamixel_sdk to the mock bus
and read back through it; the node's run-time parameters (preset and registers) validated, out-of-range
and unknown presets refused with the reason, the bytes on the bus checked in the mock's trace."""

from __future__ import annotations

import time

import pytest
import yaml

from oal_description.compliance import Compliance, load_presets
from oal_description.robot import load_robot
from oal_driver.bus import COMPLIANCE_GROUPS, Ax12Bus
from oal_driver.controller import Controller, joints_from_robot
from oal_driver.mock.bus_server import MockBusProcess, read_trace
from oal_driver.protocol import packet as p1
from oal_driver.protocol.control_table import BY_NAME
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

ROBOT = load_robot()
PRESETS = load_presets()
IDS = [j.servo_id for j in ROBOT.joints]


def test_groups_are_the_contiguous_control_table_entries() -> None:
    for address, names in COMPLIANCE_GROUPS:
        spans = [BY_NAME[n] for n in names]
        assert spans[0].address == address
        assert all(a.address + a.size == b.address for a, b in zip(spans, spans[1:], strict=False))


def test_write_and_read_back_through_the_sdk(tmp_path) -> None:
    trace = tmp_path / "trace"
    with MockBusProcess(["--ids", "1-11", "--trace", str(trace)], link=tmp_path / "bus") as mock:
        bus = Ax12Bus(mock.path, 1_000_000, joints_from_robot(ROBOT), latency_timer_ms=16)
        bus.open()
        try:
            ctrl = Controller(bus)
            assert bus.read_compliance(1) == Compliance.factory()  # power-up values
            target = PRESETS.get("compliant")
            assert ctrl.set_compliance(target) == []
            assert all(bus.read_compliance(sid) == target for sid in IDS)  # SDK READ of 26..29, 34, 48
            state = mock.control.state()["state"]
            assert {state["punch"][str(s)] for s in IDS} == {target.punch}
            # only what differs is written the next time: the torque limit
            n0 = len(read_trace(trace))
            assert ctrl.set_compliance(Compliance(**{**target.values(), "torque_limit": 300})) == []
            writes = [p for _, p in read_trace(trace)[n0:] if p.code == p1.WRITE]
            assert {p.params[0] for p in writes} == {34} and len(writes) == len(IDS)
            assert all(bytes(p.params[1:]) == (300).to_bytes(2, "little") for p in writes)
        finally:
            bus.close()


def driver_cmd(tmp_path, port, **params):
    values = {"port": str(port), "rate_hz": 50.0, "latency_timer_ms": 16, **params}
    path = tmp_path / "driver.yaml"
    path.write_text(yaml.safe_dump({"ax12_driver": {"ros__parameters": values}}))
    return [str(installed_executable("oal_driver", "ax12_driver")), "--ros-args", "--params-file", str(path)]


@pytest.mark.ros
@pytest.mark.slow
def test_node_compliance_parameters_at_start_and_at_run_time(tmp_path) -> None:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python

    trace = tmp_path / "trace"
    with private_node("compliance_test") as (node, executor), \
            MockBusProcess(["--ids", "1-11", "--trace", str(trace)], link=tmp_path / "bus") as mock, \
            running(driver_cmd(tmp_path, tmp_path / "bus", compliance="stiff", punch=100),
                    env=workspace_env()) as proc:
        setter = node.create_client(SetParameters, "ax12_driver/set_parameters")
        getter = node.create_client(GetParameters, "ax12_driver/get_parameters")
        assert spin_until(executor, lambda: setter.service_is_ready() and getter.service_is_ready(), 30.0)

        def call(client, request):
            future = client.call_async(request)
            assert spin_until(executor, future.done, 20.0)
            return future.result()

        def regs():
            return mock.control.state()["state"]

        def wait_torque_on():
            return spin_until(executor, lambda: set(regs()["torque_enable"].values()) == {1}, 20.0)

        assert wait_torque_on(), proc.stdout
        # start-up: the preset, with the register given explicitly instead of the preset's
        want = {**PRESETS.get("stiff").values(), "punch": 100}
        assert all({n: regs()[n][str(s)] for n in want} == want for s in IDS)

        def set_params(**values):
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
            return call(setter, req).results

        # out of range (rclpy's descriptor range and the control table's), unknown preset: refused
        for values, reason in (({"punch": 10}, "punch"),
                               ({"cw_compliance_slope": 129}, "cw_compliance_slope"),
                               ({"compliance": "floppy"}, "unknown compliance preset 'floppy'"),
                               ({"rate_hz": 10.0}, "read-only")):
            (res,) = set_params(**values)
            assert not res.successful and reason in res.reason, (values, res.reason)
        assert regs()["punch"]["1"] == 100
        # a preset at run time: written to every servo, and the register parameters say so
        n0 = len(read_trace(trace))
        (res,) = set_params(compliance="compliant")
        assert res.successful, res.reason
        time.sleep(0.2)
        target = PRESETS.get("compliant").values()
        assert all({n: regs()[n][str(s)] for n in target} == target for s in IDS)
        got = call(getter, GetParameters.Request(names=list(target)))
        assert dict(zip(target, (parameter_value_to_python(v) for v in got.values), strict=True)) == target
        # the bytes on the wire: WRITE 26 (margins, slopes), 34 and 48 to each servo, as the table lays out
        writes = [p for _, p in read_trace(trace)[n0:] if p.code == p1.WRITE and p.params[0] in (26, 34, 48)]
        by = {(p.servo_id, p.params[0]): bytes(p.params[1:]) for p in writes}
        for s in IDS:
            assert by[(s, 26)] == bytes([target["cw_compliance_margin"], target["ccw_compliance_margin"],
                                         target["cw_compliance_slope"], target["ccw_compliance_slope"]])
            assert by[(s, 34)] == target["torque_limit"].to_bytes(2, "little")
            assert by[(s, 48)] == target["punch"].to_bytes(2, "little")
        # one register alone
        (res,) = set_params(ccw_compliance_margin=9)
        assert res.successful
        assert spin_until(executor, lambda: regs()["ccw_compliance_margin"]["11"] == 9, 5.0)
