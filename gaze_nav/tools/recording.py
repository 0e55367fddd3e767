"""Record topics of the ROS graph into a rosbag2 bag (MCAP storage, zstd chunks, metadata version 9).

Pure Python: the container is written by :class:`gaze_nav.tools.bag_writer.McapBagWriter` (the ``mcap``
library; chunks compressed with zstd and written at least every second, so a recording cut short loses
at most the last second and ``gaze-nav-bag-reindex`` repairs it), the message definitions and type
hashes come from the ``rosbags`` Jazzy type store, so ``ros2 bag info`` / ``ros2 bag play`` read the
result on a full ROS install. :class:`BagRecorder` attaches to an existing node: it periodically scans the graph
(``get_topic_names_and_types``), subscribes to every new topic that has a publisher (or only to a fixed
list) with ``raw=True`` — the callback gets the CDR bytes as they came off the wire, so nothing is
deserialized — and writes them with the node clock's receive time, like ``ros2 bag record``.

The subscription QoS matches the publishers: reliable only when every publisher is reliable, transient
local only when every publisher is (so the latched map, path and goal are recorded even when they were
published before the recorder joined). The publishers' QoS is stored as the topic's
``offered_qos_profiles``, so ``ros2 bag play`` re-offers it.
"""

from __future__ import annotations

import importlib
import re
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_typestore

from gaze_nav.tools.bag_writer import BAG_VERSION, FLUSH_PERIOD_S, McapBagWriter, qos_dict

#: Queue depth of every recording subscription (deep enough for a burst of transforms).
RECORD_DEPTH = 100


@dataclass(frozen=True)
class TopicQos:
    """What the recorder subscribes a topic with, derived from its publishers' QoS."""

    reliable: bool
    transient_local: bool

    def profile(self) -> QoSProfile:
        """The subscription profile (keep last, :data:`RECORD_DEPTH`)."""
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=RECORD_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if self.reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local else DurabilityPolicy.VOLATILE,
        )


def qos_for_publishers(profiles: Sequence[QoSProfile]) -> TopicQos:
    """The most demanding subscription QoS that is compatible with all of ``profiles``.

    A reliable subscription does not match a best-effort publisher, nor a transient-local one a
    volatile publisher, so each is asked for only when every publisher offers it. No publishers:
    reliable, volatile (rclpy's default).
    """
    if not profiles:
        return TopicQos(reliable=True, transient_local=False)
    return TopicQos(
        reliable=all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles),
        transient_local=all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles),
    )


def _duration_to_qos_time(duration: Any) -> QosTime:
    nanoseconds = int(duration.nanoseconds)
    if nanoseconds >= 2**63 - 1 or nanoseconds <= 0:  # "infinite"/unset: rosbag2 writes zeros
        return QosTime(sec=0, nsec=0)
    return QosTime(sec=nanoseconds // 10**9, nsec=nanoseconds % 10**9)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy ``QoSProfile`` as a rosbags ``Qos`` (for a topic's ``offered_qos_profiles``)."""
    history = {HistoryPolicy.KEEP_LAST: QosHistory.KEEP_LAST, HistoryPolicy.KEEP_ALL: QosHistory.KEEP_ALL}
    reliability = {ReliabilityPolicy.RELIABLE: QosReliability.RELIABLE,
                   ReliabilityPolicy.BEST_EFFORT: QosReliability.BEST_EFFORT}
    durability = {DurabilityPolicy.TRANSIENT_LOCAL: QosDurability.TRANSIENT_LOCAL,
                  DurabilityPolicy.VOLATILE: QosDurability.VOLATILE}
    liveliness = {LivelinessPolicy.AUTOMATIC: QosLiveliness.AUTOMATIC,
                  LivelinessPolicy.MANUAL_BY_TOPIC: QosLiveliness.MANUAL_BY_TOPIC}
    return Qos(
        history=history.get(profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=reliability.get(profile.reliability, QosReliability.UNKNOWN),
        durability=durability.get(profile.durability, QosDurability.UNKNOWN),
        deadline=_duration_to_qos_time(profile.deadline),
        lifespan=_duration_to_qos_time(profile.lifespan),
        liveliness=liveliness.get(profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_duration_to_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def to_qos_dict(profile: QoSProfile) -> dict[str, Any]:
    """An rclpy ``QoSProfile`` as rosbag2's v9 metadata mapping (see :func:`gaze_nav.tools.bag_writer.qos_dict`)."""
    qos = to_bag_qos(profile)

    def ns(value: QosTime) -> int:
        return value.sec * 10**9 + value.nsec

    return qos_dict(history=qos.history.name.lower(), depth=qos.depth, reliability=qos.reliability.name.lower(),
                    durability=qos.durability.name.lower(), deadline_ns=ns(qos.deadline),
                    lifespan_ns=ns(qos.lifespan), liveliness=qos.liveliness.name.lower(),
                    liveliness_lease_duration_ns=ns(qos.liveliness_lease_duration),
                    avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def message_class(type_name: str) -> type:
    """The Python message class of ``"pkg/msg/Name"`` (e.g. ``sensor_msgs/msg/Image``).

    Raises ``ValueError`` naming the type when it is malformed or its package is not installed.
    """
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"{type_name!r}: expected 'package/msg/Name'")
    package, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"{type_name}: message type not available ({error})") from None


class StampLattice:
    """Thins a group of topics to one message per ``interval_ns`` bin of stamps, on the *same* stamps in
    every topic of the group: the first stamp to arrive in a bin, from any of the group's topics, is the
    bin's, and each topic keeps its message of that stamp (once) and drops the others. So the two images
    of a stereo pair are both kept or both dropped, whichever eye's subscription started first or lost a
    message. Only the newest :attr:`BINS_KEPT` bins are remembered; a message older than those is dropped.
    """

    BINS_KEPT = 64

    def __init__(self, interval_ns: int) -> None:
        self.interval_ns = interval_ns
        self._chosen: dict[int, int] = {}  # bin → its stamp
        self._kept: dict[int, set[str]] = {}  # bin → topics that kept its stamp
        self._floor = None  # bins below this were forgotten

    def keep(self, topic: str, stamp_ns: int) -> bool:
        """Whether ``topic``'s message stamped ``stamp_ns`` is kept."""
        bin_index = stamp_ns // self.interval_ns
        if self._floor is not None and bin_index < self._floor:
            return False
        if self._chosen.setdefault(bin_index, stamp_ns) != stamp_ns:
            return False
        kept = self._kept.setdefault(bin_index, set())
        if topic in kept:
            return False
        kept.add(topic)
        while len(self._chosen) > self.BINS_KEPT:
            oldest = min(self._chosen)
            del self._chosen[oldest], self._kept[oldest]
            self._floor = oldest + 1
        return True


class BagRecorder:
    """Record topics seen by ``node`` into a new MCAP bag at ``path`` (a directory that must not exist).

    Args:
        node: the node whose graph view and subscriptions are used (its executor must spin).
        path: the bag directory to create.
        topics: record only these topic names (subscribed as soon as a publisher appears);
            ``None`` records every topic of the graph.
        exclude: regular expressions; topics matching any of them (``re.fullmatch``) are not recorded.
        rescan_period_s: graph scan period [s].
        compression: chunk compression (``"zstd"``, ``"lz4"`` or ``""``).
        flush_period_s: chunks are written at most this long after their first message [s].
        max_rates: regular expression → rate [Hz]: a topic matching one (``re.fullmatch``, the first
            match counts) keeps one message per ``1/rate`` s bin of its header stamps (of its receive
            times without a header), e.g. ``{"/stereo/.*image_rect": 2.0}``; the topics of one pattern keep
            the same stamps (:class:`StampLattice`). The rest are counted in :attr:`throttled`.

    Call :meth:`close` (or use it as a context manager) to finish the bag; a bag that was not closed
    lacks its summary and ``metadata.yaml`` (``gaze-nav-bag-reindex`` restores both).
    """

    def __init__(
        self,
        node: Node,
        path: str | Path,
        topics: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
        rescan_period_s: float = 1.0,
        compression: str = "zstd",
        flush_period_s: float = FLUSH_PERIOD_S,
        max_rates: Mapping[str, float] | None = None,
    ) -> None:
        self.node = node
        self.path = Path(path)
        self.topics = None if topics is None else set(topics)
        self.exclude = [re.compile(pattern) for pattern in exclude]
        from gaze_nav.tools.bag_reader import header_stamp_ns  # (bag_reader imports this module)

        self._header_stamp_ns = header_stamp_ns
        self.max_rates = []
        for pattern, rate in (max_rates or {}).items():
            if not rate > 0:
                raise ValueError(f"max rate of {pattern!r} must be positive, got {rate}")
            self.max_rates.append((re.compile(pattern), float(rate)))
        self.counts: dict[str, int] = {}
        self.throttled: dict[str, int] = {}  # topic → messages not kept because of its max rate
        self._rate_of: dict[str, int] = {}  # topic → index of its max_rates pattern
        self._lattices: dict[Any, StampLattice] = {}  # pattern index (header stamps) or (index, topic)
        self.skipped: dict[str, str] = {}  # topic → why it is not recorded
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._lock = threading.Lock()
        self._connections: dict[str, Any] = {}
        self._subscriptions: list[Any] = []
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already; a bag is written into a new directory")
        self._writer = McapBagWriter(self.path, compression=compression, flush_period_s=flush_period_s)
        self._closed = False
        self._group = MutuallyExclusiveCallbackGroup()
        self._timer = node.create_timer(rescan_period_s, self.scan, callback_group=self._group)
        self._flush_timer = node.create_timer(flush_period_s / 4.0, self._flush_if_due, callback_group=self._group)
        self.scan()

    # -- discovery --------------------------------------------------------------------------------
    def scan(self) -> list[str]:
        """Subscribe to the topics that appeared since the last scan; returns their names."""
        added = []
        with self._lock:
            if self._closed:
                return added
            for topic, types in self.node.get_topic_names_and_types():
                if topic in self._connections or topic in self.skipped or not self._wanted(topic):
                    continue
                publishers = self.node.get_publishers_info_by_topic(topic)
                if not publishers:  # only subscribers so far: the QoS is unknown, try again later
                    continue
                if len(types) != 1:
                    self._skip(topic, f"published with several types {types}")
                    continue
                self._subscribe(topic, types[0], [info.qos_profile for info in publishers])
                added.append(topic)
        return added

    def _wanted(self, topic: str) -> bool:
        if self.topics is not None and topic not in self.topics:
            return False
        return not any(pattern.fullmatch(topic) for pattern in self.exclude)

    def _skip(self, topic: str, reason: str) -> None:
        self.skipped[topic] = reason
        self.node.get_logger().warn(f"recording: not recording {topic}: {reason}")

    def _subscribe(self, topic: str, type_name: str, offered: Sequence[QoSProfile]) -> None:
        if type_name not in self._typestore.fielddefs:
            self._skip(topic, f"type {type_name} is not in the rosbags Jazzy type store")
            return
        try:
            msg_type = message_class(type_name)
        except ValueError as error:
            self._skip(topic, str(error))
            return
        profile = qos_for_publishers(offered).profile()
        msgdef, _ = self._typestore.generate_msgdef(type_name, ros_version=2)
        self._connections[topic] = self._writer.add_connection(
            topic, type_name, msgdef, type_hash=self._typestore.hash_rihs01(type_name),
            offered_qos_profiles=[to_qos_dict(p) for p in offered])
        self.counts[topic] = 0
        index = next((i for i, (pattern, _) in enumerate(self.max_rates) if pattern.fullmatch(topic)), None)
        if index is not None:
            self._rate_of[topic] = index
            self.throttled[topic] = 0
        self._subscriptions.append(self.node.create_subscription(
            msg_type, topic, lambda data, name=topic: self._write(name, data), profile,
            callback_group=self._group, raw=True))

    # -- writing ----------------------------------------------------------------------------------
    def _write(self, topic: str, data: bytes) -> None:
        stamp_ns = self.node.get_clock().now().nanoseconds
        with self._lock:
            if self._closed:
                return
            index = self._rate_of.get(topic)
            if index is not None and not self._thinned_keep(index, topic, data, stamp_ns):
                self.throttled[topic] += 1
                return
            self._writer.write(self._connections[topic], stamp_ns, data)
            self.counts[topic] += 1

    def _thinned_keep(self, index: int, topic: str, data: bytes, receive_ns: int) -> bool:
        """Whether a message of a rate-limited topic is kept: header stamps on the lattice its pattern's
        topics share, receive times on one of its own."""
        try:
            stamp_ns, key = self._header_stamp_ns(data), index
        except ValueError:
            stamp_ns, key = receive_ns, (index, topic)
        lattice = self._lattices.get(key)
        if lattice is None:
            lattice = self._lattices[key] = StampLattice(int(1e9 / self.max_rates[index][1]))
        return lattice.keep(topic, stamp_ns)

    def _flush_if_due(self) -> None:
        with self._lock:
            if not self._closed:
                self._writer.flush_if_due()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())

    def close(self) -> None:
        """Stop recording and write the bag's metadata. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for timer in (self._timer, self._flush_timer):  # the recorder's own timers, at its end
                timer.cancel()
                self.node.destroy_timer(timer)
            for subscription in self._subscriptions:
                self.node.destroy_subscription(subscription)
            self._subscriptions.clear()
            self._writer.close()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


__all__ = ["BAG_VERSION", "BagRecorder", "StampLattice", "TopicQos", "message_class", "qos_for_publishers",
           "to_bag_qos", "to_qos_dict"]
