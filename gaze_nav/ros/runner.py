"""``main()`` for every node: init, spin, clean shutdown on Ctrl-C, SIGTERM or an external shutdown."""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from gaze_nav.ros.executors import make_executor
from gaze_nav.tools.supervisor import forward_signals


def shutting_down(error: BaseException, grace_s: float = 0.5) -> bool:
    """True when ``error`` is rclpy tearing down under a running callback after Ctrl-C / SIGTERM (the
    signal handler shuts the context down): e.g. "timer is canceled" or "cannot use Destroyable" from a
    callback that was already taken, or a message take that the signal interrupted ("Unable to convert
    call argument"), which can raise a moment before the handler has shut the context down: so the
    context gets ``grace_s`` [s] to be seen shut down. Configuration errors (``ValueError`` and parameter
    exceptions) are never that."""
    if isinstance(error, (ValueError, InvalidParameterValueException, ParameterException)):
        return False
    deadline = time.monotonic() + grace_s
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not rclpy.ok()


#: A node still shutting down this long after its spin ended prints every thread's traceback to stderr.
SHUTDOWN_REPORT_S = 3.0

#: The spin loop's longest wait [s]: how soon a stop signal ends it when no callback is due.
SPIN_PERIOD_S = 0.1


def run_node(
    node_factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    make: Callable[[], Any] = make_executor,
) -> int:
    """Run one node until SIGINT (Ctrl-C), SIGTERM or an external shutdown; returns the exit status.

    ``rclpy.init`` → build the node → spin (the executor ``make()`` returns: by default
    :func:`gaze_nav.ros.executors.make_executor`) → destroy the node → shutdown, all in this (the main)
    thread.
    The stop signals are this process's own: their handler only asks the spin loop to stop, so the
    callback running when a signal arrives completes, and the node is torn down after the last callback,
    never beside it. (rclpy's own handlers shut the context down from rclpy's signal thread while this
    thread may already be destroying the node, and raise KeyboardInterrupt inside whatever callback runs;
    the handler of SIGTERM does nothing once the context is down.) A SIGTERM after the first stop signal
    ends the process at once; a repeated SIGINT does not.

    A node that fails to start (an invalid parameter, say) exits with status 1 and its reason. A fatal
    signal (SIGSEGV, SIGABRT, ...) prints the Python traceback of every thread to stderr, and so does a
    teardown still running :data:`SHUTDOWN_REPORT_S` after the spin ended (then the process goes on).
    """
    faulthandler.enable()
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[str] = []

    def on_signal(name: str) -> None:
        stop.append(name)
        # a SIGTERM after this is not asked nicely; a repeated SIGINT (a terminal's Ctrl-C and then
        # ros2 launch's own SIGINT to each process) lets the teardown go on
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

    with forward_signals(on_signal):
        return _spin_and_tear_down(node_factory, make, stop)


def _spin_and_tear_down(node_factory: Callable[[], Node], make: Callable[[], Any], stop: list[str]) -> int:
    node = None
    status = 0
    try:
        node = node_factory()
        executor = make()
        executor.add_node(node)
        try:
            while not stop and rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        finally:
            faulthandler.dump_traceback_later(SHUTDOWN_REPORT_S)
            executor.shutdown()
    except ExternalShutdownException:  # the context shut down between the loop's check and its wait
        pass
    except (ValueError, InvalidParameterValueException, ParameterException) as error:
        # configuration errors: say why and exit non-zero
        print(f"error: {error}", file=sys.stderr)
        status = 1
    except Exception as error:  # re-raised unless it is a shutdown race
        if not shutting_down(error):
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


class IsolatedExecutors:
    """Several nodes in one process, each in its own executor (:func:`gaze_nav.ros.executors.make_executor`)
    spun by its own thread (the pattern of ROS 2's ``component_container_isolated``).

    One wait-set executor for all nodes rebuilds the wait set of *every* entity of every node on each
    wake-up, in Python, so at a 30 Hz camera the executor's own overhead holds the interpreter more than
    the nodes' callbacks do; with one executor per node a message wakes only the executor of the node it is
    for (and the events executor has no wait set to rebuild). A single-threaded executor per node also never
    runs into rclpy's race on a timer cancelled while another thread has it ready (ros2/rclpy#1485).
    Callbacks of one node still run one at a time.

    :meth:`spin_once` is for the caller's own loop (status, deadlines): it waits ``timeout_sec`` and raises,
    in the caller's thread, the first exception a node callback raised in its thread (its traceback kept).
    """

    def __init__(self, nodes: Sequence[Node], context: Any = None) -> None:
        self.nodes = list(nodes)
        self._executors = []
        for node in self.nodes:
            executor = make_executor(context)
            executor.add_node(node)
            self._executors.append(executor)
        self._stop = threading.Event()
        self._errors: list[BaseException] = []
        self._threads = [threading.Thread(target=self._spin, args=(executor,), name=f"spin-{node.get_name()}",
                                          daemon=True)
                         for node, executor in zip(self.nodes, self._executors, strict=True)]
        for thread in self._threads:
            thread.start()

    def _spin(self, executor: Any) -> None:
        while not self._stop.is_set():
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception as error:  # reported to the caller's loop, which decides what stops
                self._errors.append(error)
                self._stop.set()

    def spin_once(self, timeout_sec: float = 0.1) -> None:
        """Wait up to ``timeout_sec``; raise the first exception of a node callback, if any."""
        if not self._errors:
            self._stop.wait(timeout_sec)
        if self._errors:
            raise self._errors[0]

    def stop(self) -> None:
        """Stop every spinning thread (no callback runs after this returns), then destroy the nodes
        (newest first) and the executors."""
        self._stop.set()
        for thread in self._threads:
            thread.join()
        for node, executor in zip(self.nodes, self._executors, strict=True):
            executor.remove_node(node)
            executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()
