"""The node helpers: declared parameters with ranges, diagnostics, the transform listener, the harness."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.parameter import Parameter

from gaze_nav.conversions.time import ns_to_stamp
from gaze_nav.conversions.transforms import matrix_to_transform
from gaze_nav.geometry import planar_transform
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, declare_parameters
from gaze_nav.ros.qos import TRANSFORM_QOS
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import TransformHistory

SPECS = [
    ParamSpec("block_size", 15, "Block size [px].", minimum=5, maximum=51,
              validate=lambda v: None if v % 2 else "block_size must be odd"),
    ParamSpec("ratio", 0.5, "A ratio.", minimum=0.0, maximum=1.0),
    ParamSpec("algorithm", "bm", "Matcher.", choices=("bm", "sgbm")),
    ParamSpec("size_cells", [61, 61, 5], "Grid size.", minimum=1, maximum=1000, read_only=True),
]


class ParamNode(Node):
    def __init__(self, **kwargs):
        super().__init__("param_node", **kwargs)
        self.params = declare_parameters(self, SPECS)
        self.changes = []
        self.params.on_change(self.changes.append)


def test_parameters_declared_with_description_and_range(ros):
    node = ros.node(ParamNode)
    descriptor = node.describe_parameter("block_size")
    assert "Block size" in descriptor.description
    assert descriptor.integer_range[0].from_value == 5 and descriptor.integer_range[0].to_value == 51
    assert node.describe_parameter("ratio").floating_point_range[0].to_value == 1.0
    assert node.describe_parameter("size_cells").read_only
    assert node.params["size_cells"] == [61, 61, 5]


def test_invalid_runtime_values_are_rejected_with_a_reason(ros):
    node = ros.node(ParamNode)
    cases = [
        (Parameter("block_size", value=16), "odd"),
        (Parameter("block_size", value=3), "range"),
        (Parameter("ratio", value=1.5), "range"),
        (Parameter("algorithm", value="magic"), "one of"),
        (Parameter("ratio", value="high"), "type"),
        (Parameter("size_cells", value=[1, 2, 3]), "read-only"),
    ]
    for parameter, reason in cases:
        result = node.set_parameters([parameter])[0]
        assert not result.successful, parameter.name
        assert reason in result.reason, result.reason
    assert dict(node.params) == {"block_size": 15, "ratio": 0.5, "algorithm": "bm", "size_cells": [61, 61, 5]}
    assert node.changes == []
    assert node.set_parameters([Parameter("block_size", value=21)])[0].successful
    assert node.params["block_size"] == 21 and node.changes == [{"block_size": 21}]


def test_invalid_initial_value_fails_at_start(ros):
    with pytest.raises(ValueError, match="block_size must be odd"):
        ros.node(ParamNode, parameter_overrides={"block_size": 14})


def test_health_counts_rejections_and_publishes(ros):
    node = ros.node(Node, name="health_node")
    health = Health(node, "stage", period_s=0.05)
    statuses = ros.collect("/diagnostics", DiagnosticArray)
    health.count("processed", 3)
    health.timing("update", 0.004)
    health.reject("nan", "cloud has NaN")
    health.reject("nan", "cloud has NaN")
    assert health.snapshot()["rejected"] == 2 and health.snapshot()["rejected.nan"] == 2
    assert ros.spin_until(lambda: any(s.status[0].level == DiagnosticStatus.WARN for s in statuses))
    warn = next(s.status[0] for s in statuses if s.status[0].level == DiagnosticStatus.WARN)
    assert warn.name == "health_node: stage"
    values = {kv.key: kv.value for kv in warn.values}
    assert values["processed"] == "3" and values["rejected.nan"] == "2"
    assert float(values["update_ms_median"]) == pytest.approx(4.0)
    # The WARN of a rejection lasts one report; an error is sticky until ok().
    assert ros.spin_until(lambda: statuses[-1].status[0].level == DiagnosticStatus.OK)
    health.error("no path")
    assert ros.spin_until(lambda: statuses[-1].status[0].level == DiagnosticStatus.ERROR)


def test_transform_listener_fills_history_and_rejects_bad_transforms(ros):
    node = ros.node(Node, name="listener_node")
    health = Health(node, "tf", period_s=0)
    history = TransformHistory()
    listener = TransformListener(node, history, ["/a/transforms", "/b/transforms"], health)
    pub_a = ros.publisher("/a/transforms", TransformStamped, TRANSFORM_QOS)
    pub_b = ros.publisher("/b/transforms", TransformStamped, TRANSFORM_QOS)
    stamp = ns_to_stamp(5_000_000_000)
    assert ros.spin_until(lambda: pub_a.get_subscription_count() and pub_b.get_subscription_count())
    pub_a.publish(matrix_to_transform(planar_transform(1.0, 0.0, 0.0), "odom", "base", stamp))
    pub_b.publish(matrix_to_transform(planar_transform(0.0, 2.0, 0.0), "odom", "grid", stamp))
    bad = matrix_to_transform(np.eye(4), "odom", "bad", stamp)
    bad.transform.translation.x = float("nan")
    pub_a.publish(bad)
    assert ros.spin_until(lambda: listener.received == 2 and health.snapshot().get("rejected") == 1)
    assert history.lookup("grid", "base", 5_000_000_000)[:2, 3] == pytest.approx([1.0, -2.0])
    assert "bad" not in history.frames()


def test_nodes_spin_on_the_events_executor_unless_told_otherwise():
    """``GAZE_NAV_EXECUTOR`` picks the executor; unset, rclpy's events executor (Jazzy's rclpy has it)."""
    from rclpy.executors import SingleThreadedExecutor

    from gaze_nav.ros.executors import EXECUTOR_ENV, executor_kind

    assert executor_kind({}) == "events" and executor_kind({EXECUTOR_ENV: " "}) == "events"
    assert executor_kind({EXECUTOR_ENV: "wait_set"}) == "wait_set"
    with pytest.raises(ValueError, match="expected one of events, wait_set"):
        executor_kind({EXECUTOR_ENV: "multi_threaded"})
    import rclpy
    from rclpy.context import Context

    from gaze_nav.ros.executors import make_executor

    context = Context()
    rclpy.init(context=context)
    try:
        events, wait_set = make_executor(context, "events"), make_executor(context, "wait_set")
        assert type(wait_set) is SingleThreadedExecutor
        assert type(events).__name__ == "EventsExecutor"  # rclpy.experimental's (a C++ class)
        for executor in (events, wait_set):
            executor.shutdown()
    finally:
        rclpy.shutdown(context=context)
