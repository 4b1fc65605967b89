"""Proprioceptive perception: its quasi-static model against independent solvers, its detection against the
simulator's true contacts, and its bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from oal_control.perception.proprio import ProprioError, ProprioPerception, ProprioSettings
from oal_control.perception.statics import GroundStatics
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_gait.mechanics.balance import solve_body_velocity
from oal_sim.detection import Case, run_case
from oal_sim.world import ShapeDrive, World, simulate_gait

ROBOT = load_robot()


def test_free_ground_torques_match_the_simulators_servo_torques() -> None:
    # the World solves its own convex program (oal_sim.quasistatic); its servo torques on free ground are
    # the ground forces' moments the perception model computes from the actual shape and rates
    gait = find_gait("head_contact_left_ellipse")
    drive = ShapeDrive(gait.evaluator(), 4.0, 1.0, 0.0)
    world = World(ROBOT, load_arena("free", ROBOT), r0=drive.angles(np.array(0.0)))
    rec = simulate_gait(world, drive, 1, 40, exact_clearance=False)
    assert rec.joint_torque is not None
    st = GroundStatics(ROBOT)
    dt = np.diff(rec.t)
    for k in (5, 15, 25, 35):
        mid = 0.5 * (rec.r[k] + rec.r[k + 1])
        rate = (rec.r[k + 1] - rec.r[k]) / dt[k]
        np.testing.assert_allclose(st.free(mid, rate), rec.joint_torque[k], atol=2e-4)
    assert np.max(np.abs(rec.joint_torque)) > 0.05  # the torques compared are not trivially small


def test_a_held_point_gives_the_balance_solvers_reaction() -> None:
    # oal_gait's force balance with the link frame's lateral velocity fixed (the paper's V1 model)
    st = GroundStatics(ROBOT)
    r = np.array([0.5, -0.4, 0.3, 0.1, -0.3, 0.4])
    rd = np.array([0.3, 0.4, -0.2, 0.5, 0.1, -0.3])
    links, offs = np.array([[0], [2], [5]]), np.array([[0.01], [0.0], [-0.03]])
    held = st.held(r, rd, links, offs)
    assert held.converged.all()
    for b in range(3):
        sol = solve_body_velocity(st.chain, st.ground, r, rd, f"link:{links[b, 0] + 1}", fixed=("y",),
                                  offset=np.array(offs[b, 0]))
        assert held.force_n[b, 0] == pytest.approx(float(sol.reaction[0]) * st.weight_per_m, rel=1e-6)


def test_head_contacts_detected_against_the_worlds_contacts() -> None:
    # one post beside the head (config/arenas/single_post.yaml), the head-contact gait, one cycle after the
    # ramp; truth = the World's post contacts that carry force; loads through the AX-12A register model
    from oal_driver.mock.load_register import load_noise

    case = Case("head_contact_left_ellipse", "single_post", 0, 0.0, cycles=1)
    res = run_case(case, load_noise(), lab=False, contacts=True)
    assert res.error is None
    head = [(e, lat) for e, lat in zip(res.events, res.latency["proprioceptive"], strict=True) if e.link == 0]
    assert len(head) == 2 and {e.side for e, _ in head} == {1, -1}  # the head meets the post on both sides
    assert all(lat is not None and lat <= 0.25 for _, lat in head)
    assert res.false_alarms["proprioceptive"] == 0
    # the post moves the torques by far more than the register's noise (8 units = 12 mN m), and the register
    # reports that change to within its noise, offset and the dead band (docs/perception.md, the diagnosis)
    for row in res.contacts:
        dtau, reg = np.array(row.dtau_nm), np.array(row.register_nm)
        assert row.force_n > 0.5 and np.max(np.abs(dtau)) > 0.05
        assert np.max(np.abs(reg - dtau)) < 0.06


def test_the_tracker_reports_a_firm_update_at_once_and_a_weak_one_when_confirmed() -> None:
    from oal_control.perception.proprio import ContactTracker, Hypothesis

    firm, weak = Hypothesis((0,), (1,), 500.0, 5.0, (-2.0,)), Hypothesis((2,), (-1,), 40.0, 5.0, (0.5,))
    none = Hypothesis((), (), 3.0, 3.0, ())
    tr = ContactTracker(confirm=3, window=4, gain=300.0)
    assert [(c.link, c.side) for c in tr.update(0.0, firm)] == [(0, 1)]  # 495 of chi-square gained at once
    assert tr.update(0.04, weak) and [c.link for c in tr.contacts] == [0]  # one weak update: not yet
    tr.update(0.08, weak)
    assert [c.link for c in tr.update(0.12, weak)] == [0, 2]  # 3 of the last 4
    for t in (0.16, 0.2, 0.24):
        tr.update(t, none)
    assert [c.link for c in tr.update(0.28, none)] == []  # kept while in the window, then dropped


def test_no_contact_sensed_on_free_ground() -> None:
    # the same pipeline without posts: the register's noise, offset and dead band and the tick
    # quantisation raise no contact over a ramp and a cycle of the head-contact gait
    from oal_driver.mock.load_register import load_noise

    res = run_case(Case("head_contact_left_ellipse", "free", 0, 0.0, cycles=1), load_noise(), lab=False)
    assert res.error is None and res.events == [] and res.false_alarms["proprioceptive"] == 0


def test_stale_joint_states_are_invalid_and_bad_inputs_one_clear_line() -> None:
    pp = ProprioPerception(ROBOT, ProprioSettings(stale_s=0.2))
    z = np.zeros(6)
    assert not pp.update(0.0, z, z, z).valid  # nothing to difference yet
    assert pp.update(0.04, z + 0.01, z, z).valid
    assert not pp.update(1.0, z + 0.02, z, z).valid  # 0.96 s since the last joint states
    with pytest.raises(ProprioError, match=r"load of yaw joint 3 \(joint_5\) is \+1\.6 N m, beyond") as info:
        pp.update(1.04, z, z, np.array([0.0, 0.0, 1.6, 0.0, 0.0, 0.0]))
    assert "\n" not in str(info.value)
    with pytest.raises(ProprioError, match="must have 6 yaw joint values"):
        pp.update(1.08, np.zeros(5), z, z)
    with pytest.raises(ProprioError, match="NaN or infinite"):
        pp.update(1.08, z, np.full(6, np.nan), z)
    with pytest.raises(ProprioError, match="chi2_floor"):
        ProprioSettings(chi2_floor=50.0, chi2_free=40.0)


def test_the_position_lag_reads_through_the_servo_law() -> None:
    # e-manual compliance: nothing within the margin, the punch just beyond it, the limit after the slope
    pp = ProprioPerception(ROBOT)
    tick = np.radians(300.0) / 1023
    pp.set_compliance(1.5, 1 * tick, 32 * tick, punch_nm=1.5 * 32 / 1023)
    errors = np.array([0.5 * tick, 1.01 * tick, 17 * tick, -40 * tick, 0.0, -33 * tick])
    lag = pp.lag_torque(errors, np.zeros(6))
    np.testing.assert_allclose(lag, [0.0, 1.5 * 32 / 1023, 1.5 * 32 / 1023 + (1.5 - 1.5 * 32 / 1023) * 0.5,
                                     -1.5, 0.0, -1.5], atol=2e-3)
    with pytest.raises(ProprioError, match="punch_nm must be finite and >= 0"):
        pp.set_compliance(1.5, tick, 32 * tick, punch_nm=-1.0)


def test_a_force_signature_is_the_derivative_of_an_independent_balance() -> None:
    # the torque change per newton along a link's normal (or the head tip's axis) against central differences
    # of a balance solved here by scipy element by element: W(xi) + F = 0, then each joint's tail-side moments
    from scipy.optimize import fsolve

    from oal_gait.mechanics.rft import CoulombFriction

    ground = CoulombFriction(ROBOT.physics.mu_t, ROBOT.physics.mu_n, 0.01)  # the smoothing of the signature
    st = GroundStatics(ROBOT, ground=ground)
    r = np.array([0.5, -0.4, 0.3, 0.1, -0.3, 0.4])
    rd = np.array([0.3, 0.4, -0.2, 0.5, 0.1, -0.3])
    links, offs = np.array([0, 2, 5, 0]), np.array([-0.02, 0.01, 0.03, 0.06])
    axial = np.array([0, 0, 0, 1], bool)
    free, sig = st.free_and_signatures(r, rd, links, offs, axial)
    sh = st.shape(r, rd)
    w = st.weight_per_m

    def element_forces(xi: np.ndarray) -> np.ndarray:
        out = np.zeros_like(sh.p)
        for e in range(sh.p.shape[0]):
            v = sh.vs[e] + xi[:2] + xi[2] * np.array([-sh.p[e, 1], sh.p[e, 0]])
            c, s = sh.ax[e]
            local = ground.force(np.array([c * v[0] + s * v[1], c * v[1] - s * v[0]]), sh.length[e]) * w
            out[e] = [c * local[0] - s * local[1], s * local[0] + c * local[1]]
        return out

    def torques(point: np.ndarray, force: np.ndarray, link: int) -> np.ndarray:
        def wrench(xi: np.ndarray) -> np.ndarray:
            f = element_forces(xi)
            return np.array([f[:, 0].sum() + force[0], f[:, 1].sum() + force[1],
                             np.sum(sh.p[:, 0] * f[:, 1] - sh.p[:, 1] * f[:, 0])
                             + point[0] * force[1] - point[1] * force[0]])

        xi = fsolve(wrench, np.zeros(3), xtol=1e-13)
        f = element_forces(xi)
        tau = np.zeros(6)
        for j in range(6):
            rel = sh.p[sh.tail[j]] - sh.joints[j]
            m = np.sum(rel[:, 0] * f[sh.tail[j], 1] - rel[:, 1] * f[sh.tail[j], 0])
            if link > j:
                m += (point[0] - sh.joints[j, 0]) * force[1] - (point[1] - sh.joints[j, 1]) * force[0]
            tau[j] = -m
        return tau

    np.testing.assert_allclose(free, torques(np.zeros(2), np.zeros(2), 0), atol=1e-9)
    h = 1e-3
    for p in range(links.size):
        u = sh.link_axis[links[p]]
        d = u if axial[p] else np.array([-u[1], u[0]])
        point = sh.link_mid[links[p]] + offs[p] * u
        fd = (torques(point, h * d, int(links[p])) - torques(point, -h * d, int(links[p]))) / (2 * h)
        np.testing.assert_allclose(sig[p], fd, atol=2e-5)
        assert np.max(np.abs(sig[p])) > 0.01  # a newton moves the torques by more than the tolerance
