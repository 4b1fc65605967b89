"""Repeatable simulated trials: the mock world goes back to the arena's start pose on /mock_world/reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_sim.mock_world import MarkerPlayback, MockWorld, ServoReading
from oal_sim.world import ShapeDrive, World

DEG_PER_TICK = 300.0 / 1023.0  # AX-12A e-manual


def _ticks(robot, r):
    out = {j.servo_id: 512 for j in robot.joints}
    for j, angle in zip(robot.yaw_joints, r, strict=True):
        out[j.servo_id] = int(round(512 + j.offset_ticks + j.direction * math.degrees(angle) / DEG_PER_TICK))
    return out


class Serpenoid:
    def joint_angles(self, phase):
        k = np.arange(6)
        return 0.7 * np.sin(2 * math.pi * np.asarray(phase, dtype=float)[..., None] - 1.0 * k)


def _run(mock: MockWorld, robot, t0: float, seconds: float) -> None:
    """A gait for ``seconds``, then the servos straight again (the gait generator back at idle)."""
    drive = ShapeDrive(Serpenoid(), period_s=1.5)
    for t in np.arange(0.0, seconds, 0.02):
        mock.apply(ServoReading(t0 + float(t), _ticks(robot, drive.angles(np.array([t]))[0])))
    mock.apply(ServoReading(t0 + seconds + 0.5, _ticks(robot, np.zeros(6))))


def test_reset_puts_the_body_back_at_the_start_pose_and_shape():
    robot = load_robot()
    arena = load_arena("single_post", robot=robot)
    world = World(robot, arena, "coulomb")
    markers = MarkerPlayback(world.markers(), 0.03, 0.01)
    mock = MockWorld(robot, world, markers)
    start_markers = world.markers().copy()
    _run(mock, robot, 0.0, 2.0)
    assert np.linalg.norm(world.state.pose[:2] - arena.start_pose[:2]) > 0.002  # it went somewhere
    pose = mock.reset_to_start()
    np.testing.assert_allclose(pose, arena.start_pose, atol=1e-12)
    np.testing.assert_allclose(world.state.pose, arena.start_pose, atol=1e-12)
    np.testing.assert_allclose(world.markers(), start_markers, atol=1e-12)
    # the markers travel back at the playback's bound (1 cm a frame: carried, no jump for the bridge)
    before, _ = markers.markers(0, 0.0)
    assert not markers.reached(mock.reset_mark)
    frames = 1
    while not markers.reached(mock.reset_mark):
        shown, _ = markers.markers(frames, 0.0)
        assert np.max(np.linalg.norm(shown[:, :2] - before[:, :2], axis=1)) <= 0.01 + 1e-12
        before, frames = shown, frames + 1
    np.testing.assert_allclose(before[:, :2], start_markers, atol=1e-12)
    assert frames > 1
    # the next reading takes the servos' shape as at launch; a second run repeats the first one
    first = world.state.pose.copy()
    _run(mock, robot, 10.0, 2.0)
    end_2 = world.state.pose.copy()
    mock.reset_to_start()
    _run(mock, robot, 20.0, 2.0)
    np.testing.assert_allclose(world.state.pose, end_2, atol=1e-9)
    assert mock.resets == 2 and np.allclose(first, arena.start_pose)


@pytest.mark.ros
def test_reset_service_answers_over_ros():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from oal_sim.reset_service import SERVICE, ResetService

    calls = []
    service = ResetService(lambda: calls.append(1) or "back at the start").start()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("reset_client", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        client = node.create_client(Trigger, SERVICE)
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        ex.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.result().success and future.result().message == "back at the start"
        assert calls == [1]
        node.destroy_node()
        ex.shutdown()
    finally:
        rclpy.utilities.try_shutdown(context=ctx)
        service.close()


def test_readings_sent_before_the_reset_are_not_applied():
    """The world can lag the servo stream by seconds: what the servos did before the reset (the last
    trial's ramp-out) must not move the body that was just put back at the start."""
    import threading
    import time

    robot = load_robot()
    arena = load_arena("free", robot=robot)
    world = World(robot, arena, "coulomb")
    mock = MockWorld(robot, world, MarkerPlayback(world.markers(), 0.03, 0.01))
    _run(mock, robot, 0.0, 1.0)
    mock.reset_to_start()
    now = time.time()
    bent = _ticks(robot, np.full(6, 0.6))
    stop = threading.Event()

    class Queued:
        def __init__(self):
            self.batches = [[ServoReading(now - 1.0, bent), ServoReading(now - 0.5, bent)],
                            [ServoReading(now + 0.1, _ticks(robot, np.zeros(6))),
                             ServoReading(now + 0.2, _ticks(robot, np.zeros(6)))]]

        def receive_all(self, timeout_s):
            if not self.batches:
                stop.set()
                return []
            return self.batches.pop(0)

    mock.run(Queued(), stop)
    np.testing.assert_allclose(world.state.pose, arena.start_pose, atol=1e-9)
    np.testing.assert_allclose(world.state.r, 0.0, atol=1e-3)


def test_a_reset_asked_from_another_thread_is_done_by_the_stepping_loop():
    """The service thread asks; the loop that steps the world does it between two readings, however
    busy it is (a lock shared with the loop would starve the service)."""
    import threading
    import time

    robot = load_robot()
    arena = load_arena("free", robot=robot)
    world = World(robot, arena, "coulomb")
    mock = MockWorld(robot, world, MarkerPlayback(world.markers(), 0.03, 0.01))
    stop = threading.Event()
    drive = ShapeDrive(Serpenoid(), period_s=1.5)

    class Streaming:  # a servo stream that never pauses
        t = time.time()

        def receive_all(self, timeout_s):
            self.t += 0.02
            return [ServoReading(self.t, _ticks(robot, drive.angles(np.array([self.t % 3.0]))[0]))]

    loop = threading.Thread(target=mock.run, args=(Streaming(), stop))
    loop.start()
    try:
        time.sleep(1.0)
        pose = mock.request_reset(timeout_s=5.0)
    finally:
        stop.set()
        loop.join(timeout=10)
    np.testing.assert_allclose(pose, arena.start_pose, atol=1e-12)
    assert mock.resets == 1
