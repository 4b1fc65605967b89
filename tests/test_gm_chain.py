"""Planar chain kinematics and body frames: closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description import chain as ch
from oal_description.robot import load_robot

RNG = np.random.default_rng(7)


def test_from_robot_uses_planar_links_of_config():
    robot = load_robot()
    c = ch.Chain.from_robot(robot)
    np.testing.assert_allclose(c.link_lengths, robot.planar_link_lengths())
    assert c.n_links == len(robot.yaw_joints) + 1 and c.n_joints == len(robot.yaw_joints)
    assert c.body_length == pytest.approx(robot.body_length_m)
    assert c.element_lengths.sum() == pytest.approx(c.body_length)


def test_straight_chain_midpoints_in_head_frame():
    c = ch.Chain.equal(3)
    p = ch.link_poses(c, np.zeros(2), "head")
    np.testing.assert_allclose(p.x, [0.0, -1 / 3, -2 / 3], atol=1e-15)
    np.testing.assert_allclose(p.y, 0.0, atol=1e-15)
    np.testing.assert_allclose(p.angle, 0.0)


def test_positive_joint_angle_is_counter_clockwise():
    c = ch.Chain(np.array([1.0, 2.0]))
    p = ch.link_poses(c, np.array([math.pi / 2]), "head")
    # link 2 points to +y (toward the head): its tail end swings to -y (the right)
    assert p.angle[1] == pytest.approx(math.pi / 2)
    assert p.x[1] == pytest.approx(-0.5) and p.y[1] == pytest.approx(-1.0)
    head_end, tail_end = ch.link_segments(c, np.array([math.pi / 2]), "head")
    np.testing.assert_allclose(head_end[1], [-0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose(tail_end[1], [-0.5, -2.0], atol=1e-15)


def test_frames_origin_and_axis():
    c = ch.Chain.from_robot()
    r = RNG.uniform(-1, 1, (5, c.n_joints))
    cm = ch.link_poses(c, r, "com-mean")
    lw = c.link_lengths / c.body_length
    np.testing.assert_allclose(cm.x @ lw, 0.0, atol=1e-14)
    np.testing.assert_allclose(cm.y @ lw, 0.0, atol=1e-14)
    np.testing.assert_allclose(cm.angle @ lw, 0.0, atol=1e-14)
    for name, k in (("head", 1), ("centre", 4), ("tail", 7), ("link:3", 3)):
        p = ch.link_poses(c, r, name)
        np.testing.assert_allclose(p.x[:, k - 1], 0.0, atol=1e-14)
        np.testing.assert_allclose(p.y[:, k - 1], 0.0, atol=1e-14)
        np.testing.assert_allclose(p.angle[:, k - 1], 0.0, atol=1e-14)
    assert ch.parse_frame("centre", 4).link == 2  # even L: the head-side middle link
    assert ch.parse_frame("center", 5).link == 3


@pytest.mark.parametrize("frame", ["head", "centre", "com-mean", "link:5", "tail"])
def test_shape_velocity_is_the_derivative_of_element_positions(frame):
    c = ch.Chain.from_robot(elements_per_link=3)
    r = RNG.uniform(-1, 1, (4, c.n_joints))
    rdot = RNG.normal(size=(4, c.n_joints))
    pts, v = ch.element_shape_velocity(c, r, rdot, frame)
    h = 1e-6
    pp = ch.element_points(c, r + h * rdot, frame)
    pm = ch.element_points(c, r - h * rdot, frame)
    fd = np.stack([(pp.x - pm.x) / (2 * h), (pp.y - pm.y) / (2 * h)], axis=-1)
    np.testing.assert_allclose(v, fd, atol=1e-8)
    ref = ch.element_points(c, r, frame)
    np.testing.assert_allclose(pts.x, ref.x, atol=1e-15)


@pytest.mark.parametrize("frame", ["head", "com-mean", "link:3", "tail"])
def test_shape_jacobian_is_the_derivative_of_link_poses(frame):
    """link_shape_jacobian: each joint's column is the central difference of link_poses in that joint."""
    c = ch.Chain.from_robot()
    r = RNG.uniform(-1.2, 1.2, (3, c.n_joints))
    poses, v, om = ch.link_shape_jacobian(c, r, frame)
    assert v.shape == (3, c.n_links, c.n_joints, 2) and om.shape == (3, c.n_links, c.n_joints)
    h = 1e-6
    for j in range(c.n_joints):
        e = np.zeros(c.n_joints)
        e[j] = h
        pp, pm = ch.link_poses(c, r + e, frame), ch.link_poses(c, r - e, frame)
        np.testing.assert_allclose(v[..., j, 0], (pp.x - pm.x) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(v[..., j, 1], (pp.y - pm.y) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(om[..., j], (pp.angle - pm.angle) / (2 * h), atol=1e-8)
    ref = ch.link_poses(c, r, frame)
    np.testing.assert_allclose(poses.x, ref.x, atol=1e-15)
    np.testing.assert_allclose(poses.angle, ref.angle, atol=1e-15)


def test_world_placement_consistent_across_frames():
    c = ch.Chain.equal(5)
    r = RNG.uniform(-1, 1, c.n_joints)
    g_head = np.array([0.3, -1.2, 0.7])
    world = ch.world_link_poses(c, r, g_head, "head")
    np.testing.assert_allclose([world.x[0], world.y[0], world.angle[0]], g_head, atol=1e-15)
    g_cm = ch.world_frame_pose(c, r, g_head, "head", "com-mean")
    again = ch.world_link_poses(c, r, g_cm, "com-mean")
    np.testing.assert_allclose(again.x, world.x, atol=1e-14)
    np.testing.assert_allclose(again.y, world.y, atol=1e-14)
    np.testing.assert_allclose(again.angle, world.angle, atol=1e-14)
    # link lengths are preserved in the world
    he, te = ch.link_segments(c, r, "head", g_head)
    np.testing.assert_allclose(np.linalg.norm(he - te, axis=-1), c.link_lengths)


@pytest.mark.parametrize("make, msg", [
    (lambda: ch.Chain(np.array([1.0])), "at least 2 links"),
    (lambda: ch.Chain.equal(1), "links >= 2"),
    (lambda: ch.Chain(np.array([1.0, -1.0])), "> 0"),
    (lambda: ch.Chain(np.array([1.0, 1.0]), 0), "elements_per_link"),
    (lambda: ch.parse_frame("belly", 3), "unknown frame"),
    (lambda: ch.parse_frame("link:0", 3), "1..3"),
    (lambda: ch.parse_frame("link:4", 3), "1..3"),
    (lambda: ch.link_poses(ch.Chain.equal(3), np.array([np.nan, 0.0])), "NaN"),
    (lambda: ch.link_poses(ch.Chain.equal(3), np.zeros(3)), "2 entries"),
])
def test_bad_input_is_rejected(make, msg):
    with pytest.raises(ch.ChainError, match=msg):
        make()
