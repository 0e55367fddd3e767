"""The QoS profiles of the topic contract (see the README's topic table)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

#: Camera streams and the clouds derived from them: best effort, volatile, shallow.
SENSOR_QOS = qos_profile_sensor_data

#: ``/stereo/points``: reliable, volatile, keep last 10. A 320 x 240 cloud is ~650 kB, beyond Fast DDS's
#: default shared-memory segment, so it crosses processes as ~10 UDP fragments; best effort loses the
#: whole cloud with any fragment (about one in nine at 30 Hz on loopback), reliable resends the fragment.
#: Keep-last never blocks the stereo node on a slow reader, and best-effort subscribers (RViz's sensor
#: preset) still match.
CLOUD_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Latest-state topics (map views, path, goal): reliable, transient local, depth 1; late joiners get
#: the latest message.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: Events that must not be lost (gaze targets, explored cells): reliable, volatile.
RELIABLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Transform streams: reliable and deep enough for a burst of per-frame transforms.
TRANSFORM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: rclpy's default (reliable, volatile, depth 10).
DEFAULT_QOS = 10

#: Subscriber side of a latched stream where every message counts (the gaze node counts iterations):
#: compatible with LATCHED_QOS publishers, but queues a few messages while the callback is busy.
LATCHED_QUEUE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
