"""The URDF generated from the robot description, checked through an independent parser (yourdfpy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
import yourdfpy

from oal_bringup.cli import main as oal_main
from oal_description.chain import Chain, link_poses, link_segments
from oal_description.configdir import config_dir
from oal_description.robot import RobotConfigError, load_robot, parse_robot
from oal_description.urdf import robot_urdf
from oal_driver.bus import ServoJoint, enforced_limits_rad
from support.ax12 import TICKS_PER_RAD

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "config" / "robot.urdf"


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def model(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(robot_urdf(robot, enforced_limits_rad(robot)))
    return yourdfpy.URDF.load(str(path), load_meshes=False)


def test_committed_urdf_is_the_generated_one(robot):
    assert COMMITTED.read_text() == robot_urdf(robot, enforced_limits_rad(robot)), \
        "config/robot.urdf is stale: run `oal robot urdf -o config/robot.urdf`"


def test_oal_robot_urdf_writes_the_generated_file(robot, tmp_path):
    out = tmp_path / "r.urdf"
    assert oal_main(["robot", "urdf", "-o", str(out)]) == 0
    assert out.read_text() == robot_urdf(robot, enforced_limits_rad(robot))


def test_parses_with_the_joints_of_joint_states(robot, model):
    assert model.validate()
    assert model.base_link == "link_0"
    assert model.actuated_joint_names == [j.name for j in robot.joints]
    for j in robot.joints:
        uj = model.joint_map[j.name]
        assert uj.type == "revolute"
        np.testing.assert_array_equal(uj.axis, [0, 0, 1] if j.axis == "yaw" else [0, 1, 0])
        # the range the driver holds the servo in: its angle limit registers (6, 8), as it writes them,
        # turned into angles with the e-manual's 1023 ticks over 300 degrees (not the driver's units)
        spec = ServoJoint(j.name, j.servo_id, j.axis, j.direction, j.offset_ticks, j.limit_rad)
        cw, ccw = spec.angle_limit_ticks()
        ends = sorted(j.direction * (t - 512 - j.offset_ticks) / TICKS_PER_RAD for t in (cw, ccw))
        assert (uj.limit.lower, uj.limit.upper) == pytest.approx(ends, abs=1e-10)  # the URDF has 12 digits
        assert -j.limit_rad <= uj.limit.lower < uj.limit.upper <= j.limit_rad
        assert uj.limit.effort == robot.actuator.stall_torque_nm
        assert uj.limit.velocity == robot.actuator.no_load_speed_rad_s


def test_mass_and_inertia(robot, model):
    links = model.robot.links
    assert len(links) == len(robot.joints) + 1
    total = sum(link.inertial.mass for link in links)
    assert math.isclose(total, len(robot.joints) * robot.actuator.module_mass_kg, rel_tol=1e-9)
    for link in links:
        inertia = link.inertial.inertia
        assert np.all(np.linalg.eigvalsh(inertia) > 0)  # positive definite
        ixx, iyy, izz = np.diag(inertia)
        assert ixx + iyy >= izz and iyy + izz >= ixx and izz + ixx >= iyy  # triangle inequality of a body


def _chain_joint_positions(robot, chain, r):
    """Joint axis positions (head frame) of every servo joint, from the planar chain model."""
    head_end, tail_end = link_segments(chain, r, "head")
    cuts = np.concatenate([[0.0], np.cumsum(chain.link_lengths)])
    out = {}
    for j in robot.joints:
        p = int(np.searchsorted(cuts, j.s_m + 1e-12, side="right")) - 1  # planar link holding the joint
        u = (tail_end[p] - head_end[p]) / chain.link_lengths[p]
        out[j.name] = (head_end[p] + (j.s_m - cuts[p]) * u, p)
    return out, tail_end[-1]


def test_forward_kinematics_match_the_chain_model(robot, model):
    chain = Chain.from_robot(robot)
    rng = np.random.default_rng(15)
    for _ in range(25):
        r = rng.uniform(-1.0, 1.0, chain.n_joints) * robot.yaw_limits_rad()
        cfg = dict.fromkeys(model.actuated_joint_names, 0.0)
        cfg.update(zip(robot.yaw_joint_names, r, strict=True))
        model.update_cfg(cfg)
        joints, tail_tip = _chain_joint_positions(robot, chain, r)
        theta = link_poses(chain, r, "head").angle
        for k, j in enumerate(robot.joints, start=1):
            t = model.get_transform(f"link_{k}", "link_0")
            pos, p = joints[j.name]
            np.testing.assert_allclose(t[:3, 3], [pos[0], pos[1], 0.0], atol=1e-12)
            # link_k (behind joint k) lies in planar link p, the one starting at or holding joint k
            np.testing.assert_allclose(t[:3, 0], [math.cos(theta[p]), math.sin(theta[p]), 0.0], atol=1e-12)
        tail = model.get_transform(f"link_{len(robot.joints)}", "link_0") @ [-robot.tail_length_m, 0, 0, 1]
        np.testing.assert_allclose(tail[:3], [tail_tip[0], tail_tip[1], 0.0], atol=1e-12)


def test_pitch_lifts_the_body_and_keeps_the_module_length(robot, model):
    rng = np.random.default_rng(3)
    cfg = dict(zip(model.actuated_joint_names, rng.uniform(-0.8, 0.8, len(robot.joints)), strict=True))
    model.update_cfg(cfg)
    pts = np.array(
        [model.get_transform(f"link_{k}", "link_0")[:3, 3] for k in range(1, len(robot.joints) + 1)]
    )
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(pts, axis=0), axis=1), robot.module_length_m, atol=1e-12
    )
    assert np.abs(pts[:, 2]).max() > 0.01  # pitch moves the chain out of the plane


def test_actuator_section_is_validated():
    raw = yaml.safe_load((config_dir() / "robot.yaml").read_text())
    raw["actuator"]["mass_kg"] = 1.0
    with pytest.raises(RobotConfigError, match="actuator: unknown keys \\['mass_kg'\\]"):
        parse_robot(raw)
    del raw["actuator"]["mass_kg"]
    raw["actuator"]["module_mass_kg"] = 0
    with pytest.raises(RobotConfigError, match="actuator.module_mass_kg"):
        parse_robot(raw)


def test_colcon_installs_the_urdf(robot):
    from oal_bringup.rosenv import find_workspace

    installed = (
        find_workspace() / "install" / "oal_description" / "share" / "oal_description" / "urdf" / "robot.urdf"
    )
    assert installed.is_file(), f"{installed} missing: build the workspace (make ws)"
    assert installed.read_text() == robot_urdf(robot, enforced_limits_rad(robot))


def test_urdf_limits_are_the_ticks_the_driver_writes(robot, model):
    """+-1.5708 rad in robot.yaml: the driver writes angle limits 206..818 (rounded inward), +-1.566 rad."""
    j = robot.joints[0]
    assert (j.limit_rad, j.direction, j.offset_ticks) == (1.5708, 1, 0)
    spec = ServoJoint(j.name, j.servo_id, j.axis, j.direction, j.offset_ticks, j.limit_rad)
    assert spec.angle_limit_ticks() == (206, 818)
    uj = model.joint_map[j.name]
    assert uj.limit.upper == pytest.approx(306 / TICKS_PER_RAD, abs=1e-10)
    assert uj.limit.lower == pytest.approx(-306 / TICKS_PER_RAD, abs=1e-10)
    # every goal the driver can send stays inside the URDF's range
    for angle in (-3.0, -1.5708, 1.5708, 3.0):
        ticks, _ = spec.goal_ticks(angle)
        assert uj.limit.lower - 1e-10 <= (ticks - 512) / TICKS_PER_RAD <= uj.limit.upper + 1e-10
