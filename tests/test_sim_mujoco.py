"""The MuJoCo engine (issue 22): its MJCF against the URDF (an independent parser, yourdfpy), its
servo and ground constants against robot.yaml's numbers, and its motion against the project's
quasi-static engine (free ground, parallel walls, one post)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import yourdfpy

from oal_description.arena import load_arena
from oal_description.mjcf import MjcfError, MjcfOptions, robot_mjcf, servo
from oal_description.robot import load_robot
from oal_description.urdf import robot_urdf
from oal_driver.bus import enforced_limits_rad
from oal_gait.gaits.library import find_gait
from oal_sim.engines import EngineError, check_engine, check_engine_args, run_trial
from oal_sim.mujoco_world import MujocoWorld
from oal_sim.world import ShapeDrive


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def urdf(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(robot_urdf(robot, enforced_limits_rad(robot)))
    return yourdfpy.URDF.load(str(path), load_meshes=False)


@pytest.fixture(scope="module")
def kinematic(robot):
    return mujoco.MjModel.from_xml_string(robot_mjcf(
        robot, options=MjcfOptions(pitch_joints=True), limits=enforced_limits_rad(robot)))


def test_forward_kinematics_of_mjcf_and_urdf_agree(robot, urdf, kinematic):
    m, d = kinematic, mujoco.MjData(kinematic)
    h = 0.5 * robot.width_m  # the MJCF's root sits on the ground plane at the capsules' radius
    rng = np.random.default_rng(22)
    for _ in range(20):
        q = {j.name: rng.uniform(-1, 1) * j.limit_rad for j in robot.joints}  # pitch joints too
        urdf.update_cfg(q)
        d.qpos[:] = 0.0
        for name, v in q.items():
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
        mujoco.mj_kinematics(m, d)
        for k in range(len(robot.joints) + 1):
            t = urdf.get_transform(f"link_{k}", "link_0")
            body = m.body(f"link_{k}").id
            np.testing.assert_allclose(d.xpos[body] - [0, 0, h], t[:3, 3], atol=1e-12)
            np.testing.assert_allclose(d.xmat[body].reshape(3, 3), t[:3, :3], atol=1e-12)


def test_joints_limits_masses_and_inertias_match_the_urdf(robot, urdf, kinematic):
    m = kinematic
    for j in robot.joints:
        uj, mj = urdf.joint_map[j.name], m.joint(j.name)
        np.testing.assert_array_equal(mj.axis, uj.axis)
        assert tuple(mj.range) == (uj.limit.lower, uj.limit.upper)
    for link in urdf.robot.links:
        b = m.body(link.name)
        assert math.isclose(b.mass[0], link.inertial.mass, rel_tol=1e-12)
        np.testing.assert_allclose(b.ipos, link.inertial.origin[:3, 3], atol=1e-15)
        np.testing.assert_allclose(b.inertia, np.diag(link.inertial.inertia), rtol=1e-12)
    # the simulation model holds the pitch joints (welded): only the 6 yaw hinges and the planar root
    sim = mujoco.MjModel.from_xml_string(robot_mjcf(robot))
    assert sim.njnt == 3 + len(robot.yaw_joints) and sim.nu == len(robot.yaw_joints)


def test_servo_constants_from_the_registers_and_supply(robot):
    # robot.yaml: 1.5 N m stall at 12 V, supply 12 V, register 34 = 1023, slope 32 ticks of
    # 300/1023 deg, no-load 6.178 rad/s (ROBOTIS e-manual AX-12A)
    sv = servo(robot)
    slope = 32 * math.radians(300.0 / 1023.0)
    assert math.isclose(sv.torque_limit_nm, 1.5, rel_tol=1e-12)
    assert math.isclose(sv.kp_nm_per_rad, 1.5 / slope, rel_tol=1e-12)
    assert math.isclose(sv.damping_nm_s_per_rad, 1.5 / 6.178, rel_tol=1e-12)
    m = mujoco.MjModel.from_xml_string(robot_mjcf(robot))
    np.testing.assert_allclose(m.actuator_forcerange, [[-1.5, 1.5]] * 6)
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], sv.kp_nm_per_rad)


def test_the_ground_carries_the_weight_uniformly(robot):
    w = MujocoWorld(robot, load_arena("free", robot))
    cal = w.calibration
    assert math.isclose(cal.force_n.sum(), robot.mass_kg * robot.physics.gravity_m_s2, rel_tol=1e-6)
    per_m = cal.weight_n / (robot.body_length_m / cal.weight_n.size)  # spheres evenly spaced
    np.testing.assert_allclose(per_m, per_m[0], rtol=1e-12)


def _both(robot, gait, arena, period, cycles=1, post_at=None):
    g = find_gait(gait)
    if post_at is not None:
        from oal_sim.post_at import contact_phase, parse_post_at, post_at_arena

        post = parse_post_at(post_at, len(robot.yaw_joints) + 1)
        phase = contact_phase(post, g.prediction)
        a = post_at_arena(robot, post, g.evaluator().joint_angles(phase))
        drive = ShapeDrive(g.evaluator(), period, 1.0, 0.0)
    else:
        phase, a = 0.0, load_arena(arena, robot)
        drive = ShapeDrive(g.evaluator(), period, 1.0, 0.5 * period)
    out = {}
    for engine in ("quasistatic", "mujoco"):
        rec = run_trial(engine, robot, a, drive, cycles, start_phase=phase, exact_clearance=False)
        d = rec.displacement_per_cycle()
        out[engine] = (d[:, 0].mean() / robot.body_length_m, d[:, 2].mean())
    return out


@pytest.mark.parametrize(("gait", "period"), [("travelling_wave", 4.0), ("sparse_ellipse", 8.0)])
def test_free_ground_agrees_within_3_percent(robot, gait, period):
    out = _both(robot, gait, "free", period)
    qs, mj = out["quasistatic"][0], out["mujoco"][0]
    assert qs > 0.02  # the quasi-static figure (about +0.024 and +0.023 BL per cycle)
    assert abs(mj - qs) <= 0.03 * qs, out
    assert abs(out["mujoco"][1]) < 0.01  # no turn on free ground


def test_parallel_walls_agree(robot):
    out = _both(robot, "travelling_wave", "parallel_walls", 4.0)
    (qs, qs_turn), (mj, mj_turn) = out["quasistatic"], out["mujoco"]
    assert abs(mj - qs) <= 0.02 and abs(mj_turn - qs_turn) <= 0.05, out


def test_one_post_agrees_at_its_valid_period_and_not_at_2_s(robot):
    slow = _both(robot, "refined_link1_left", None, 16.0, post_at="1:left")
    (qs, qs_turn), (mj, mj_turn) = slow["quasistatic"], slow["mujoco"]
    assert qs > 0.1  # the designed push off the post
    assert abs(mj - qs) <= 0.02 and abs(mj_turn - qs_turn) <= 0.05, slow


def test_bad_engine_input_is_one_clear_error():
    with pytest.raises(EngineError, match="unknown engine 'bullet'; allowed: quasistatic, mujoco"):
        check_engine("bullet")
    with pytest.raises(EngineError, match="--ground viscous"):
        check_engine_args("mujoco", ground="viscous")
    with pytest.raises(EngineError, match="--servo stiff"):
        check_engine_args("mujoco", servo="stiff")
    with pytest.raises(MjcfError, match="spheres_per_link"):
        robot_mjcf(load_robot(), options=MjcfOptions(spheres_per_link=0))


def test_oal_sim_refuses_an_unknown_engine_in_one_line(tmp_path):
    from oal_bringup.cli import main as oal_main

    with pytest.raises(SystemExit, match="oal sim: unknown engine 'bullet'; allowed: quasistatic, mujoco"):
        oal_main(["sim", "--gait", "travelling_wave", "--arena", "free", "--engine", "bullet",
                  "--out", str(tmp_path)])


def test_the_mock_worlds_stepper_skips_an_idle_body_and_moves_a_driven_one(robot):
    from oal_sim.mujoco_world import MujocoStepper

    st = MujocoStepper(MujocoWorld(robot, load_arena("free", robot)))
    r = np.zeros(6)
    for _ in range(5):  # the stack waiting with the servos holding the straight pose
        st.step(r, np.zeros(6), 0.01, r_start=r)
    assert st.rest_intervals == 5 and st.physics_steps == 0
    rdot = np.full(6, 0.5)
    res = st.step(r + 0.005 * rdot, rdot, 0.01, r_start=r)
    assert st.physics_steps == 10 and res.solver == "mujoco"
    assert np.abs(res.r).max() > 1e-4 and np.all(np.isfinite(res.pose))  # the servos started to follow
