"""``run_node``, the ``main()`` of every node process: how it stops on a signal, in a real process."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: A node whose timer callback takes 0.4 s and says when it starts and ends; ``destroy_node`` says so too,
#: and sleeps ``{teardown_s}`` first (a teardown that hangs).
NODE = """
    import sys, time
    from rclpy.node import Node
    from gaze_nav.ros.runner import run_node

    class Slow(Node):
        def __init__(self):
            super().__init__("slow")
            self.create_timer(0.05, self.tick)

        def tick(self):
            print("start", flush=True)
            time.sleep(0.4)
            print("end", flush=True)

        def destroy_node(self):
            print("destroying", flush=True)
            time.sleep({teardown_s})
            super().destroy_node()

    sys.exit(run_node(Slow))
"""


@contextlib.contextmanager
def _node(teardown_s: float = 0.0) -> Iterator[subprocess.Popen]:
    """The node of :data:`NODE` in its own process; killed on the way out if still running."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    process = subprocess.Popen([sys.executable, "-c", textwrap.dedent(NODE.format(teardown_s=teardown_s))],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()


def _wait_for(process: subprocess.Popen, line: str) -> list[str]:
    seen = []
    for got in process.stdout:
        seen.append(got.strip())
        if got.strip() == line:
            return seen
    raise AssertionError(f"{line!r} never printed: {seen}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_signal_lets_the_running_callback_end_then_tears_down_and_exits_0(sig):
    with _node() as process:
        _wait_for(process, "start")
        process.send_signal(sig)  # in the middle of the callback's 0.4 s
        out, err = process.communicate(timeout=20)
    lines = ["start", *out.split()]
    assert process.returncode == 0, err
    assert lines[:3] == ["start", "end", "destroying"], lines  # the callback ended, no other one began
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


def test_a_sigterm_ends_a_hung_teardown_whose_threads_were_reported():
    with _node(teardown_s=60.0) as process:
        _wait_for(process, "start")
        process.send_signal(signal.SIGINT)
        _wait_for(process, "destroying")
        # the teardown hangs: after SHUTDOWN_REPORT_S every thread's traceback goes to stderr
        process.stdout.close()
        report = ""
        while "destroy_node" not in report:
            chunk = process.stderr.readline()
            assert chunk, report
            report += chunk
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=10)
    assert process.returncode == -signal.SIGTERM


def test_a_repeated_sigint_lets_the_teardown_finish():
    """A terminal's Ctrl-C and then ``ros2 launch``'s own SIGINT: the node still tears down and exits 0."""
    with _node(teardown_s=1.0) as process:
        _wait_for(process, "start")
        process.send_signal(signal.SIGINT)
        _wait_for(process, "destroying")
        process.send_signal(signal.SIGINT)  # during the teardown's 1 s
        _, err = process.communicate(timeout=20)
    assert process.returncode == 0, err
