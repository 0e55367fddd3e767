"""``main()`` for every node: init, spin, clean shutdown on Ctrl-C or an external shutdown."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def shutting_down(error: BaseException) -> bool:
    """True when ``error`` is rclpy tearing down under a running callback after Ctrl-C / SIGTERM (the
    signal handler shut the context down): e.g. "timer is canceled" or "cannot use Destroyable" from a
    callback that was already taken. Configuration errors (``ValueError`` and parameter exceptions)
    are never that."""
    if isinstance(error, (ValueError, InvalidParameterValueException, ParameterException)):
        return False
    return not rclpy.ok()


def run_node(
    node_factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    executor_cls: type = SingleThreadedExecutor,
) -> int:
    """Run one node until Ctrl-C (SIGINT) or shutdown; returns the process exit status.

    ``rclpy.init`` → build the node → spin → destroy the node → ``try_shutdown`` in ``finally``.
    A node that fails to start (an invalid parameter, say) exits with status 1 and its reason.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    status = 0
    try:
        node = node_factory()
        executor = executor_cls()
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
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


def stop_executor(executor: Any, nodes: Sequence[Node]) -> None:
    """Stop a (multi-threaded) executor of several nodes cleanly: no new callbacks, none running, then
    ``shutdown()`` and the nodes destroyed (newest first).

    rclpy 7.1's ``Executor.shutdown()`` does not wait for running callbacks (its wait is guarded by a flag
    it has just set) and destroys the executor's guard condition, which a finishing callback still
    triggers: they fail with "cannot use Destroyable". So the thread pool (private; absent in a
    single-threaded executor) is drained first.
    """
    for node in nodes:
        executor.remove_node(node)
    pool = getattr(executor, "_executor", None)
    if pool is not None:
        pool.shutdown(wait=True)
    executor.shutdown()
    for node in reversed(list(nodes)):
        node.destroy_node()
