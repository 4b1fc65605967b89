"""`oal doctor --arena NAME`: post markers streamed by (simulated) Motive against the arena's post centres.

The NatNet simulator streams a marker on top of every post as Motive does (unlabeled markers beside
the robot's marker set, in Motive's y-up axes); the doctor decodes them with its own client.
"""

from __future__ import annotations

import json

import numpy as np

from oal_bringup.cli import main as oal_main
from oal_bringup.doctor import FAIL, OK, MotiveSpec, PostSpec, check_posts
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_tracking.natnet.sim import NatNetServer, ScriptedSerpenoid, ServerConfig
from oal_tracking.post_check import PostMatch

ROBOT = load_robot()


def _server(posts_xy: np.ndarray) -> NatNetServer:
    tops = tuple((float(x), float(y), 0.1) for x, y in posts_xy)  # a marker 10 cm up each post
    return NatNetServer(ServerConfig(command_port=0, extra_markers=tops), ScriptedSerpenoid())


def _spec(port: int) -> MotiveSpec:
    return MotiveSpec(command_port=port, marker_s_m=tuple(ROBOT.marker_s_m), marker_set=ROBOT.marker_set,
                      listen_s=0.6)


def test_every_post_in_place_passes():
    arena = load_arena("single_post", robot=ROBOT)
    with _server(arena.posts + [0.002, -0.001]) as srv:
        f = check_posts(_spec(srv.command_port), PostSpec("single_post", tuple(map(tuple, arena.posts))))
    assert f.status == OK, f.message
    assert f.details["frames"] > 10
    (row,) = f.details["posts"]
    assert row["dx_m"] == np.float32(0.002).item() or abs(row["dx_m"] - 0.002) < 1e-6
    assert abs(row["dy_m"] + 0.001) < 1e-6 and row["within_fraction"] == 1.0


def test_a_moved_and_a_missing_post_are_named():
    arena = load_arena("sparse_posts", robot=ROBOT, seed=2)
    placed = arena.posts.copy()
    placed[4] += [0.0, 0.03]  # 3 cm too far left (world y)
    placed = np.delete(placed, 7, axis=0)  # post 8 not there
    with _server(placed) as srv:
        f = check_posts(_spec(srv.command_port),
                        PostSpec("sparse_posts", tuple(map(tuple, arena.posts)), tolerance_m=0.01))
    assert f.status == FAIL
    assert f"2 of {arena.n_posts} posts not within 10 mm" in f.message
    assert "post 5 off by 30 mm (dx +0.000, dy +0.030 m)" in f.message
    assert "post 8 not seen" in f.message
    assert "oal arena show sparse_posts" in f.fix


def test_doctor_command_checks_the_posts(capsys):
    arena = load_arena("single_post", robot=ROBOT)
    with _server(arena.posts) as srv:
        code = oal_main(["doctor", "--skip", "serial", "--skip", "servos", "--skip", "disk", "--skip", "ros",
                         "--command-port", str(srv.command_port), "--listen", "0.5", "--arena", "single_post",
                         "--json"])
    out = json.loads(capsys.readouterr().out)
    posts = [f for f in out["findings"] if f["check"] == "posts of single_post"]
    assert code == 0 and len(posts) == 1 and posts[0]["status"] == "ok", out
    assert oal_main(["doctor", "--skip", "serial", "--arena", "dense_post"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no arena 'dense_post'" in err[0]


def test_matching_is_per_frame_nearest_within_the_search():
    m = PostMatch(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.01)
    m.add(np.array([[0.005, 0.0], [1.02, 0.0], [5.0, 5.0]]))
    m.add(np.array([[0.004, 0.0]]))
    a, b = m.summary()
    assert a.within_fraction == 1.0 and abs(a.dx_m - 0.0045) < 1e-12
    assert b.within_fraction == 0.0 and abs(b.offset_m - 0.02) < 1e-12  # seen once, off by 2 cm
