"""Bench figure ``executor_overhead``: the CPU a node process spends taking the robot's transform stream.

At a 30 Hz camera the bridge publishes three transforms per frame (odom → base, base → each camera), 90
messages a second, and every node that needs a pose takes all of them. A ``gaze_node`` process (it takes
both transform topics) receives that stream from the bench, standing (no map, no path: its own callbacks
are only the transform listener's); its CPU time over a window (``getrusage``) is measured with the
executor gaze_nav spins nodes on (:func:`gaze_nav.ros.executors.make_executor`, ``events``) and, as the
baseline, with rclpy's ``SingleThreadedExecutor`` (``wait_set``), rounds alternating so that both see the
same machine.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

#: The robot's transforms per camera frame and the camera rate [Hz].
TRANSFORMS_PER_FRAME = (("odom", "base_footprint"), ("base_footprint", "camera_left_optical_frame"),
                        ("base_footprint", "camera_right_optical_frame"))
RATE_HZ = 30.0
#: Seconds each child warms up before and measures during.
WARM_S, WINDOW_S = 2.0, 5.0
#: Rounds per executor kind (alternating).
ROUNDS = 3
_SERVE = "import sys; from gaze_nav.tools.bench_executor import serve as s; sys.exit(s(sys.argv[1:]))"


def serve(argv: Sequence[str]) -> int:
    """Child process: ``KIND WARM_S WINDOW_S --ros-args ...``; spins a gaze_node on a ``KIND`` executor and
    prints ``{"cpu_s": ..., "window_s": ...}`` (its process CPU time over the window after the warm-up)."""
    import rclpy

    from gaze_nav.nodes.gaze_node import GazeNode
    from gaze_nav.ros.executors import make_executor

    kind, warm_s, window_s = argv[0], float(argv[1]), float(argv[2])
    rclpy.init(args=["gaze_node", *argv[3:]])
    node = GazeNode()
    executor = make_executor(kind=kind)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + warm_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        before, started = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        while time.monotonic() < started + window_s:
            executor.spin_once(timeout_sec=0.05)
        after, window = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - started
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    print(json.dumps({"cpu_s": cpu, "window_s": window}), flush=True)
    return 0


def _publish_while(child: subprocess.Popen, publish: Callable[[], None]) -> None:
    """Call ``publish`` (one frame's transforms) at :data:`RATE_HZ` until ``child`` exits."""
    period, t_next = 1.0 / RATE_HZ, time.monotonic()
    while child.poll() is None:
        publish()
        t_next += period
        time.sleep(max(0.0, t_next - time.monotonic()))


def measure(params_file: Path, env: dict[str, str], rounds: int = ROUNDS) -> dict[str, list[float]]:
    """CPU milliseconds per second of wall time of a gaze_node process per executor kind, one value per
    round: ``{"events": [...], "wait_set": [...]}``."""
    import rclpy
    from geometry_msgs.msg import TransformStamped
    from rclpy.context import Context
    from rclpy.node import Node

    from gaze_nav.conversions.time import ns_to_stamp
    from gaze_nav.ros.qos import TRANSFORM_QOS

    context = Context()
    rclpy.init(context=context)
    node = Node("gaze_nav_bench_transforms", context=context)
    out: dict[str, list[float]] = {"events": [], "wait_set": []}
    try:
        publisher = node.create_publisher(TransformStamped, "/kobian_bridge/transforms", TRANSFORM_QOS)
        messages = []
        for parent, child in TRANSFORMS_PER_FRAME:
            msg = TransformStamped()
            msg.header.frame_id, msg.child_frame_id = parent, child
            msg.transform.rotation.w = 1.0
            messages.append(msg)

        def publish() -> None:
            stamp = ns_to_stamp(time.time_ns())
            for msg in messages:
                msg.header.stamp = stamp
                publisher.publish(msg)

        for _ in range(rounds):
            for kind in ("events", "wait_set"):
                command = [sys.executable, "-c", _SERVE, kind, str(WARM_S), str(WINDOW_S),
                           "--ros-args", "--params-file", str(params_file)]
                child = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                         text=True)
                try:
                    _publish_while(child, publish)
                    stdout, _ = child.communicate(timeout=30.0)
                finally:
                    if child.poll() is None:
                        child.kill()
                        child.wait()
                lines = [line for line in stdout.splitlines() if line.startswith("{")]
                if child.returncode != 0 or not lines:
                    raise RuntimeError(f"the {kind} gaze_node exited with {child.returncode}")
                result = json.loads(lines[-1])
                out[kind].append(1e3 * result["cpu_s"] / result["window_s"])
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    return out


__all__ = ["RATE_HZ", "TRANSFORMS_PER_FRAME", "WINDOW_S", "measure", "serve"]
