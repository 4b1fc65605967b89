"""The mock world's `/mock_world/reset` service (std_srvs/Trigger): put the body back at the start.

The mock world is not a ROS node (it speaks UDP to the mock bus and NatNet to the bridge); this
is its one ROS interface, served from a thread of its own with its own rclpy context, so that the
trial runner can place the simulated robot at the arena's start pose before every trial, as an
experimenter places the real one (docs/recording.md, "Start pose"). Signals stay the mock world's.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import rclpy
import rclpy.utilities
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from oal_tracking.trials.runner import WORLD_RESET_SERVICE

NODE_NAME = "mock_world"
SERVICE = WORLD_RESET_SERVICE


class ResetService:
    """Serves ``/mock_world/reset``: ``reset()`` runs in the service thread; its text is the answer."""

    service = SERVICE

    def __init__(self, reset: Callable[[], str]) -> None:
        self._reset = reset
        self.context = Context()
        rclpy.init(context=self.context, args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(NODE_NAME, context=self.context)
        self.node.create_service(Trigger, SERVICE, self._on_reset)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="mock-world-reset", daemon=True)
        self.calls = 0

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            response.message = self._reset()
            response.success = True
            self.calls += 1
        except Exception as exc:  # noqa: BLE001 - the caller gets the reason, the world goes on
            response.success, response.message = False, f"reset failed: {type(exc).__name__}: {exc}"
        return response

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self._executor.spin_once(timeout_sec=0.1)

    def start(self) -> ResetService:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.utilities.try_shutdown(context=self.context)
