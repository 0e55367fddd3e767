"""Test harness: launch_testing-style node tests with in-process executors.

Each test that asks for the ``ros`` fixture gets its own rclpy ``Context`` (in this run's domain,
``ROS_DOMAIN_ID``, with discovery kept on localhost), nodes created in it with ``context=`` and
``parameter_overrides=``, one executor, and helpers to publish, collect and spin until a condition
holds. Tear-down destroys nodes → executor → ``shutdown(context)``, so nothing is left behind.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "77")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--full-fuzz", action="store_true", default=False,
                     help="run the full fuzzing campaign (>= 1000 messages per topic)")
    parser.addoption("--long-run", action="store_true", default=False,
                     help="run the long-run (10 minute) memory and queue test")


class RosTestEnv:
    """One test's ROS world: a context, its nodes and an executor."""

    def __init__(self, domain_id: int, executor_kind: str | None = None) -> None:
        import rclpy
        from rclpy.context import Context

        from gaze_nav.ros.executors import make_executor

        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        # the executor the nodes run on in a process (gaze_nav.ros.executors), unless the test asks for one
        self.executor = make_executor(self.context, executor_kind)
        self.nodes: list[Any] = []
        self._helper = None

    def node(self, node_cls: Callable[..., Any], name: str | None = None,
             parameter_overrides: dict[str, Any] | None = None, **kwargs: Any) -> Any:
        """Create a node of ``node_cls`` in this context and add it to the executor."""
        from rclpy.parameter import Parameter

        if parameter_overrides:
            kwargs["parameter_overrides"] = [Parameter(k, value=v) for k, v in parameter_overrides.items()]
        if name is not None:
            kwargs["node_name"] = name
        node = node_cls(context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def helper_node(self) -> Any:
        """A plain node for the test's own publishers and subscriptions."""
        if self._helper is None:
            from rclpy.node import Node

            self._helper = self.node(Node, name="test_helper")
        return self._helper

    def collect(self, topic: str, msg_type: Any, qos: Any = 10) -> list[Any]:
        """Subscribe ``topic``; returns the list the received messages are appended to."""
        received: list[Any] = []
        self.helper_node().create_subscription(msg_type, topic, received.append, qos)
        return received

    def publisher(self, topic: str, msg_type: Any, qos: Any = 10) -> Any:
        """A publisher on ``topic`` from the helper node."""
        return self.helper_node().create_publisher(msg_type, topic, qos)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
        """Process callbacks until ``predicate()`` holds or ``timeout_s`` passes; returns whether it held."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return bool(predicate())

    def close(self) -> None:
        """Destroy nodes → collect what the test left → executor → shutdown(context).

        The collection releases, while the context is still alive, the handles of objects the test
        dropped without destroying (a node whose construction failed half-way, a helper's subscription):
        left to a later garbage collection they are destroyed at a random point of another test, or
        after this context is gone, where Fast DDS can deadlock (ros2/rclpy#456).
        """
        import gc

        import rclpy

        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        gc.collect()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
        self.context.destroy()


@pytest.fixture
def ros():
    """A fresh ROS test environment (own Context) for one test."""
    env = RosTestEnv(int(os.environ["ROS_DOMAIN_ID"]))
    try:
        yield env
    finally:
        env.close()


@pytest.fixture
def ros_wait_set():
    """As ``ros``, spun by rclpy's ``SingleThreadedExecutor`` (the other executor kind a node can run on)."""
    env = RosTestEnv(int(os.environ["ROS_DOMAIN_ID"]), executor_kind="wait_set")
    try:
        yield env
    finally:
        env.close()
