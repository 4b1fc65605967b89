"""Lab perception against geometry facts: posts placed at known distances from known links of a known body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_control.perception.lab import (
    CONTACT_MARGIN_M,
    LabPerception,
    LabPerceptionError,
    LabSettings,
    PostMapError,
    load_post_map,
)
from oal_description.arena import Arena
from oal_description.robot import load_robot

ROBOT = load_robot()
L = ROBOT.body_length_m
HW = 0.5 * ROBOT.width_m
R = 0.02
CUTS = np.concatenate([[0.0], [j.s_m for j in ROBOT.yaw_joints], [L]])


def straight_markers(x0: float, y0: float, heading: float) -> np.ndarray:
    """Markers of the straight body whose centre is (x0, y0), head toward ``heading``: s from the head tip."""
    s = np.asarray(ROBOT.marker_s_m)
    u = np.array([math.cos(heading), math.sin(heading)])
    return np.array([x0, y0]) + (0.5 * L - s)[:, None] * u[None, :]


def arena(posts: list[list[float]]) -> Arena:
    centres = np.array(posts, dtype=float).reshape(-1, 2)
    return Arena("lab", "", centres, R, np.zeros((0, 2, 2)), (0.0, 0.0, 0.0))


def link_mid_s(k: int) -> float:
    return float(0.5 * (CUTS[k] + CUTS[k + 1]))


def test_clearance_and_side_of_posts_at_known_distances_from_known_links() -> None:
    heading = 0.7
    u = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-u[1], u[0]])
    centre = np.array([1.0, -0.5])
    # post 0: 0.010 m from link 1 (second link) on its left; post 1: 0.001 m from link 4 on its right
    p0 = centre + (0.5 * L - link_mid_s(1)) * u + (HW + R + 0.010) * left
    p1 = centre + (0.5 * L - link_mid_s(4)) * u - (HW + R + 0.001) * left
    lab = LabPerception(ROBOT, arena([p0.tolist(), p1.tolist()]))
    p = lab.update(3.0, straight_markers(*centre, heading), True)
    assert p.valid and p.source == "lab" and p.clearance is not None
    assert p.clearance.shape == (2, 7)
    assert p.clearance[0, 1] == pytest.approx(0.010, abs=1e-6)
    assert p.clearance[1, 4] == pytest.approx(0.001, abs=1e-6)
    assert np.argmin(p.clearance[0]) == 1 and np.argmin(p.clearance[1]) == 4
    # only post 1 is within the contact margin (3 mm), on link 4's right
    assert [(c.link, c.side, c.post) for c in p.contacts] == [(4, -1, 1)]
    assert p.contacts[0].t == 3.0
    # the pose of the fitted chain: straight at the given heading
    assert lab.pose is not None and lab.pose[2] == pytest.approx(heading, abs=1e-6)


def test_posts_ahead_are_in_the_body_frame_nearest_first() -> None:
    far, near, behind, beyond = [1.0, 0.1], [0.5, -0.05], [-0.7, 0.0], [1.2, 0.0]  # 1.5 BL = 1.08 m
    lab = LabPerception(ROBOT, arena([far, near, behind, beyond]))
    p = lab.update(0.0, straight_markers(0.0, 0.0, 0.0), True)
    # body frame = com-mean: the straight body's centre, x along the body toward the head
    np.testing.assert_allclose(p.posts_ahead, [near, far], atol=1e-6)
    up = straight_markers(0.0, 0.0, math.pi / 2)
    rotated = LabPerception(ROBOT, arena([[0.0, 0.5]])).update(0.0, up, True)
    np.testing.assert_allclose(rotated.posts_ahead, [[0.5, 0.0]], atol=1e-6)  # straight ahead of the head


def test_contact_margin_is_stated_and_used() -> None:
    heading = 0.0
    for gap, touching in ((CONTACT_MARGIN_M - 5e-4, True), (CONTACT_MARGIN_M + 5e-4, False)):
        post = [0.5 * L - link_mid_s(0), HW + R + gap]
        p = LabPerception(ROBOT, arena([post])).update(0.0, straight_markers(0.0, 0.0, heading), True)
        assert bool(p.contacts) is touching
    wide = LabPerception(ROBOT, arena([[0.0, HW + R + 0.02]]), LabSettings(contact_margin_m=0.03))
    assert [c.side for c in wide.update(0.0, straight_markers(0.0, 0.0, 0.0), True).contacts] == [1]


def test_mocap_dropout_holds_the_last_percept_then_is_invalid() -> None:
    post = [0.5 * L - link_mid_s(2), HW + R + 0.001]
    lab = LabPerception(ROBOT, arena([post]), LabSettings(stale_s=0.1))
    good = lab.update(1.0, straight_markers(0.0, 0.0, 0.0), True)
    assert good.valid and good.contacts
    nan = np.full((8, 2), np.nan)
    held = lab.update(1.05, nan, False)
    assert held.valid and held.t == 1.05 and held.contacts == good.contacts
    stale = lab.update(1.2, nan, False)
    assert not stale.valid and stale.contacts == () and stale.clearance is not None
    assert np.all(np.isnan(stale.clearance))
    # three markers occluded: the chain is still fitted from the other five
    partial = straight_markers(0.0, 0.0, 0.0)
    partial[[1, 4, 6]] = np.nan
    again = lab.update(1.3, partial, True)
    assert again.valid and [(c.link, c.side) for c in again.contacts] == [(2, 1)]


def test_without_a_post_map_there_is_no_clearance() -> None:
    p = LabPerception(ROBOT, None).update(0.0, straight_markers(0.0, 0.0, 0.0), True)
    assert p.valid and p.clearance is None and p.contacts == () and p.posts_ahead.shape == (0, 2)


def test_bad_inputs_are_one_clear_line(tmp_path) -> None:
    with pytest.raises(PostMapError, match="no such file") as info:
        load_post_map(tmp_path / "posts.yaml")
    assert "\n" not in str(info.value)
    bad = tmp_path / "bad.yaml"
    bad.write_text("posts: {radius: 0.02, centers: [[0, 1]\n")
    with pytest.raises(PostMapError, match="not valid YAML"):
        load_post_map(bad)
    bad.write_text("posts: {radius: 0.02, centers: [[0, 1]]}\nheight: 3\n")
    with pytest.raises(PostMapError, match=r"unknown key\(s\) \['height'\]"):
        load_post_map(bad)
    good = tmp_path / "good.yaml"
    good.write_text("name: lab\nunits: m\nposts: {radius: 0.0125, centers: [[0.5, 0.1], [0.9, -0.2]]}\n")
    pm = load_post_map(good)
    assert pm.n_posts == 2 and pm.post_radius_m == 0.0125
    with pytest.raises(LabPerceptionError, match=r"midline must be \(8, 2\)"):
        LabPerception(ROBOT, pm).update(0.0, np.zeros((7, 2)), True)
