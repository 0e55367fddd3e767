"""The bag recorder: real messages published in-process, written as MCAP, read back with rosbags."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Image
from std_msgs.msg import Float32

from gaze_nav.conversions.image import array_to_image
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
from gaze_nav.tools.recording import BagRecorder, StampLattice, message_class, qos_for_publishers, to_bag_qos


def _profile(reliability: ReliabilityPolicy, durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(depth=5, reliability=reliability, durability=durability)


def test_subscription_qos_matches_every_publisher():
    latched = _profile(ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    volatile = _profile(ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    best_effort = _profile(ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    assert qos_for_publishers([latched]).transient_local and qos_for_publishers([latched]).reliable
    mixed = qos_for_publishers([latched, volatile])  # a transient-local reader would miss the volatile one
    assert mixed.reliable and not mixed.transient_local
    sensor = qos_for_publishers([best_effort, latched])
    assert not sensor.reliable and not sensor.transient_local
    profile = qos_for_publishers([latched]).profile()
    assert profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert profile.reliability == ReliabilityPolicy.RELIABLE


def test_bag_qos_and_message_class():
    bag_qos = to_bag_qos(LATCHED_QOS)
    assert bag_qos.reliability == QosReliability.RELIABLE
    assert bag_qos.durability == QosDurability.TRANSIENT_LOCAL
    assert bag_qos.depth == 1
    assert message_class("sensor_msgs/msg/Image") is Image
    with pytest.raises(ValueError, match="expected 'package/msg/Name'"):
        message_class("Image")
    with pytest.raises(ValueError, match="no_such_pkg/msg/Thing"):
        message_class("no_such_pkg/msg/Thing")


def test_records_published_messages_into_a_readable_mcap_bag(ros, tmp_path):
    helper = ros.helper_node()
    goal = PoseStamped()
    goal.header.frame_id = "odom"
    goal.pose.position.x, goal.pose.position.y = 3.0, 2.0
    goal.pose.orientation.w = 1.0
    goal_pub = helper.create_publisher(PoseStamped, "/goal_pose", LATCHED_QOS)
    goal_pub.publish(goal)  # before the recorder exists: only transient local gets it
    entropy_pub = helper.create_publisher(Float32, "/gaze/path_entropy", RELIABLE_QOS)
    image_pub = helper.create_publisher(Image, "/stereo/left/image_rect", SENSOR_QOS)

    recorder_node = ros.node(Node, name="recorder")
    bag = tmp_path / "bag"
    recorder = BagRecorder(recorder_node, bag, exclude=[r"/rosout", r"/parameter_events"], rescan_period_s=0.1)
    wanted = {"/goal_pose", "/gaze/path_entropy", "/stereo/left/image_rect"}
    assert ros.spin_until(lambda: wanted <= set(recorder.counts), timeout_s=10.0), recorder.counts
    assert ros.spin_until(lambda: recorder.counts["/goal_pose"] == 1, timeout_s=5.0)
    ros.spin_for(0.3)  # let the reliable/best-effort subscriptions match their publishers

    values = [0.5, 0.25, 0.125]
    for value in values:
        entropy_pub.publish(Float32(data=value))
    rng = np.random.default_rng(0)
    images = [array_to_image(rng.integers(0, 255, (24, 32), dtype=np.uint8), "mono8") for _ in range(3)]
    for stamp_s, image in enumerate(images):
        image.header.frame_id = "camera_left_optical_frame"
        image.header.stamp.sec = 100 + stamp_s
        image_pub.publish(image)
    assert ros.spin_until(lambda: recorder.counts["/gaze/path_entropy"] == 3
                          and recorder.counts["/stereo/left/image_rect"] == 3, timeout_s=5.0), recorder.counts
    counts = dict(recorder.counts)
    recorder.close()
    recorder.close()  # idempotent

    assert not set(counts) & {"/rosout", "/parameter_events"}
    store = get_typestore(Stores.ROS2_JAZZY)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert [f["path"] for f in info["files"]] == ["bag.mcap"]
    assert (bag / "bag.mcap").stat().st_size > 0
    with Reader(bag) as reader:
        # (other topics of this domain, e.g. stale ones of an earlier test, may be there too)
        assert {c.topic: c.msgtype for c in reader.connections if c.topic in wanted} == {
            "/goal_pose": "geometry_msgs/msg/PoseStamped",
            "/gaze/path_entropy": "std_msgs/msg/Float32",
            "/stereo/left/image_rect": "sensor_msgs/msg/Image",
        }
        goal_conn = next(c for c in reader.connections if c.topic == "/goal_pose")
        (offered,) = goal_conn.ext.offered_qos_profiles
        assert offered.durability == QosDurability.TRANSIENT_LOCAL
        assert {c.topic: c.msgcount for c in reader.connections} == counts  # the bag holds what was counted
        by_topic: dict[str, list] = {}
        for connection, timestamp, raw in reader.messages():
            assert timestamp > 0
            by_topic.setdefault(connection.topic, []).append((connection.msgtype, raw))

    # the CDR bytes deserialize, with rclpy and with rosbags alike, to what was published
    assert [deserialize_message(raw, Float32).data for _, raw in by_topic["/gaze/path_entropy"]] == values
    assert [store.deserialize_cdr(raw, t).data for t, raw in by_topic["/gaze/path_entropy"]] == values
    (goal_raw,) = by_topic["/goal_pose"]
    assert deserialize_message(goal_raw[1], PoseStamped) == goal
    read_images = [deserialize_message(raw, Image) for _, raw in by_topic["/stereo/left/image_rect"]]
    assert read_images == images
    ros_image = store.deserialize_cdr(by_topic["/stereo/left/image_rect"][0][1], "sensor_msgs/msg/Image")
    assert ros_image.encoding == "mono8" and ros_image.header.stamp.sec == 100
    np.testing.assert_array_equal(ros_image.data, np.frombuffer(bytes(images[0].data), dtype=np.uint8))


def test_fixed_topic_list_and_existing_directory(ros, tmp_path):
    helper = ros.helper_node()
    pub_a = helper.create_publisher(Float32, "/a", RELIABLE_QOS)
    helper.create_publisher(Float32, "/b", RELIABLE_QOS)
    recorder_node = ros.node(Node, name="recorder")
    recorder = BagRecorder(recorder_node, tmp_path / "bag", topics=["/a"], rescan_period_s=0.1)
    assert ros.spin_until(lambda: "/a" in recorder.counts, timeout_s=10.0)
    ros.spin_for(0.3)
    pub_a.publish(Float32(data=1.0))
    assert ros.spin_until(lambda: recorder.counts["/a"] == 1)
    assert set(recorder.counts) == {"/a"}
    recorder.close()
    with Reader(tmp_path / "bag") as reader:
        assert [c.topic for c in reader.connections] == ["/a"]
    with pytest.raises(Exception, match="exists already"):
        BagRecorder(recorder_node, tmp_path / "bag")


def test_rate_limit_compression_and_metadata(ros, tmp_path):
    from mcap.reader import make_reader

    helper = ros.helper_node()
    fast = helper.create_publisher(Float32, "/fast", RELIABLE_QOS)
    slow = helper.create_publisher(Float32, "/slow", RELIABLE_QOS)
    recorder_node = ros.node(Node, name="recorder")
    bag = tmp_path / "bag"
    recorder = BagRecorder(recorder_node, bag, topics=["/fast", "/slow"], rescan_period_s=0.1,
                           max_rates={"/fa.*": 0.2})
    assert ros.spin_until(lambda: {"/fast", "/slow"} <= set(recorder.counts), timeout_s=10.0)
    ros.spin_for(0.3)
    for value in range(10):
        fast.publish(Float32(data=float(value)))
        slow.publish(Float32(data=float(value)))
    assert ros.spin_until(lambda: recorder.counts["/slow"] == 10 and recorder.throttled["/fast"] == 9)
    assert recorder.counts["/fast"] == 1 and "/slow" not in recorder.throttled  # at most 0.2 Hz: the first one
    recorder.close()
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy"
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == {
        "/fast": 1, "/slow": 10}
    (fast_info,) = [t["topic_metadata"] for t in info["topics_with_message_count"] if t["topic_metadata"]["name"]
                    == "/fast"]
    assert fast_info["type_description_hash"].startswith("RIHS01_")
    assert fast_info["offered_qos_profiles"][0]["reliability"] == "reliable"
    with open(bag / "bag.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}


def test_stamp_lattice_keeps_the_same_stamps_in_every_topic_of_a_group():
    """Pairs at 30 Hz (stamps 0, 33, 66, ... ms) thinned to 10 Hz: the left eye's subscription starts one
    pair before the right's, the right loses one image; both keep the same stamps wherever both have them."""
    lattice = StampLattice(100)  # [ms] here
    stamps = [0, 33, 66, 100, 133, 166, 200, 233]
    kept = {"left": [], "right": []}
    for stamp in stamps:
        for side in ("left", "right"):
            if side == "right" and stamp in (0, 100):  # not subscribed yet at 0 ms, lost in transit at 100 ms
                continue
            if lattice.keep(side, stamp):
                kept[side].append(stamp)
    assert kept == {"left": [0, 100, 200], "right": [200]}  # 33 is bin 0's second stamp: not the right's
    assert not lattice.keep("left", 200)  # once per topic
    assert lattice.keep("other", 200) and not lattice.keep("other", 233)


def test_stamp_lattice_forgets_old_bins():
    lattice = StampLattice(10)
    for stamp in range(0, 10 * (StampLattice.BINS_KEPT + 5), 10):
        assert lattice.keep("a", stamp)
    assert not lattice.keep("b", 0)  # older than the bins remembered: dropped, not re-chosen
    assert lattice.keep("b", 10 * (StampLattice.BINS_KEPT + 4))


def test_compressible_stream_is_written_compressed(tmp_path):
    """A bag of smooth images (like a rendered room without noise) is much smaller than its messages."""
    from gaze_nav.tools.bag_writer import McapBagWriter, qos_dict

    store = get_typestore(Stores.ROS2_JAZZY)
    msgdef, _ = store.generate_msgdef("sensor_msgs/msg/Image", ros_version=2)
    ramp = np.tile(np.arange(320, dtype=np.uint16) % 256, (240, 1)).astype(np.uint8)
    raw = 0
    with McapBagWriter(tmp_path / "bag", flush_period_s=None) as writer:
        channel = writer.add_connection("/img", "sensor_msgs/msg/Image", msgdef, store.hash_rihs01(
            "sensor_msgs/msg/Image"), [qos_dict()])
        from rclpy.serialization import serialize_message

        for i in range(50):
            data = serialize_message(array_to_image(np.roll(ramp, i, axis=1), "mono8"))
            raw += len(data)
            writer.write(channel, i * 10**8, data)
    size = (tmp_path / "bag" / "bag.mcap").stat().st_size
    assert size < raw / 10, (size, raw)
    with Reader(tmp_path / "bag") as reader:  # rosbags reads the zstd chunks too
        assert sum(1 for _ in reader.messages()) == 50
