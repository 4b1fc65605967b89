"""The AX-12A present load register model against the e-manual's layout and examples, not against itself.

e-manual (AX/MX Protocol 1.0 control table, Present Load, address 40, 2 bytes little-endian): range
0..2047, unit about 0.1 %; 0..1023 = CCW, 1024..2047 = CW (bit 10 the direction, bits 11..15 zero);
"1,024 is equal to 0"; "512 means the load is detected in the direction of CCW about 50 % of the
maximum torque". shared/notes/ax12a-protocol1.md: bit 10 = 0 CCW, 1 CW.
"""

from __future__ import annotations

import numpy as np
import pytest

from oal_description.robot import load_robot
from oal_driver.mock.load_register import (
    LoadNoise,
    LoadRegisterError,
    LoadRegisterModel,
    decode_load,
    encode_load,
    load_noise,
)
from oal_driver.mock.servo import SimServo
from oal_driver.protocol.units import load_to_effort_nm

STALL = 1.5  # N m at 12 V (e-manual), robot.yaml's supply


def test_decode_follows_the_emanual_examples() -> None:
    assert decode_load(512) == 512  # CCW about 50 % of max torque
    assert decode_load(1024) == 0  # "1,024 is equal to 0"
    assert decode_load(1024 + 512) == -512  # the same load clockwise
    assert decode_load(2047) == -1023
    assert decode_load(0) == 0


@pytest.mark.parametrize("value", [2048, 4096, 0xFFFF, -1])
def test_values_beyond_the_register_are_out_of_range(value: int) -> None:
    with pytest.raises(LoadRegisterError, match=r"out of range 0\.\.2047") as info:
        decode_load(value)
    assert "\n" not in str(info.value)


def test_register_bytes_of_a_clockwise_half_load() -> None:
    # 0.75 N m clockwise on a 1.5 N m servo: 512 units with bit 10 set = 0x0600, little-endian 00 06
    servo = SimServo(1)
    servo.table.set("torque_enable", 1)
    servo.output_torque_nm = -0.75
    servo.load_model = LoadRegisterModel(STALL, 1, LoadNoise.ideal())
    servo.step(0.004)
    assert servo.table.read(40, 2) == bytes([0x00, 0x06])
    assert load_to_effort_nm(int.from_bytes(servo.table.read(40, 2) or b"", "little")) == pytest.approx(
        -0.75, abs=STALL / 1023)


def test_drive_output_quantised_and_saturated_at_the_torque_limit() -> None:
    m = LoadRegisterModel(STALL, 3, LoadNoise.ideal())
    assert m.registers(np.array([0.75, -3.0, 1.5 / 1023 * 10.4])) == [512, 1023 | 1024, 10]
    assert m.registers(np.array([3.0, -3.0, 0.3]), torque_limit=400) == [400, 400 | 1024, 205]
    assert m.registers(np.array([1.0, -1.0, 0.5]), torque_limit=0) == [0, 0, 0]  # torque off: no drive
    assert encode_load(-1023) == 2047 and encode_load(7) == 7


def test_dead_band_noise_and_offset_have_the_configured_figures() -> None:
    band = LoadRegisterModel(STALL, 3, LoadNoise(dead_band_units=16))
    assert band.registers(np.array([15 * STALL / 1023, -15 * STALL / 1023, 16 * STALL / 1023])) == [0, 0, 16]
    noise = LoadNoise(noise_sd_units=8.0, offset_sd_units=4.0, dead_band_units=16)
    m = LoadRegisterModel(STALL, 2, noise, seed=5)
    reads = np.array([m.units(np.array([0.3, 0.0])) for _ in range(4000)])  # 205 units
    assert np.std(reads[:, 0]) == pytest.approx(8.0, rel=0.1)
    assert np.all((reads[:, 1] == 0) | (np.abs(reads[:, 1]) >= 16))  # nothing read inside the dead band
    assert np.mean(reads[:, 0]) - 205 == pytest.approx(m.offset_units[0], abs=0.6)
    assert np.all(np.abs(reads[:, 0]) <= 1023)


def test_the_config_file_states_its_figures_and_refuses_unknown_keys(tmp_path) -> None:
    n = load_noise()
    assert (n.noise_sd_units, n.offset_sd_units, n.dead_band_units) == (8.0, 4.0, 16)
    bad = tmp_path / "load.yaml"
    bad.write_text("present_load: {noise_sd_units: 8, offset_sd_units: 4, dead_band_units: 16, gain: 2}\n")
    with pytest.raises(LoadRegisterError, match=r"unknown key\(s\) \['gain'\]"):
        load_noise(bad)
    bad.write_text("present_load: [1, 2\n")
    with pytest.raises(LoadRegisterError, match="not valid YAML"):
        load_noise(bad)
    bad.write_text("present_load: {noise_sd_units: 8, offset_sd_units: 4, dead_band_units: 2000}\n")
    with pytest.raises(LoadRegisterError, match="dead_band_units must be a number in 0..1023"):
        load_noise(bad)
    with pytest.raises(LoadRegisterError, match="no such file"):
        load_noise(tmp_path / "missing.yaml")


def test_robot_full_scale_is_the_stall_torque_at_the_supply() -> None:
    robot = load_robot()
    m = LoadRegisterModel.for_robot(robot)
    a = robot.actuator
    assert m.full_scale_nm == pytest.approx(a.stall_torque_nm * a.supply_voltage_v / a.rated_voltage_v)
    assert m.n_servos == len(robot.yaw_joints)
