"""AX-12A compliance registers in the simulator (issue 20): the output law (margin dead band, punch,
slope, torque limit; CW and CCW sides) in closed form, and the step program's torques on that law."""

from __future__ import annotations

import numpy as np
import pytest

from oal_description.arena import load_arena
from oal_description.compliance import Compliance, ComplianceError, effective_slope, load_presets
from oal_description.robot import RAD_PER_TICK, load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.quasistatic import ServoLaw
from oal_sim.world import ShapeDrive, World, WorldError, compliance_law, simulate_gait

ROBOT = load_robot()
STALL = ROBOT.actuator.stall_torque_nm  # 1.5 N m at 12 V (supply = rated)


def test_effective_slope_is_the_e_manual_step_table() -> None:
    table = {2: 2, 3: 2, 4: 4, 7: 4, 8: 8, 15: 8, 16: 16, 31: 16, 32: 32, 63: 32, 64: 64, 127: 64, 128: 128}
    assert {v: effective_slope(v) for v in table} == table


def test_law_closed_form_with_punch_and_two_sides() -> None:
    law = ServoLaw(np.array([1.5]), np.array([0.01]), np.array([0.1]), margin_neg_rad=np.array([0.02]),
                   slope_neg_rad=np.array([0.2]), punch_nm=np.array([0.3]))
    e = np.array([0.0, 0.009, 0.011, 0.06, 0.11, 0.5, -0.019, -0.021, -0.12, -0.22, -3.0])
    over_p = (0.011 - 0.01) / 0.1
    want = [0, 0, 0.3 + 1.2 * over_p, 0.3 + 1.2 * 0.5, 1.5, 1.5, 0, -(0.3 + 1.2 * 0.005), -(0.3 + 1.2 * 0.5),
            -1.5, -1.5]
    np.testing.assert_allclose(law.torque(e), want)
    assert law.split and not ServoLaw(np.array([1.5]), np.array([0.01]), np.array([0.1])).split


def test_registers_to_the_law_in_si() -> None:
    c = Compliance(cw_compliance_margin=2, ccw_compliance_margin=6, cw_compliance_slope=100,
                   ccw_compliance_slope=20, torque_limit=512, punch=64)
    law = compliance_law(ROBOT, c)
    assert np.all([j.direction == 1 for j in ROBOT.yaw_joints])  # robot.yaml: positive = CCW
    np.testing.assert_allclose(law.tau_limit_nm, STALL * 512 / 1023)
    np.testing.assert_allclose(law.punch, STALL * 64 / 1023)
    np.testing.assert_allclose(law.margins[0], 6 * RAD_PER_TICK)  # positive error: driving CCW
    np.testing.assert_allclose(law.margins[1], 2 * RAD_PER_TICK)
    np.testing.assert_allclose(law.slopes[0], 16 * RAD_PER_TICK)  # 20 -> the servo's step 16
    np.testing.assert_allclose(law.slopes[1], 64 * RAD_PER_TICK)  # 100 -> 64


def test_presets_file_and_bad_values() -> None:
    presets = load_presets()
    assert presets.get("default") == Compliance.factory()
    assert {"default", "stiff", "compliant"} <= set(presets.names)
    with pytest.raises(ComplianceError, match=r"unknown compliance preset 'floppy'"):
        presets.get("floppy")
    with pytest.raises(ComplianceError, match=r"punch = 10 outside the register's range 32..1023"):
        Compliance.from_mapping({**Compliance.factory().values(), "punch": 10})
    with pytest.raises(ComplianceError, match=r"unknown colour; missing punch"):
        Compliance.from_mapping({**{k: v for k, v in Compliance.factory().values().items() if k != "punch"},
                                 "colour": 1})
    with pytest.raises(WorldError, match=r"servo 'preset:floppy': unknown compliance preset"):
        World(ROBOT, load_arena("free", ROBOT), servo="preset:floppy")


@pytest.mark.parametrize("servo", ["preset:compliant", "asymmetric"])
def test_step_program_torques_lie_on_the_register_law(servo: str) -> None:
    """Among dense posts (joints pressed, some yielding): every step's servo torque is the law at the
    step's end error, solved by the convex program (split form: tau+, tau-, punch as a linear cost)."""
    c = Compliance(cw_compliance_margin=1, ccw_compliance_margin=10, cw_compliance_slope=128,
                   ccw_compliance_slope=16, torque_limit=400, punch=64)
    world = World(ROBOT, load_arena("dense_posts", ROBOT), servo=c if servo == "asymmetric" else servo)
    ev = find_gait("travelling_wave").evaluator()
    rec = simulate_gait(world, ShapeDrive(ev, 2.0, ramp_s=0.5), cycles=1, steps_per_cycle=60)
    assert rec.joint_torque is not None and rec.command is not None
    e = rec.command[1:] - rec.r[1:]
    law = world.servo
    want = law.torque(e)
    (mp, mn) = law.margins
    at_jump = (np.abs(e - mp) < 2e-4) | (np.abs(e + mn) < 2e-4)  # on the margin: any torque in [0, punch]
    got = rec.joint_torque
    assert np.count_nonzero(~at_jump) > 0.2 * e.size
    np.testing.assert_allclose(got[~at_jump], want[~at_jump], atol=0.02 * float(law.tau_limit_nm.max()))
    # held on the margin: the torque is anything from 0 to the punch, on the side of the error
    tol = 0.02 * float(law.tau_limit_nm.max())
    assert np.all(got[at_jump] * np.sign(e[at_jump]) >= -tol)
    assert np.all(np.abs(got[at_jump]) <= np.broadcast_to(law.punch, e.shape)[at_jump] + tol)
    assert np.abs(got).max() <= law.tau_limit_nm.max() * (1 + 1e-6)
    assert np.any(np.abs(got) > law.punch.max())  # the posts load the joints beyond the punch


def test_mock_world_follows_the_servos_compliance_registers_once_they_change() -> None:
    """The mock bus streams each servo's registers; the World keeps robot.yaml's law for the registers
    first seen and takes the registers' law when the driver writes new ones (a preset at run time)."""
    import json

    from oal_driver.mock.bus_server import MockBus
    from oal_sim.mock_world import LatestMarkers, MockWorld, parse_state_datagram

    bus = MockBus(list(range(1, 12)))
    world = World(ROBOT, load_arena("free", ROBOT), "coulomb")
    mock = MockWorld(ROBOT, world, LatestMarkers(world.markers(), 0.03))
    first = world.servo
    mock.apply(parse_state_datagram(json.dumps(bus.state()).encode()))
    assert world.servo is first  # the start-up registers: robot.yaml's servo law stands for them
    target = load_presets().get("compliant")
    for s in bus.servos:
        s.write(26, bytes([4, 4, 128, 128]))
        s.write(34, (512).to_bytes(2, "little"))
    state = bus.state()
    state["t"] = float(state["t"]) + 0.01
    mock.apply(parse_state_datagram(json.dumps(state).encode()))
    assert mock.compliance_changes == 1
    want = compliance_law(ROBOT, target)
    np.testing.assert_allclose(world.servo.tau_limit_nm, want.tau_limit_nm)
    np.testing.assert_allclose(world.servo.slopes[0], want.slopes[0])
    np.testing.assert_allclose(world.servo.punch, want.punch)
