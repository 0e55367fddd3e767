"""Fuzzing every subscription of every node (issue 10, robustness).

For each node and each topic it subscribes, seeded malformed messages from :mod:`fuzzing` are fed to
the node (``--full-fuzz``: ``FULL_COUNT`` per topic; by default ``DEFAULT_COUNT``). The bulk goes
straight into the subscription's callback (fast and deterministic: an exception would propagate into
the test); a smaller sample goes through real DDS publishers into the node spinning in the executor.
For every message it is asserted that

- the callback does not raise;
- the message is accounted for exactly once: accepted (the node's counter for that input grows) or
  rejected (its ``rejected.<reason>`` counter grows);
- a rejected message leaves the node's state (map, path, goal, gaze, transform history, pending
  queues: a digest of the attributes that hold it) exactly as it was, and publishes nothing;
- nothing the node publishes carries a NaN or an inf;

and after the campaign: every rejection reason was logged, throttled (at most one line per reason per
2 s), ``/diagnostics`` carries the rejected count, and a valid input is processed normally: its output
is identical to the output of the same input before the campaign.
"""

from __future__ import annotations

import array
import hashlib
import math
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from fuzzing import FUZZERS
from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid, Path
from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header

from gaze_nav.conversions.pointcloud import read_fields
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_transform
from gaze_nav.geometry import make_transform, planar_transform, rot_y
from gaze_nav.ros.qos import CLOUD_QOS, LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, TRANSFORM_QOS

DEFAULT_COUNT = 100
FULL_COUNT = 1000
DDS_COUNT = 10
SEED = 20261212
THROTTLE_S = 2.0  # Health's per-reason log throttle
NOT_OUTPUTS = ("/diagnostics", "/parameter_events", "/rosout")
ROSOUT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The valid probe on the fresh node, then the templates' stamp (the campaign), then the probe again;
# each more than a transform history window (10 s) after the previous one.
REFERENCE_NS = 10_000_000_000
T0_NS = 30_000_000_000
AFTER_NS = 50_000_000_000


# -- state digests and output checks ---------------------------------------------------------------
def _feed(h: Any, obj: Any, depth: int = 0) -> None:
    """Feed a canonical byte form of ``obj`` (arrays, dataclasses, messages, plain objects) into ``h``."""
    if depth > 40:
        raise RecursionError("state too deep to digest")
    h.update(type(obj).__name__.encode())
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        h.update(repr(obj).encode())
    elif isinstance(obj, np.ndarray):
        h.update(f"{obj.dtype}{obj.shape}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, (array.array, memoryview, bytearray)):
        h.update(bytes(obj))
    elif isinstance(obj, dict):
        for key in sorted(obj, key=repr):
            _feed(h, key, depth + 1)
            _feed(h, obj[key], depth + 1)
    elif isinstance(obj, (list, tuple, deque)):
        for item in obj:
            _feed(h, item, depth + 1)
    elif isinstance(obj, (set, frozenset)):
        for item in sorted(obj, key=repr):
            _feed(h, item, depth + 1)
    elif is_dataclass(obj):
        for f in fields(obj):
            _feed(h, f.name, depth + 1)
            _feed(h, getattr(obj, f.name), depth + 1)
    elif hasattr(obj, "get_fields_and_field_types"):  # a ROS message
        for name in obj.get_fields_and_field_types():
            _feed(h, name, depth + 1)
            _feed(h, getattr(obj, name), depth + 1)
    elif hasattr(obj, "__dict__"):
        _feed(h, vars(obj), depth + 1)
    else:
        h.update(repr(obj).encode())


def digest(obj: Any) -> str:
    """SHA-256 of the canonical form of ``obj``: equal digests = the same state."""
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()


def non_finite(msg: Any, path: str = "") -> list[str]:
    """Names of the float fields of a ROS message (recursively) holding NaN or inf."""
    bad: list[str] = []
    if isinstance(msg, PointCloud2):
        floats = [f.name for f in msg.fields if f.datatype in (PointField.FLOAT32, PointField.FLOAT64)]
        if floats and msg.width * msg.height:
            for name, values in read_fields(msg, floats).items():
                if not np.all(np.isfinite(values)):
                    bad.append(f"{path}{name}[]")
        return bad
    if isinstance(msg, Image):
        return bad
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if isinstance(value, float):
            if not math.isfinite(value):
                bad.append(f"{path}{name}")
        elif kind.startswith(("float", "double", "sequence<float", "sequence<double")) or (
            isinstance(value, (np.ndarray, array.array)) and np.asarray(value).dtype.kind == "f"
        ):
            if not np.all(np.isfinite(np.asarray(value, dtype=float))):
                bad.append(f"{path}{name}[]")
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                if hasattr(item, "get_fields_and_field_types"):
                    bad += non_finite(item, f"{path}{name}[{i}].")
        elif hasattr(value, "get_fields_and_field_types"):
            bad += non_finite(value, f"{path}{name}.")
    return bad


def describe(msg: Any, depth: int = 0) -> str:
    """A short, reproducible summary of a (fuzzed) message for a failure report."""
    parts = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types") and depth < 2:
            parts.append(f"{name}={{{describe(value, depth + 1)}}}")
        elif isinstance(value, (bytes, array.array, np.ndarray, list, tuple)) and len(value) > 12:
            parts.append(f"{name}=<{len(value)} items>")
        else:
            parts.append(f"{name}={value!r}")
    return ", ".join(parts)


# -- the per-node description ----------------------------------------------------------------------
Delivery = Sequence[tuple[str, Any]]


@dataclass(frozen=True)
class TopicCase:
    """One subscribed topic: a valid template, how the node accounts for its messages.

    Args:
        topic: the subscribed topic.
        msg_type: its message type (selects the generator in :data:`fuzzing.FUZZERS`).
        qos: the QoS to publish it with.
        template: a fresh valid message (stamped ``T0_NS``).
        accepted: node -> how many messages of this topic it has accepted.
        rejected: node -> how many messages of this topic it has rejected.
        companions: fuzzed message -> the valid messages to send before it (a stereo set's other three).
    """

    topic: str
    msg_type: type
    qos: Any
    template: Callable[[], Any]
    accepted: Callable[[Any], int]
    rejected: Callable[[Any], int]
    companions: Callable[[Any], Delivery] | None = None


@dataclass(frozen=True)
class NodeCase:
    """A node under fuzz.

    Args:
        make: ros env -> the node (with its parameter overrides; diagnostics every 0.2 s).
        topics: every topic the node subscribes.
        prime: the valid messages that bring the node into a state worth protecting.
        state: node -> the attributes holding its state (digested before and after each message).
        probe: stamp [ns] -> a valid input for one output.
        probe_output: the topic the probe's output comes on.
        signature: probe output message -> what must be identical before and after the campaign.
        settled: node -> True when no work of an earlier message is still under way (a node that
            computes off the executor thread publishes its result later); None: always settled.
    """

    name: str
    make: Callable[[Any], Any]
    topics: Sequence[TopicCase]
    prime: Callable[[], Delivery]
    state: Callable[[Any], Any]
    probe: Callable[[int], Delivery]
    probe_output: str
    signature: Callable[[Any], Any]
    settled: Callable[[Any], bool] | None = None


def _counter(key: str) -> Callable[[Any], int]:
    return lambda node: int(node.health.snapshot().get(key, 0))


def _counters(*keys: str) -> Callable[[Any], int]:
    return lambda node: sum(int(node.health.snapshot().get(k, 0)) for k in keys)


def _transform(matrix: np.ndarray, parent: str, child: str, stamp_ns: int) -> TransformStamped:
    return matrix_to_transform(matrix, parent, child, ns_to_stamp(stamp_ns))


def _transform_cases(topics: Sequence[tuple[str, np.ndarray, str, str]]) -> list[TopicCase]:
    """Cases for a node's TransformListener topics: (topic, matrix, parent, child) templates."""
    return [
        TopicCase(topic, TransformStamped, TRANSFORM_QOS,
                  template=lambda m=matrix, p=parent, c=child: _transform(m, p, c, T0_NS),
                  accepted=lambda node: node_listener(node).received,
                  rejected=_counter("rejected.transform"))
        for topic, matrix, parent, child in topics
    ]


def _cycle(*templates: Callable[[], Any]) -> Callable[[], Any]:
    """A template that takes turns among ``templates`` (a topic carrying several kinds of message)."""
    calls = [0]

    def template() -> Any:
        calls[0] += 1
        return templates[calls[0] % len(templates)]()
    return template


def node_listener(node: Any) -> Any:
    """The node's :class:`gaze_nav.ros.transform_listener.TransformListener`."""
    for name in ("transforms", "listener", "transform_listener"):
        listener = getattr(node, name, None)
        if listener is not None and hasattr(listener, "received"):
            return listener
    raise AttributeError(f"{node.get_name()} has no TransformListener attribute")


# -- stereo_node -----------------------------------------------------------------------------------
def stereo_case() -> NodeCase:
    from test_stereo_node import stereo_messages

    from gaze_nav.nodes.stereo_node import StereoNode

    slots = {"left_image": ("/stereo/left/image_rect", Image),
             "right_image": ("/stereo/right/image_rect", Image),
             "left_info": ("/stereo/left/camera_info", CameraInfo),
             "right_info": ("/stereo/right/camera_info", CameraInfo)}

    def full_set(stamp_ns: int, skip: str | None = None) -> Delivery:
        messages = stereo_messages(stamp_ns)
        return [(slots[slot][0], messages[slot]) for slot in slots if slot != skip]

    def topic_case(slot: str) -> TopicCase:
        topic, msg_type = slots[slot]
        return TopicCase(
            topic, msg_type, SENSOR_QOS,
            template=lambda: stereo_messages(T0_NS)[slot],
            # a stereo set is accounted for when it completes: processed or rejected
            accepted=_counter("pairs_processed"),
            rejected=lambda node: int(node.health.snapshot().get("rejected", 0))
            - int(node.health.snapshot().get("rejected.incomplete_pair", 0)),
            companions=lambda msg: full_set(stamp_to_ns(msg.header.stamp), skip=slot),
        )

    return NodeCase(
        name="stereo_node",
        make=lambda ros: ros.node(StereoNode, diagnostics_period_s=0.2),
        topics=[topic_case(slot) for slot in slots],
        prime=lambda: full_set(T0_NS - 1_000_000_000),
        state=lambda node: (node.processor.config, node._pending_config, list(node.pairer._pending)),
        probe=full_set,
        probe_output="/stereo/points",
        signature=lambda cloud: (cloud.header.frame_id, cloud.width, digest(cloud.data)),
    )


# -- gaze_node -------------------------------------------------------------------------------------
def gaze_case() -> NodeCase:
    from test_gaze_node import FIG5, ODOM_FROM_GRID, entropy, path_msg, voxels

    from gaze_nav.nodes.gaze_node import GazeNode

    odom_from_base = planar_transform(0.3, 0.1, 0.4)
    base_from_head = make_transform(rot_y(0.2), (0.05, 0.0, 1.25))
    h = entropy({15: FIG5})

    def goal(stamp_ns: int) -> PoseStamped:
        msg = PoseStamped(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
        msg.pose.position.x, msg.pose.position.y = 3.0, 2.0
        msg.pose.orientation.w = 1.0
        return msg

    def update(stamp_ns: int) -> Delivery:
        """One iteration as the other nodes send it: transforms, goal, path, then the map (voxels)."""
        return [
            ("/kobian_bridge/transforms", _transform(odom_from_base, "odom", "base_footprint", stamp_ns)),
            ("/kobian_bridge/transforms",
             _transform(base_from_head, "base_footprint", "camera_left_optical_frame", stamp_ns)),
            ("/occupancy_node/transforms", _transform(ODOM_FROM_GRID, "odom", "gaze_grid", stamp_ns)),
            ("/goal_pose", goal(stamp_ns)),
            ("/planner/path", path_msg(stamp_ns)),
            ("/occupancy/voxels", voxels(h, stamp_ns)),
        ]

    def state(node: Any) -> Any:
        return (node.iterations, node._ready, node.maps.pending, node._path, node._held, node._goal_odom_m,
                node.last_decision, node.history, node.selector.config, node.recovery.snapshot())

    topics = [
        TopicCase("/occupancy/voxels", PointCloud2, LATCHED_QOS, template=lambda: voxels(h, T0_NS),
                  accepted=_counter("iterations"), rejected=_counter("rejected.voxels")),
        TopicCase("/planner/path", Path, LATCHED_QOS, template=lambda: path_msg(T0_NS),
                  accepted=_counter("paths"), rejected=_counter("rejected.path")),
        TopicCase("/planner/held_path", Path, LATCHED_QOS, template=lambda: path_msg(T0_NS),
                  accepted=_counter("held_paths"), rejected=_counter("rejected.held_path")),
        TopicCase("/goal_pose", PoseStamped, LATCHED_QOS, template=lambda: goal(T0_NS),
                  accepted=_counter("goals"), rejected=_counter("rejected.goal")),
        *_transform_cases([
            ("/occupancy_node/transforms", ODOM_FROM_GRID, "odom", "gaze_grid"),
            ("/kobian_bridge/transforms", odom_from_base, "odom", "base_footprint"),
        ]),
    ]
    return NodeCase(
        name="gaze_node",
        make=lambda ros: ros.node(GazeNode, diagnostics_period_s=0.2,
                                  parameter_overrides={"first_gaze_update": 1, "gaze_period": 1}),
        topics=topics,
        prime=lambda: update(T0_NS),
        state=state,
        probe=update,
        probe_output="/gaze/target",
        signature=lambda target: (target.header.frame_id, round(target.point.x, 9), round(target.point.y, 9),
                                  round(target.point.z, 9)),
    )


# -- occupancy_node --------------------------------------------------------------------------------
def occupancy_case() -> NodeCase:
    from test_occupancy_core import camera_pose, to_sensor, wall_points_odom

    from gaze_nav.conversions.occupancy_grid import grid_to_array
    from gaze_nav.conversions.pointcloud import make_xyz_cloud
    from gaze_nav.nodes.occupancy_node import OccupancyNode

    camera = "camera_left_optical_frame"
    t_odom_camera = camera_pose()
    wall = to_sensor(t_odom_camera, wall_points_odom(step_m=0.05))  # a sparser wall: fast to integrate
    res = 0.15

    def pose(stamp_ns: int) -> Delivery:
        return [("/kobian_bridge/transforms", _transform(np.eye(4), "odom", "base_footprint", stamp_ns)),
                ("/kobian_bridge/transforms", _transform(t_odom_camera, "base_footprint", camera, stamp_ns))]

    def cloud(stamp_ns: int) -> PointCloud2:
        return make_xyz_cloud(Header(stamp=ns_to_stamp(stamp_ns), frame_id=camera), wall)

    def scan(stamp_ns: int) -> Delivery:
        return [*pose(stamp_ns), ("/stereo/points", cloud(stamp_ns))]

    def signature(grid_msg: Any) -> Any:
        """The map keeps what accepted clouds added, so: the wall at 2 m occupied, the floor before free."""
        values, info = grid_to_array(grid_msg)
        iy, ix = info.height // 2, info.width // 2
        wall_ix, free_ix = ix + round(2.0 / res), ix + round(1.5 / res)
        return (grid_msg.header.frame_id, info.width, info.height, round(info.resolution_m, 6),
                bool(values[iy, wall_ix] >= 70), bool(0 <= values[iy, free_ix] <= 40))

    transforms = _cycle(lambda: pose(T0_NS)[0][1], lambda: pose(T0_NS)[1][1])
    return NodeCase(
        name="occupancy_node",
        make=lambda ros: ros.node(OccupancyNode, diagnostics_period_s=0.2),
        topics=[
            TopicCase("/stereo/points", PointCloud2, CLOUD_QOS, template=lambda: cloud(T0_NS),
                      accepted=_counter("clouds_integrated"), rejected=_counter("clouds_dropped")),
            TopicCase("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS, template=transforms,
                      accepted=lambda node: node_listener(node).received,
                      rejected=_counter("rejected.transform")),
        ],
        prime=lambda: scan(T0_NS),
        state=lambda node: (vars(node.grid), node._pending_config, node.history, node.clock, node.clouds.pending),
        # two scans a period apart: the second closes an iteration whatever the clock's phase
        probe=lambda stamp_ns: [*scan(stamp_ns), *scan(stamp_ns + 1_000_000_000)],
        probe_output="/occupancy/grid",
        signature=signature,
    )


# -- kobian_bridge ---------------------------------------------------------------------------------
def bridge_case() -> NodeCase:
    from test_kobian_bridge import path_msg, point_msg, small_mock

    from gaze_nav.nodes.kobian_bridge import KobianBridge

    def path(plan_ns: int) -> Path:
        """Two cells ahead at 1 cell/s, then a quarter turn (as the planner sends it)."""
        return path_msg(plan_ns, [0.0, 1.0, 2.0, 3.0],
                        [(0.0, 0.0, 0.0), (0.15, 0.0, 0.0), (0.30, 0.0, 0.0), (0.30, 0.15, math.pi / 2)])

    def state(node: Any) -> Any:
        simulator = vars(node.driver.simulator)
        simulated = {k: v for k, v in simulator.items() if k.startswith("_")}  # not the scene
        return (node._gaze_target_odom, node._command, node.history, simulated)

    def probe(stamp_ns: int) -> Delivery:
        # two targets: the second gives a fresh command whatever the neck was commanded before
        return [("/gaze/target", point_msg(2.0, -1.0, 0.2)), ("/gaze/target", point_msg(2.0, 0.5, 0.5)),
                ("/planner/path", path(stamp_ns))]

    return NodeCase(
        name="kobian_bridge",
        make=lambda ros: ros.node(KobianBridge, driver=small_mock(),
                                  parameter_overrides={"lockstep": True, "camera_rate_hz": 2.0,
                                                       "walk": True}),
        topics=[
            TopicCase("/gaze/target", PointStamped, RELIABLE_QOS,
                      template=lambda: point_msg(2.0, 0.5, 0.5),
                      accepted=_counter("gaze_targets"),
                      rejected=_counters("rejected.gaze_not_finite", "rejected.gaze_frame",
                                         "rejected.gaze_unreachable")),
            TopicCase("/planner/path", Path, LATCHED_QOS, template=lambda: path(T0_NS),
                      accepted=_counter("paths"),
                      rejected=_counters("rejected.path_frame", "rejected.path_untimed",
                                         "rejected.path_invalid")),
        ],
        prime=lambda: probe(T0_NS),
        state=state,
        probe=probe,
        probe_output="/kobian_bridge/neck_command",
        signature=lambda trajectory: (tuple(trajectory.joint_names),
                                      tuple(round(v, 9) for v in trajectory.points[-1].positions)),
    )


# -- planner_node ----------------------------------------------------------------------------------
def planner_case() -> NodeCase:
    from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid
    from gaze_nav.conversions.transforms import matrix_to_pose
    from gaze_nav.nodes.planner_node import PlannerNode

    n, res = 21, 0.15  # a small grid: each accepted grid is planned on
    odom_from_grid = planar_transform(1.0, 0.5, 0.4)
    odom_from_base = odom_from_grid @ planar_transform(-0.05, 0.0, 0.1)
    values = np.full((n, n), -1, dtype=np.int8)
    values[8:13, 6] = 90  # a short wall 0.9 m ahead: the path goes around it
    goal_odom = odom_from_grid @ np.array([1.2, 0.3, 0.0, 1.0])

    def grid(stamp_ns: int) -> OccupancyGrid:
        info = GridInfo(res, n, n, planar_transform(-n / 2 * res, -n / 2 * res, 0.0), "gaze_grid")
        return array_to_grid(values, info, Header(stamp=ns_to_stamp(stamp_ns), frame_id="gaze_grid"))

    def goal(stamp_ns: int) -> PoseStamped:
        msg = PoseStamped(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
        msg.pose = matrix_to_pose(planar_transform(float(goal_odom[0]), float(goal_odom[1]), 0.0))
        return msg

    def iteration(stamp_ns: int) -> Delivery:
        return [("/occupancy_node/transforms", _transform(odom_from_grid, "odom", "gaze_grid", stamp_ns)),
                ("/kobian_bridge/transforms", _transform(odom_from_base, "odom", "base_footprint", stamp_ns)),
                ("/goal_pose", goal(stamp_ns)), ("/occupancy/grid", grid(stamp_ns))]

    def signature(path: Path) -> Any:
        plan_ns = stamp_to_ns(path.header.stamp)
        return (path.header.frame_id, len(path.poses),
                tuple((round(p.pose.position.x, 6), round(p.pose.position.y, 6),
                       stamp_to_ns(p.header.stamp) - plan_ns) for p in path.poses))

    def state(node: Any) -> Any:
        stop_ns = None if node._stop_job is None else node._stop_job.stamp_ns  # the map a turn request may answer
        return (node._grid, node._grid_arrays, node.grids.pending, node._goal_msg, node._goal_odom, stop_ns,
                node.last_result, node.history)

    return NodeCase(
        name="planner_node",
        # no timers that plan on their own between the fuzzed messages: replan on every grid, no waiting
        make=lambda ros: ros.node(PlannerNode, diagnostics_period_s=0.2,
                                  parameter_overrides={"transform_wait_s": 0.0, "max_planning_time_s": 0.1}),
        topics=[
            TopicCase("/occupancy/grid", OccupancyGrid, LATCHED_QOS, template=lambda: grid(T0_NS),
                      accepted=_counter("grids"), rejected=_counter("rejected.malformed_grid")),
            TopicCase("/goal_pose", PoseStamped, LATCHED_QOS, template=lambda: goal(T0_NS),
                      accepted=_counter("goals"),
                      rejected=_counters("rejected.goal_not_finite", "rejected.goal_too_far",
                                         "rejected.goal_frame")),
            # a turn in place is answered only for the map whose path was empty: none here
            TopicCase("/gaze/turn_request", PoseStamped, RELIABLE_QOS, template=lambda: goal(T0_NS),
                      accepted=_counter("turns_in_place"),
                      rejected=_counters("rejected.turn_frame", "rejected.turn_invalid", "rejected.turn_stale")),
            *_transform_cases([
                ("/occupancy_node/transforms", odom_from_grid, "odom", "gaze_grid"),
                ("/kobian_bridge/transforms", odom_from_base, "odom", "base_footprint"),
            ]),
        ],
        prime=lambda: iteration(T0_NS),
        state=state,
        probe=iteration,
        probe_output="/planner/path",
        signature=signature,
        settled=lambda node: node.worker.idle,  # the search runs in a worker thread
    )


NODE_CASES: dict[str, Callable[[], NodeCase]] = {
    "stereo_node": stereo_case,
    "gaze_node": gaze_case,
    "occupancy_node": occupancy_case,
    "kobian_bridge": bridge_case,
    "planner_node": planner_case,
}

# -- the harness -----------------------------------------------------------------------------------
@dataclass
class Tally:
    """What happened to the fuzzed messages of one topic."""

    accepted: int = 0
    rejected: int = 0
    reasons: Counter = field(default_factory=Counter)


def _as_received(subscription: Any) -> Callable[[Any], None]:
    """The subscription's callback, given a message as the executor would: serialized for a raw subscription."""
    if not subscription.raw:
        return subscription.callback
    return lambda msg: subscription.callback(serialize_message(msg))


class FuzzHarness:
    """One node under fuzz: direct callbacks, DDS publishers, and spies on its outputs and its log."""

    def __init__(self, ros: Any, case: NodeCase) -> None:
        self.ros = ros
        self.case = case
        self.node = case.make(ros)
        self.callbacks: dict[str, Callable[[Any], None]] = {}
        for subscription in self.node.subscriptions:
            topic = subscription.topic_name
            # a topic taken from publishers of any durability (the goal) has two subscriptions with one
            # handler: the fuzzed messages go through the first
            assert topic not in self.callbacks or topic == "/goal_pose", f"two subscriptions of {topic}"
            self.callbacks.setdefault(topic, _as_received(subscription))
        self.outputs: list[tuple[str, Any]] = []
        for publisher in self.node.publishers:
            if publisher.topic_name not in NOT_OUTPUTS:
                self._spy_on(publisher)
        # the node's log, as it reaches /rosout (only WARN lines of this node)
        self._log: list[Log] = ros.collect("/rosout", Log, ROSOUT_QOS)
        self.publishers: dict[str, Any] = {}

    def _spy_on(self, publisher: Any) -> None:
        original, topic = publisher.publish, publisher.topic_name

        def publish(msg: Any) -> None:  # a message published serialized is checked as the message
            kept = deserialize_message(msg, publisher.msg_type) if isinstance(msg, bytes) else msg
            self.outputs.append((topic, kept))
            original(msg)
        publisher.publish = publish

    def connect_dds(self) -> None:
        """Publishers of every subscribed topic, matched with the node's subscriptions."""
        for case in self.case.topics:
            self.publishers[case.topic] = self.ros.publisher(case.topic, case.msg_type, case.qos)
        publishers = list(self.publishers.values())
        assert self.ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers))

    def deliver(self, messages: Delivery) -> None:
        """Straight into the subscription callbacks, in order."""
        for topic, msg in messages:
            self.callbacks[topic](msg)

    def publish(self, messages: Delivery) -> None:
        """Through DDS (no spinning)."""
        for topic, msg in messages:
            self.publishers[topic].publish(msg)

    def state(self) -> str:
        return digest(self.case.state(self.node))

    def check_outputs_finite(self, start: int, where: str = "") -> None:
        for topic, msg in self.outputs[start:]:
            bad = non_finite(msg)
            assert not bad, f"{self.case.name} published non-finite {bad} on {topic} {where}"

    def probe(self, stamp_ns: int, via_dds: bool = False) -> Any:
        """A valid input; returns the signature of its output."""
        start = len(self.outputs)

        def output() -> Any:  # the last one: a probe may need two inputs to give a fresh output
            found = [msg for topic, msg in self.outputs[start:] if topic == self.case.probe_output]
            return found[-1] if found else None
        if via_dds:
            for topic, msg in self.case.probe(stamp_ns):
                self.publishers[topic].publish(msg)
                self.ros.spin_for(0.02)
        else:
            self.deliver(self.case.probe(stamp_ns))
        assert self.ros.spin_until(lambda: output() is not None, timeout_s=5.0), (
            f"{self.case.name}: no {self.case.probe_output} for a valid input: {self.node.health.snapshot()}")
        self.check_outputs_finite(start)
        return self.case.signature(output())

    def fuzz(self, topic_case: TopicCase, count: int, seed: int, via_dds: bool = False) -> Tally:
        """Feed ``count`` fuzzed messages of one topic; checks each (see the module docstring)."""
        rng = np.random.default_rng(seed)
        generate = FUZZERS[topic_case.msg_type]
        tally = Tally()
        node = self.node
        for i in range(count):
            msg = generate(rng, topic_case.template())
            if via_dds and self.case.settled is not None:  # results of earlier messages first
                assert self.ros.spin_until(lambda: self.case.settled(node), timeout_s=5.0)
            sent = [*(topic_case.companions(msg) if topic_case.companions else []), (topic_case.topic, msg)]
            before_state, before_outputs = self.state(), len(self.outputs)
            accepted0, rejected0 = topic_case.accepted(node), topic_case.rejected(node)
            reasons0 = self._reasons()
            where = f"{self.case.name} {topic_case.topic} message {i} (seed {seed})"
            try:
                if via_dds:
                    self.publish(sent)
                    self.ros.spin_until(lambda a=accepted0, r=rejected0: topic_case.accepted(node) > a
                                        or topic_case.rejected(node) > r, timeout_s=3.0)
                else:
                    self.deliver(sent)
            except Exception as error:  # the point: nothing may escape a callback
                pytest.fail(f"{where} raised {error!r}: {describe(msg)}")
            accepted, rejected = topic_case.accepted(node) - accepted0, topic_case.rejected(node) - rejected0
            assert (accepted, rejected) in ((1, 0), (0, 1)), (
                f"{where} not accounted for once: accepted +{accepted}, rejected +{rejected}: "
                f"{describe(msg)}")
            if rejected:
                assert self.state() == before_state, (
                    f"{where} was rejected but changed the state: {describe(msg)}")
                new = [topic for topic, _ in self.outputs[before_outputs:]]
                assert not new, f"{where} was rejected but published on {new}: {describe(msg)}"
                tally.rejected += 1
                tally.reasons.update(+(self._reasons() - reasons0))
            else:
                tally.accepted += 1
            self.check_outputs_finite(before_outputs, f"after {where}: {describe(msg)}")
        return tally

    def _reasons(self) -> Counter:
        return Counter({k[len("rejected."):]: int(v) for k, v in self.node.health.snapshot().items()
                        if k.startswith("rejected.")})

    def check_logged_and_diagnosed(self, elapsed_s: float) -> None:
        """Every rejection reason logged, throttled; ``/diagnostics`` carries the rejected count."""
        reasons = self._reasons()
        bound = math.ceil(elapsed_s / THROTTLE_S) + 1
        name = self.node.get_name()

        def lines(reason: str) -> int:
            return sum(1 for log in self._log if log.name == name and log.level == Log.WARN
                       and log.msg.startswith(f"rejected ({reason})"))
        assert self.ros.spin_until(lambda: all(lines(r) >= 1 for r in reasons), timeout_s=3.0), (
            f"{self.case.name}: rejection reasons never logged: {[r for r in reasons if not lines(r)]}")
        for reason in reasons:
            assert lines(reason) <= bound, (
                f"{name}: {lines(reason)} log lines for {reason} in {elapsed_s:.1f} s")
        total = int(self.node.health.snapshot().get("rejected", 0))
        diagnostics = self.ros.collect("/diagnostics", DiagnosticArray)
        prefix = f"{self.node.get_name()}: "

        def reported() -> bool:
            return any(status.name.startswith(prefix) and any(kv.key == "rejected" and kv.value == str(total)
                                                              for kv in status.values)
                       for array_msg in diagnostics for status in array_msg.status)
        assert self.ros.spin_until(reported, timeout_s=3.0), f"/diagnostics does not carry rejected = {total}"


def _count(request: pytest.FixtureRequest) -> int:
    return FULL_COUNT if request.config.getoption("--full-fuzz") else DEFAULT_COUNT


# -- the tests -------------------------------------------------------------------------------------
@pytest.mark.parametrize("node_name", sorted(NODE_CASES))
def test_fuzzed_callbacks_are_rejected_counted_and_change_nothing(ros: Any, request: pytest.FixtureRequest,
                                                                  node_name: str) -> None:
    case = NODE_CASES[node_name]()
    harness = FuzzHarness(ros, case)
    assert set(harness.callbacks) == {t.topic for t in case.topics}, "every subscription is fuzzed"
    reference = harness.probe(REFERENCE_NS)
    harness.deliver(case.prime())
    count = _count(request)
    started = time.monotonic()
    report = {}
    for k, topic_case in enumerate(case.topics):
        tally = harness.fuzz(topic_case, count, SEED + k)
        assert tally.rejected >= count // 4, f"{topic_case.topic}: the fuzzer hardly fuzzes: {tally}"
        report[topic_case.topic] = tally
    elapsed = time.monotonic() - started
    for topic, tally in report.items():
        print(f"{node_name} {topic}: {count} messages, {tally.accepted} accepted, {tally.rejected} rejected "
              f"{dict(tally.reasons)}")
    harness.check_logged_and_diagnosed(elapsed)
    assert harness.probe(AFTER_NS) == reference, "a valid input after the campaign is processed differently"


@pytest.mark.parametrize("node_name", sorted(NODE_CASES))
def test_fuzzed_messages_over_dds_leave_the_node_running(ros: Any, node_name: str) -> None:
    case = NODE_CASES[node_name]()
    harness = FuzzHarness(ros, case)
    harness.connect_dds()
    reference = harness.probe(REFERENCE_NS, via_dds=True)
    harness.deliver(case.prime())
    for k, topic_case in enumerate(case.topics):
        tally = harness.fuzz(topic_case, DDS_COUNT, SEED + 1000 + k, via_dds=True)
        print(f"{node_name} {topic_case.topic} over DDS: {tally}")
    assert harness.probe(AFTER_NS, via_dds=True) == reference


# -- regressions: the defects the campaign found ---------------------------------------------------
def test_a_transform_closing_a_loop_in_the_frame_tree_is_rejected(ros: Any) -> None:
    """Found by fuzzing: ``odom -> x`` then ``x -> odom`` made every later lookup through odom fail."""
    case = gaze_case()
    harness = FuzzHarness(ros, case)
    harness.deliver(case.prime())
    reference = harness.probe(REFERENCE_NS)
    before = harness.state()
    harness.deliver([("/kobian_bridge/transforms", _transform(np.eye(4), "odom", "odom_child", T0_NS))])
    assert harness.node.health.snapshot().get("rejected.transform", 0) == 0
    state = harness.state()
    assert state != before
    harness.deliver([("/kobian_bridge/transforms", _transform(np.eye(4), "odom_child", "odom", T0_NS))])
    assert harness.node.health.snapshot()["rejected.transform"] == 1
    assert harness.state() == state
    assert harness.probe(AFTER_NS) == reference


def test_a_calibration_that_would_reproject_to_inf_is_rejected(ros: Any) -> None:
    """Found by fuzzing: a finite but absurd CameraInfo (cy = -1e308) gave a cloud of inf y values."""
    case = stereo_case()
    harness = FuzzHarness(ros, case)
    messages = dict(case.probe(T0_NS))
    info = messages["/stereo/left/camera_info"]
    p = list(info.p)
    p[6] = -1e308
    info.p = p
    harness.deliver(list(messages.items()))
    snapshot = harness.node.health.snapshot()
    assert snapshot["rejected.calibration"] == 1 and snapshot["pairs_processed"] == 0
    assert harness.outputs == []
    harness.probe(AFTER_NS)  # the next good set gives its cloud
