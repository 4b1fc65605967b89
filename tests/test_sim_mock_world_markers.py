"""The mock world's marker stream: a continuous body at 120 FPS, through snaps and a lagging world."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.mock_world import MarkerPlayback, MockWorld, MockWorldError, ServoReading
from oal_sim.world import ShapeDrive, World

ROBOT = load_robot()
DEG_PER_TICK = 300.0 / 1023.0  # AX-12A: 0..1023 over 300 degrees, centre 512
FPS = 120.0
MAX_MOVE_M = 1.2 / FPS  # the mock world's default: 1.2 m/s, 1 cm per frame


def ticks_of(r: np.ndarray) -> dict[int, int]:
    """Servo readings of yaw angles r (the e-manual's formula), rounded like a real servo's."""
    out = {j.servo_id: 512 for j in ROBOT.joints}
    for j, angle in zip(ROBOT.yaw_joints, r, strict=True):
        out[j.servo_id] = int(round(512 + j.offset_ticks + j.direction * math.degrees(angle) / DEG_PER_TICK))
    return out


def frame_moves(frames: np.ndarray) -> np.ndarray:
    """Largest marker displacement between consecutive frames (F-1,)."""
    return np.linalg.norm(np.diff(frames, axis=0), axis=2).max(axis=1)


def test_playback_bounds_each_frame_and_then_shows_the_newest_body() -> None:
    start = np.column_stack([np.linspace(0.0, 0.63, 8), np.zeros(8)])
    play = MarkerPlayback(start, 0.03, 0.01)
    near = start + [0.004, 0.0]
    play.follow(np.array([0.01]), near[None])
    np.testing.assert_allclose(play.markers(0, 0.0)[0][:, :2], near)  # on time: the newest at once
    far = near + [0.0, 0.048]  # one piece 4.8 cm away (a jump): five frames of at most 1 cm
    play.follow(np.array([0.02]), far[None])
    frames = np.array([near] + [play.markers(k, 0.0)[0][:, :2] for k in range(6)])
    assert frame_moves(frames).max() <= 0.01 + 1e-12
    np.testing.assert_allclose(frames[5], far, atol=1e-12)
    np.testing.assert_allclose(frames[6], far)
    assert play.behind_frames == 4
    play.reset(start)  # put there (the first reading), not moved there
    np.testing.assert_allclose(play.markers(0, 0.0)[0][:, :2], start)
    with pytest.raises(MockWorldError, match="max_move_m"):
        MarkerPlayback(start, 0.03, 0.0)


def test_markers_move_at_most_a_centimetre_per_frame_through_a_snap_and_a_stalled_world() -> None:
    # head_contact_left_ellipse among the demo's sparse posts: at t = 7.46 s the body, preloaded
    # against posts through its compliant servos, is released and turns 0.15 rad in one step (a
    # quasi-static snap, docs/simulator.md); from 8.0 s the world misses 0.3 s of readings
    drive = ShapeDrive(find_gait("head_contact_left_ellipse").evaluator(), 4.0, 1.0, 1.0)
    world = World(ROBOT, load_arena("sparse_posts", ROBOT), "coulomb")
    play = MarkerPlayback(world.markers(), 0.03, MAX_MOVE_M)
    mock = MockWorld(ROBOT, world, play)
    readings = np.arange(-1.0, 8.8, 0.01)
    stalled = (readings > 8.0) & (readings < 8.3)
    shown, truth, k = [], [], 0
    for f in np.arange(-1.0, 9.3, 1.0 / FPS):  # 120 FPS frames between the 100 Hz readings
        while k < len(readings) and readings[k] <= f:
            if not stalled[k]:
                tk = float(readings[k])
                mock.apply(ServoReading(tk, ticks_of(drive.angles(np.array([tk]))[0])))
                truth.append(world.markers())
            k += 1
        shown.append(play.markers(0, f)[0][:, :2])
    shown_a, truth_a = np.array(shown), np.array(truth)
    jumps = frame_moves(truth_a)
    assert jumps.max() > 0.1 and np.sort(jumps)[-2] > 0.025  # the stall and the snap are there
    assert frame_moves(shown_a).max() <= MAX_MOVE_M + 1e-9
    # every frame is the body itself: the markers 3-4-5-6 on the middle links keep their spacing
    rigid = np.linalg.norm(np.diff(shown_a[:, 2:6], axis=1), axis=2)
    np.testing.assert_allclose(rigid, np.broadcast_to(rigid[0], rigid.shape), atol=1e-9)
    np.testing.assert_allclose(shown_a[-1], world.markers(), atol=1e-12)  # caught up once the stream stops
    assert 0.0 < play.max_lag_s < 0.5


def test_a_world_behind_the_stream_steps_through_the_queued_servo_path() -> None:
    # free ground, the demo's gait at 4 s: one world keeps up with the 100 Hz readings, the other
    # gets them in bursts of 0.5 s (a busy machine) and steps through them at >= max_step_s
    drive = ShapeDrive(find_gait("head_contact_left_ellipse").evaluator(), 4.0, 1.0, 0.5)
    readings = [ServoReading(float(t), ticks_of(drive.angles(np.array([t]))[0]))
                for t in np.arange(-0.5, 4.0 + 1e-9, 0.01)]
    worlds = []
    for burst in (1, 50):
        world = World(ROBOT, load_arena("free", ROBOT), "coulomb")
        mock = MockWorld(ROBOT, world, MarkerPlayback(world.markers(), 0.03, MAX_MOVE_M))
        for k in range(0, len(readings), burst):
            kept = mock.catch_up(readings[k:k + burst])
            assert kept[-1] is readings[min(k + burst, len(readings)) - 1]  # the newest is always taken
            assert all(b.t - a.t >= mock.max_step_s - 1e-9 for a, b in zip(kept, kept[1:-1], strict=False))
            for reading in kept:
                mock.apply(reading)
        worlds.append(world)
    moved = float(np.linalg.norm(worlds[0].state.pose[:2]))
    assert moved > 0.01
    np.testing.assert_allclose(worlds[1].state.pose[:2], worlds[0].state.pose[:2], atol=0.03 * moved)
