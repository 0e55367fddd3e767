"""The QoS profiles of the topic contract (see the README's topic table), and a Fast DDS profile for the
large messages of the loop."""

from pathlib import Path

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
#: default shared-memory segment (512 kB), so it crosses processes as ~10 UDP fragments; best effort loses the
#: whole cloud with any fragment (about one in nine at 30 Hz on loopback), reliable resends the fragment
#: (after the writer's first heartbeat, 12 ms later: a quarter of the clouds came 12 ms late). With
#: :data:`FASTDDS_PROFILE_XML` the clouds fit the writer's shared-memory segment instead.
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


#: Shared-memory segment of every participant under :data:`FASTDDS_PROFILE_XML` [bytes]: several clouds
#: (~650 kB) and voxel clouds (~450 kB) in flight fit.
SHM_SEGMENT_BYTES = 4 * 1024 * 1024

#: A Fast DDS (2.x) XML profile for the loop's processes: the built-in transports (shared memory and UDPv4),
#: the shared-memory segment enlarged to :data:`SHM_SEGMENT_BYTES`, so that a cloud goes through shared
#: memory between processes of one machine instead of UDP fragments. Other hosts still use UDP. The
#: discovery range (``ROS_AUTOMATIC_DISCOVERY_RANGE``) and the QoS are unchanged.
FASTDDS_PROFILE_XML = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>gaze_nav_shm</transport_id>
      <type>SHM</type>
      <segment_size>{SHM_SEGMENT_BYTES}</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>gaze_nav_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="gaze_nav_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>gaze_nav_shm</transport_id>
        <transport_id>gaze_nav_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""

#: The environment variable Fast DDS 2.x reads its default XML profile file from.
FASTDDS_PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"


def write_fastdds_profile(directory: Path) -> Path:
    """Write :data:`FASTDDS_PROFILE_XML` into ``directory``; returns the file (set it in
    :data:`FASTDDS_PROFILE_ENV` of the processes to start)."""
    path = Path(directory) / "gaze_nav_fastdds.xml"
    path.write_text(FASTDDS_PROFILE_XML)
    return path


def use_fastdds_profile(env: dict[str, str], directory: Path, off_because: str | None = None) -> str:
    """Point ``env`` (of the processes to start) at :data:`FASTDDS_PROFILE_XML`, written into ``directory``,
    unless ``off_because`` says why not, ``env`` names a profile of its own (it wins) or its RMW is not Fast
    DDS; returns what those processes use, in words."""
    rmw = env.get("RMW_IMPLEMENTATION") or "rmw_fastrtps_cpp"
    if not rmw.startswith("rmw_fastrtps"):
        return f"{rmw}, its defaults"
    if env.get(FASTDDS_PROFILE_ENV):
        return f"the profile of {FASTDDS_PROFILE_ENV}={env[FASTDDS_PROFILE_ENV]} (the caller's)"
    if off_because is not None:
        return f"Fast DDS's defaults ({off_because})"
    env[FASTDDS_PROFILE_ENV] = str(write_fastdds_profile(directory))
    return (f"gaze_nav's Fast DDS profile, gaze_nav.ros.qos.FASTDDS_PROFILE_XML ({SHM_SEGMENT_BYTES >> 20} MiB "
            "shared-memory segments: clouds through shared memory)")
