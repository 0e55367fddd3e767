"""MessageFilter: messages released when their transforms arrive, in stamp order, with a wait limit and a
bounded queue; every drop counted with its reason. A fake wall clock makes the timeouts exact; one test
runs the filter's persistent timer in a node."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rclpy.node import Node

from gaze_nav.geometry import planar_transform
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.message_filter import MessageFilter, PoseHistory

MS = 1_000_000
T0 = 5_000 * MS


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class Recorder:
    """A filter on ``odom -> gaze_grid`` with its releases and drops recorded."""

    def __init__(self, wait_s: float = 0.2, max_pending: int = 3, health: Any = None) -> None:
        self.history = PoseHistory(tolerance_s=0.05)
        self.clock = FakeClock()
        self.released: list[tuple[int, bool]] = []
        self.drops: list[tuple[int, str, str]] = []
        self.filter: MessageFilter[int] = MessageFilter(
            self.history, lambda stamp: [("odom", "gaze_grid")], lambda stamp: stamp,
            lambda stamp, waited: self.released.append((stamp, waited)),
            on_drop=lambda stamp, reason, text: self.drops.append((stamp, reason, text)),
            wait_s=wait_s, max_pending=max_pending, health=health, name="maps", clock=self.clock)

    def transform(self, stamp_ns: int, x_m: float = 0.0) -> None:
        self.history.add("odom", "gaze_grid", stamp_ns, planar_transform(x_m, 0.0, 0.0))


def test_a_message_with_its_transforms_is_released_at_once() -> None:
    rec = Recorder()
    rec.transform(T0)
    rec.transform(T0 + 100 * MS)
    assert rec.filter.add(T0 + 50 * MS) == "released"  # interpolated
    assert rec.released == [(T0 + 50 * MS, False)] and rec.filter.pending == []


def test_waiting_messages_are_released_when_the_transforms_arrive_in_stamp_order() -> None:
    rec = Recorder()
    rec.transform(T0)
    assert rec.filter.add(T0 + 120 * MS) == "waiting"
    assert rec.filter.add(T0 + 80 * MS) == "waiting"  # older, arrived later
    assert rec.filter.add(T0 + 160 * MS) == "waiting"
    assert rec.filter.pending == [T0 + 80 * MS, T0 + 120 * MS, T0 + 160 * MS]
    rec.transform(T0 + 130 * MS)  # covers the first two
    assert rec.released == [(T0 + 80 * MS, True), (T0 + 120 * MS, True)]
    assert rec.filter.pending == [T0 + 160 * MS]
    # a ready message behind a waiting one queues behind it (stamp order)
    assert rec.filter.add(T0 + 170 * MS) == "waiting"
    rec.transform(T0 + 200 * MS)
    assert [s for s, _ in rec.released] == [T0 + 80 * MS, T0 + 120 * MS, T0 + 160 * MS, T0 + 170 * MS]
    assert rec.filter.waited == 4 and rec.drops == []


def test_a_timed_out_message_takes_the_nearest_pose_within_the_tolerance_or_is_dropped() -> None:
    rec = Recorder(wait_s=0.2)
    rec.transform(T0)
    rec.filter.add(T0 + 30 * MS)  # 30 ms ahead: within the 50 ms tolerance after the wait
    rec.filter.add(T0 + 150 * MS)  # 150 ms ahead: beyond it
    rec.clock.now_s += 0.19
    rec.filter.poll()
    assert rec.released == [] and len(rec.filter.pending) == 2
    rec.clock.now_s += 0.02
    rec.filter.poll()
    assert rec.released == [(T0 + 30 * MS, True)]
    assert [(s, reason) for s, reason, _ in rec.drops] == [(T0 + 150 * MS, "timeout")]
    assert "waited 0.20 s" in rec.drops[0][2] and rec.filter.pending == []


def test_a_full_queue_pushes_the_oldest_out() -> None:
    rec = Recorder(max_pending=2)
    rec.transform(T0)
    for k in (1, 2, 3):
        rec.filter.add(T0 + 100 * MS + k * 20 * MS)
    assert [(s, reason) for s, reason, _ in rec.drops] == [(T0 + 120 * MS, "overflow")]
    assert rec.filter.pending == [T0 + 140 * MS, T0 + 160 * MS]
    rec.transform(T0 + 200 * MS)
    assert [s for s, _ in rec.released] == [T0 + 140 * MS, T0 + 160 * MS]


def test_messages_not_worth_waiting_for_are_dropped_at_once() -> None:
    rec = Recorder(wait_s=0.2)
    assert rec.filter.add(T0) == "dropped"  # no transform at all: an unknown frame
    rec.transform(T0)
    assert rec.filter.add(T0 + 5_000 * MS) == "dropped"  # 5 s ahead: further than the wait
    assert rec.filter.add(T0 + 40 * MS) == "waiting"
    assert [reason for _, reason, _ in rec.drops] == ["no_transform", "no_transform"]
    never = Recorder(wait_s=0.0)  # 0: never wait; what the tolerance allows is released
    never.transform(T0)
    assert never.filter.add(T0 + 40 * MS) == "released" and never.filter.add(T0 + 60 * MS) == "dropped"


def test_drops_and_waits_are_counted_with_their_reasons(ros: Any) -> None:
    node = ros.node(Node, name="filter_health")
    health = Health(node, "filter", period_s=0.0)
    rec = Recorder(max_pending=1, health=health)
    rec.filter.add(T0)  # unknown frame
    rec.transform(T0)
    rec.filter.add(T0 + 100 * MS)
    rec.filter.add(T0 + 120 * MS)  # pushes the first out
    assert health.snapshot()["maps_pending"] == 1
    rec.clock.now_s += 1.0
    rec.filter.poll()
    rec.transform(T0 + 300 * MS)
    rec.filter.add(T0 + 340 * MS)
    rec.transform(T0 + 400 * MS)
    snapshot = health.snapshot()
    assert (snapshot["maps_dropped.no_transform"], snapshot["maps_dropped.overflow"],
            snapshot["maps_dropped.timeout"]) == (1, 1, 1)
    assert snapshot["maps_waited"] == 1 and snapshot["maps_pending"] == 0
    assert rec.filter.dropped == {"no_transform": 1, "timeout": 1, "overflow": 1}


def test_the_persistent_timer_enforces_the_wait_without_new_transforms(ros: Any) -> None:
    node = ros.node(Node, name="filter_timer")
    history = PoseHistory()
    drops: list[str] = []
    mf: MessageFilter[int] = MessageFilter(history, lambda s: [("odom", "gaze_grid")], lambda s: s,
                                           lambda s, w: None, on_drop=lambda s, r, t: drops.append(r),
                                           wait_s=0.1)
    timer = mf.attach_timer(node)
    history.add("odom", "gaze_grid", T0, np.eye(4))
    assert mf.add(T0 + 80 * MS) == "waiting"
    assert ros.spin_until(lambda: drops == ["timeout"], timeout_s=3.0)
    assert not timer.is_canceled()  # one timer for the node's life, never cancelled or reset


def test_invalid_settings_are_refused() -> None:
    with pytest.raises(ValueError):
        MessageFilter(PoseHistory(), lambda m: [], lambda m: 0, lambda m, w: None, wait_s=-1.0)
    with pytest.raises(ValueError):
        MessageFilter(PoseHistory(), lambda m: [], lambda m: 0, lambda m, w: None, max_pending=0)


def test_a_consumer_of_once_per_iteration_transforms_waits_for_any_lead_and_for_unknown_frames() -> None:
    history = PoseHistory()
    clock = FakeClock()
    released: list[int] = []
    drops: list[str] = []
    mf: MessageFilter[int] = MessageFilter(history, lambda s: [("odom", "gaze_grid")], lambda s: s,
                                           lambda s, w: released.append(s), on_drop=lambda s, r, t: drops.append(r),
                                           wait_s=1.0, clock=clock, max_lead_s=None, wait_for_unknown=True)
    assert mf.add(T0) == "waiting"  # the first map before the first grid pose
    history.add("odom", "gaze_grid", T0, np.eye(4))
    assert released == [T0]
    assert mf.add(T0 + 1_033 * MS) == "waiting"  # a whole iteration (and a frame) ahead of the last pose
    history.add("odom", "gaze_grid", T0 + 1_033 * MS, np.eye(4))
    assert released == [T0, T0 + 1_033 * MS] and drops == []


def test_a_ready_message_whose_stamp_left_the_history_is_dropped() -> None:
    rec = Recorder()
    rec.transform(T0)
    rec.transform(T0 + 20_000 * MS)  # the window (10 s) moved on: T0 is gone
    assert rec.filter.add(T0 + 1_000 * MS) == "dropped"
    assert [reason for _, reason, _ in rec.drops] == ["no_transform"] and rec.released == []
