"""A small process supervisor: start children, stop them cleanly, never leave an orphan.

Each child runs in its own process group (so a terminal's Ctrl-C reaches only the supervisor, which
then decides the order, and so a child's own children are stopped with it). Stopping is bounded:

1. SIGINT to every child's process group (rclpy nodes shut down cleanly on it),
2. after ``sigint_timeout_s`` SIGTERM to the groups still alive,
3. after ``sigterm_timeout_s`` SIGKILL.

With ``one_at_a_time`` the children go through these steps one after the other, the newest first, each
only once the one before it has ended. DDS participants that tear down together can deadlock: Fast DDS
2.14 (Jazzy) waits in ``DomainParticipant::set_listener(nullptr)`` for a discovery callback that is
itself blocked, while a peer's endpoints are being removed; 4 of 191 rounds of five rclpy processes
stopped together hung there, a node never exiting (neither on SIGINT nor SIGTERM).

A child counts as *clean* when its process exited with status 0 on the first signal and left no other
process in its group behind. On Linux every child also gets ``prctl(PR_SET_PDEATHSIG)`` in its
``preexec_fn``, so it is signalled when the supervising process dies without stopping it (``kill -9``).
The death signal is tied to the *thread* that started the child: start children from the main thread.

Only the standard library is used (no rclpy), so the supervisor is tested on plain Python children.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field
from typing import IO, Any

#: ``PR_SET_PDEATHSIG`` from ``<linux/prctl.h>``.
PR_SET_PDEATHSIG = 1

#: The signals a supervising process turns into a stop request.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Poll period of the bounded waits [s].
POLL_PERIOD_S = 0.02


def _load_libc() -> Any | None:
    """The C library (for ``prctl``) on Linux, else ``None``; loaded in the parent, used in the child."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


_LIBC = _load_libc()


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """``(state, pgrp)`` of process ``pid`` from ``/proc/<pid>/stat``, or ``None`` if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            text = stat.read().decode(errors="replace")
    except OSError:
        return None
    fields = text[text.rfind(")") + 2:].split()  # the command name may contain spaces and ')'
    return fields[0], int(fields[2])


def process_alive(pid: int) -> bool:
    """True while ``pid`` is a running (not zombie) process."""
    if os.path.isdir("/proc"):
        stat = _proc_stat(pid)
        return stat is not None and stat[0] not in ("Z", "X")
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def group_members(pgid: int) -> list[int]:
    """Live (not zombie) processes of process group ``pgid``, by a ``/proc`` scan on Linux.

    Without ``/proc`` it falls back to ``killpg(pgid, 0)`` and returns ``[pgid]`` while the group exists.
    """
    if not os.path.isdir("/proc"):
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return []
        except PermissionError:
            pass
        return [pgid]
    members = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = _proc_stat(int(entry))
            if stat is not None and stat[1] == pgid and stat[0] not in ("Z", "X"):
                members.append(int(entry))
    return members


@contextmanager
def forward_signals(
    on_signal: Callable[[str], None], signals: Sequence[signal.Signals] = STOP_SIGNALS
) -> Iterator[None]:
    """While inside, each of ``signals`` calls ``on_signal(name)`` (e.g. ``"SIGINT"``) instead of its
    default action (KeyboardInterrupt, termination); the previous handlers come back on exit.
    Main thread only (Python runs signal handlers there)."""
    previous = {}
    for sig in signals:
        previous[sig] = signal.signal(sig, lambda signum, _frame: on_signal(signal.Signals(signum).name))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _child_setup(parent_pid: int, death_signal: int | None) -> Callable[[], None]:
    """The ``preexec_fn``: own process group, the stop signals back to their defaults, and a death signal when
    the parent goes away.

    An ignored signal stays ignored across ``exec``: a supervisor started in the background of a script
    (``gaze-nav-bringup ... &``) has SIGINT ignored, and so would every child, which the stop's first step
    would then not reach (and a Python child would not even install its KeyboardInterrupt handler).
    """

    def setup() -> None:
        os.setpgid(0, 0)
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_DFL)
        if death_signal is not None:
            die_with_parent(parent_pid, death_signal)

    return setup


def die_with_parent(parent_pid: int, death_signal: int = signal.SIGTERM) -> None:
    """Have this process get ``death_signal`` when its parent, ``parent_pid``, dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``; elsewhere nothing): for a child's ``preexec_fn`` and for a worker pool's
    initializer, so that a parent killed without stopping its children (``kill -9``) leaves none behind.
    The signal is tied to the parent's *thread* that started this process."""
    if _LIBC is None:
        return
    _LIBC.prctl(PR_SET_PDEATHSIG, int(death_signal), 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os.kill(os.getpid(), death_signal)


@dataclass(frozen=True)
class ChildResult:
    """How one child ended.

    Attributes:
        name: the child's name.
        pid: its process id (= its process group id).
        returncode: its exit status (negative: killed by that signal), ``None`` if it could not be reaped.
        signals_sent: the signals sent to its group, in order (empty when it exited on its own).
        exited_early: it exited before the supervisor was asked to stop.
        leftover: processes of its group still alive after it exited (its children it did not stop).
    """

    name: str
    pid: int
    returncode: int | None
    signals_sent: tuple[str, ...]
    exited_early: bool
    leftover: int

    @property
    def clean(self) -> bool:
        """Exit status 0, at most the SIGINT was needed, and nothing left in its process group."""
        escalated = any(sig != "SIGINT" for sig in self.signals_sent)
        return self.returncode == 0 and not escalated and self.leftover == 0

    def describe(self) -> str:
        """One line for the user, e.g. ``"gaze_node (pid 123): exit 0 after SIGINT"``."""
        if self.returncode is None:
            how = "not reaped"
        elif self.returncode < 0:
            how = f"killed by {signal.Signals(-self.returncode).name}"
        else:
            how = f"exit {self.returncode}"
        after = f" after {', '.join(self.signals_sent)}" if self.signals_sent else ""
        early = " (exited before stop)" if self.exited_early else ""
        left = f", {self.leftover} process(es) left in its group were killed" if self.leftover else ""
        return f"{self.name} (pid {self.pid}): {how}{after}{early}{left}"


@dataclass
class _Child:
    name: str
    process: subprocess.Popen
    exited_early: bool = False
    signals_sent: list[str] = field(default_factory=list)
    leftover: int = 0
    reported: bool = False

    @property
    def pgid(self) -> int:
        return self.process.pid

    def finished(self) -> bool:
        """Reaped, and no other live process in its group (recording the leftovers seen)."""
        if self.process.poll() is None:
            return False
        others = [pid for pid in group_members(self.pgid) if pid != self.process.pid]
        self.leftover = max(self.leftover, len(others))
        return not others

    def signal_group(self, sig: signal.Signals) -> None:
        try:
            os.killpg(self.pgid, sig)
        except ProcessLookupError:  # the whole group is gone already
            return
        self.signals_sent.append(sig.name)


class Supervisor:
    """Starts child processes and stops them with a bounded SIGINT → SIGTERM → SIGKILL escalation.

    Args:
        sigint_timeout_s: wait after SIGINT before escalating [s].
        sigterm_timeout_s: wait after SIGTERM before SIGKILL [s].
        kill_timeout_s: wait after SIGKILL for the kernel to reap [s].
        death_signal: signal a child gets when this process dies without stopping it (Linux
            ``PR_SET_PDEATHSIG``); SIGTERM by default (rclpy shuts down cleanly on it); ``None`` disables.
        one_at_a_time: stop the children one after the other, newest first (module docstring), each
            with the whole escalation, instead of all at once.

    Use as a context manager (``with Supervisor() as sup:``) so :meth:`stop` runs on every exit path.
    """

    def __init__(
        self,
        sigint_timeout_s: float = 5.0,
        sigterm_timeout_s: float = 3.0,
        kill_timeout_s: float = 2.0,
        death_signal: signal.Signals | None = signal.SIGTERM,
        one_at_a_time: bool = False,
    ) -> None:
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self.kill_timeout_s = kill_timeout_s
        self.death_signal = death_signal
        self.one_at_a_time = one_at_a_time
        self.stop_requested = threading.Event()
        self.received_signal: str | None = None
        self._hurry = threading.Event()
        self._children: list[_Child] = []
        self._results: list[ChildResult] | None = None

    # -- starting -------------------------------------------------------------------------------
    def start(
        self,
        name: str,
        argv: Sequence[str],
        env: Mapping[str, str] | None = None,
        cwd: str | None = None,
        stdout: IO[Any] | int | None = None,
        stderr: IO[Any] | int | None = None,
    ) -> subprocess.Popen:
        """Start ``argv`` as child ``name`` in its own process group; returns its ``Popen``."""
        if self._results is not None:
            raise RuntimeError("this supervisor has been stopped; make a new one")
        if any(child.name == name for child in self._children):
            raise ValueError(f"a child named {name!r} was started already")
        process = subprocess.Popen(
            list(argv),
            env=dict(env) if env is not None else None,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=stdout,
            stderr=stderr,
            preexec_fn=_child_setup(os.getpid(), self.death_signal),  # runs in the child before exec
            close_fds=True,
        )
        self._children.append(_Child(name, process))
        return process

    @property
    def pids(self) -> dict[str, int]:
        """Child name → process id."""
        return {child.name: child.process.pid for child in self._children}

    def poll(self) -> list[tuple[str, int]]:
        """Children that exited since the last call (before any stop): ``[(name, returncode)]``."""
        exited = []
        for child in self._children:
            if not child.reported and child.process.poll() is not None:
                child.reported = True
                child.exited_early = self._results is None
                exited.append((child.name, int(child.process.returncode)))
        return exited

    def running(self) -> list[str]:
        """Names of the children still running."""
        return [child.name for child in self._children if child.process.poll() is None]

    # -- signals --------------------------------------------------------------------------------
    def request_stop(self, signame: str | None = None) -> None:
        """Ask the owner's loop to stop (from a signal handler or another thread); a second call while
        already stopping cuts the remaining waits short (the next escalation step comes at once)."""
        if self.stop_requested.is_set():
            self._hurry.set()
        self.received_signal = self.received_signal or signame
        self.stop_requested.set()

    def forward_signals(self, signals: Sequence[signal.Signals] = STOP_SIGNALS) -> AbstractContextManager[None]:
        """While inside, SIGINT/SIGTERM to this process call :meth:`request_stop` instead of raising."""
        return forward_signals(self.request_stop, signals)

    # -- stopping -------------------------------------------------------------------------------
    def stop(self) -> list[ChildResult]:
        """Stop every child (bounded escalation) and return how each ended. Idempotent."""
        if self._results is not None:
            return self._results
        for child in self._children:  # who had exited before the stop began
            if child.process.poll() is not None:
                child.exited_early = True
        phases = (
            (signal.SIGINT, self.sigint_timeout_s),
            (signal.SIGTERM, self.sigterm_timeout_s),
            (signal.SIGKILL, self.kill_timeout_s),
        )
        batches = [[child] for child in reversed(self._children)] if self.one_at_a_time else [self._children]
        for batch in batches:
            for sig, timeout_s in phases:
                targets = [child for child in batch if not child.finished()]
                if not targets:
                    break
                for child in targets:
                    child.signal_group(sig)
                self._wait(targets, timeout_s)
        results = []
        for child in self._children:
            try:
                returncode = child.process.wait(timeout=self.kill_timeout_s)
            except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL not delivered
                returncode = None
            results.append(ChildResult(child.name, child.process.pid, returncode, tuple(child.signals_sent),
                                       child.exited_early, child.leftover))
        self._results = results
        return results

    def _wait(self, children: Sequence[_Child], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._hurry.is_set():
            if all(child.finished() for child in children):
                return
            time.sleep(POLL_PERIOD_S)
        self._hurry.clear()  # one extra request cuts one wait short

    @property
    def results(self) -> list[ChildResult] | None:
        """The results of :meth:`stop`, ``None`` before it."""
        return self._results

    def all_clean(self) -> bool:
        """True when stopped and every child ended clean (see :attr:`ChildResult.clean`)."""
        return self._results is not None and all(result.clean for result in self._results)

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


__all__ = ["STOP_SIGNALS", "ChildResult", "Supervisor", "forward_signals", "group_members", "process_alive"]
