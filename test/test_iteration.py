"""The iteration clock end to end: one iteration = ``iteration_period_s`` of camera time, the map's.

A lockstep run of the whole graph (5 Hz mock camera, 1 s iterations) records the clouds and transforms
the occupancy node received and the maps it published. Then the same clouds and transforms go into a
fresh occupancy node twice: replayed straight into its callbacks, and live-like, published over DDS
while it spins. All three give the same maps at the same stamps: the clock runs on message time.
"""

from __future__ import annotations

import os
from typing import Any

import pytest
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2

from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.nodes.occupancy_node import CLOUD_QOS, OccupancyNode
from gaze_nav.ros.qos import LATCHED_QUEUE_QOS, TRANSFORM_QOS
from gaze_nav.tools.lockstep import LockstepGraph, LockstepSettings

ITERATIONS = 12
SECOND_NS = 1_000_000_000


@pytest.fixture(scope="module")
def lockstep_run() -> dict[str, Any]:
    """12 iterations of the active strategy; what the occupancy node received and published."""
    settings = LockstepSettings(strategy="active", seed=0, domain_id=int(os.environ["ROS_DOMAIN_ID"]),
                                stage_timeout_s=30.0)
    with LockstepGraph(settings) as graph:
        probe = graph.probe.node
        clouds: list[PointCloud2] = []
        transforms: list[TransformStamped] = []
        grids: list[OccupancyGrid] = []
        probe.create_subscription(PointCloud2, "/stereo/points", clouds.append, CLOUD_QOS)
        probe.create_subscription(TransformStamped, "/kobian_bridge/transforms", transforms.append, TRANSFORM_QOS)
        probe.create_subscription(OccupancyGrid, "/occupancy/grid", grids.append, LATCHED_QUEUE_QOS)
        records = graph.run(ITERATIONS)
        integrated = graph.counters("occupancy_node")["clouds_integrated"]
        graph._spin_until(lambda: len(clouds) == integrated and len(grids) == ITERATIONS, "the probe's copies")
        counters = graph.counters("occupancy_node")
        gaze = graph.counters("gaze_node")
    return {"records": records, "clouds": clouds, "transforms": transforms, "grids": grids,
            "counters": counters, "gaze": gaze}


def test_an_iteration_integrates_the_pairs_of_its_period_and_its_last_pair_stamps_the_map(lockstep_run) -> None:
    records, grids = lockstep_run["records"], lockstep_run["grids"]
    assert [r.pairs for r in records] == [1] + [5] * (ITERATIONS - 1)  # 5 Hz x 1 s; the first at once
    stamps = [r.stamp_ns for r in records]
    assert [b - a for a, b in zip(stamps, stamps[1:])] == [SECOND_NS] * (ITERATIONS - 1)
    assert [stamp_to_ns(g.header.stamp) for g in grids] == stamps  # one map per iteration, its last pair's
    counters = lockstep_run["counters"]
    assert (counters["clouds_integrated"], counters["iterations"], counters["clouds_dropped"]) == (56, 12, 0)
    assert lockstep_run["gaze"]["iterations"] == ITERATIONS


def test_the_gaze_decides_at_iterations_3_7_11(lockstep_run) -> None:
    records = lockstep_run["records"]
    assert [r.index for r in records if r.gaze_target is not None] == [3, 7, 11]
    assert lockstep_run["gaze"]["decisions"] == 3


def _replay(node: OccupancyNode, clouds: list[PointCloud2], transforms: list[TransformStamped],
            deliver_transform: Any, deliver_cloud: Any) -> None:
    """Each cloud after the transforms stamped up to its stamp, as the bridge sends them."""
    pending = sorted(transforms, key=lambda t: stamp_to_ns(t.header.stamp))
    for cloud in clouds:
        stamp = stamp_to_ns(cloud.header.stamp)
        while pending and stamp_to_ns(pending[0].header.stamp) <= stamp:
            deliver_transform(pending.pop(0))
        deliver_cloud(cloud)


def _same_maps(grids: list[OccupancyGrid], reference: list[OccupancyGrid]) -> None:
    assert [stamp_to_ns(g.header.stamp) for g in grids] == [stamp_to_ns(g.header.stamp) for g in reference]
    for grid, expected in zip(grids, reference, strict=True):
        assert bytes(grid.data) == bytes(expected.data)  # cell for cell


def test_the_same_maps_replayed_into_the_callbacks(ros: Any, lockstep_run) -> None:
    node = ros.node(OccupancyNode)
    published: list[OccupancyGrid] = []
    original = node.grid_pub.publish
    node.grid_pub.publish = lambda msg: (published.append(msg), original(msg))
    callbacks = {s.topic_name: s.callback for s in node.subscriptions}
    _replay(node, lockstep_run["clouds"], lockstep_run["transforms"], callbacks["/kobian_bridge/transforms"],
            callbacks["/stereo/points"])
    assert node.health.snapshot()["clouds_integrated"] == 56 and node.clock.iterations == ITERATIONS
    _same_maps(published, lockstep_run["grids"])


def test_the_same_maps_live_like_over_dds(ros: Any, lockstep_run) -> None:
    node = ros.node(OccupancyNode)
    grids: list[OccupancyGrid] = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QUEUE_QOS)
    transform_pub = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    cloud_pub = ros.publisher("/stereo/points", PointCloud2, CLOUD_QOS)
    assert ros.spin_until(lambda: transform_pub.get_subscription_count() >= 1
                          and cloud_pub.get_subscription_count() >= 1 and node.grid_pub.get_subscription_count() >= 1)

    def transform(msg: TransformStamped) -> None:
        before = node.listener.received
        transform_pub.publish(msg)
        assert ros.spin_until(lambda: node.listener.received > before)

    def cloud(msg: PointCloud2) -> None:
        snapshot = node.health.snapshot()
        before = snapshot["clouds_integrated"] + snapshot["clouds_dropped"]
        cloud_pub.publish(msg)
        assert ros.spin_until(lambda: node.health.snapshot()["clouds_integrated"]
                              + node.health.snapshot()["clouds_dropped"] > before)

    _replay(node, lockstep_run["clouds"], lockstep_run["transforms"], transform, cloud)
    assert ros.spin_until(lambda: len(grids) == ITERATIONS)
    assert node.health.snapshot()["clouds_integrated"] == 56
    _same_maps(grids, lockstep_run["grids"])
