"""Read a recorded rosbag2 bag (MCAP or SQLite3 storage) into typed ROS messages, time-ordered.

Reads the bags of :mod:`gaze_nav.tools.recording` (zstd-compressed MCAP chunks), older uncompressed
ones and ``ros2 bag record``'s. A bag cut short (no ``metadata.yaml``) is refused with the hint to run
``gaze-nav-bag-reindex`` on it.

Pure Python through the ``rosbags`` library for the container; each message's CDR bytes are
deserialized by rclpy (``rclpy.serialization.deserialize_message``) into the same Python message
classes the nodes use, so the project's conversions (``gaze_nav.conversions``) apply unchanged.

Only the topics asked for are deserialized. Large topics (camera images) can be thinned before
deserializing with :meth:`BagReader.nearest_by_header_stamp`, which reads the header stamp straight
from the CDR bytes (:func:`header_stamp_ns`) and keeps one message per wanted stamp.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader

from gaze_nav.tools.recording import message_class

#: A raw-message filter: ``(topic, log_time_ns, cdr_bytes) -> keep?``.
RawFilter = Callable[[str, int, bytes], bool]

_CDR_LITTLE_ENDIAN = (0x00, 0x01)  # the first two bytes of the encapsulation header: CDR_LE
_CDR_BIG_ENDIAN = (0x00, 0x00)  # CDR_BE


@dataclass(frozen=True)
class BagMessage:
    """One deserialized message: ``topic``, ``type_name`` (``pkg/msg/Name``), ``log_time_ns`` (when
    the recorder received it [ns]) and ``msg`` (the rclpy message object)."""

    topic: str
    type_name: str
    log_time_ns: int
    msg: Any


def header_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp [ns] of the ``std_msgs/Header`` that starts a CDR-serialized message, read from the bytes.

    Valid for every message whose first field is a Header (Image, PointCloud2, OccupancyGrid,
    PoseStamped, ...): after the 4-byte encapsulation header come ``int32 sec`` and ``uint32 nanosec``.
    Raises ``ValueError`` for a buffer too short or an unknown encapsulation.
    """
    raw = bytes(data[:12])
    if len(raw) < 12:
        raise ValueError(f"CDR buffer of {len(raw)} bytes is too short for a header stamp")
    kind = (raw[0], raw[1])
    if kind == _CDR_LITTLE_ENDIAN:
        sec, nanosec = struct.unpack_from("<iI", raw, 4)
    elif kind == _CDR_BIG_ENDIAN:
        sec, nanosec = struct.unpack_from(">iI", raw, 4)
    else:
        raise ValueError(f"unknown CDR encapsulation {raw[0]:#04x} {raw[1]:#04x}")
    return sec * 1_000_000_000 + nanosec


class BagReader:
    """A rosbag2 bag directory opened for reading (use as a context manager or call :meth:`close`).

    Args:
        path: the bag directory (with ``metadata.yaml``).

    Raises ``ValueError`` when ``path`` is not a readable bag.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except Exception as error:  # rosbags raises several types for a missing or broken bag
            hint = ""
            if self.path.is_dir() and any(self.path.glob("*.mcap")):
                hint = f"; a recording cut short is repaired with: gaze-nav-bag-reindex {self.path}"
            raise ValueError(f"{self.path}: not a readable rosbag2 bag ({error}){hint}") from error
        self._classes: dict[str, type] = {}

    # -- metadata -----------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, str]:
        """Topic name → message type name (``pkg/msg/Name``) of every topic in the bag."""
        return {c.topic: c.msgtype for c in self._reader.connections}

    @property
    def message_counts(self) -> dict[str, int]:
        """Topic name → number of messages in the bag."""
        counts: dict[str, int] = {}
        for connection in self._reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
        return counts

    @property
    def start_time_ns(self) -> int:
        """Log time [ns] of the first message."""
        return int(self._reader.start_time)

    @property
    def end_time_ns(self) -> int:
        """Log time [ns] just after the last message."""
        return int(self._reader.end_time)

    # -- reading ------------------------------------------------------------------------------
    def deserialize(self, type_name: str, data: bytes | memoryview) -> Any:
        """The rclpy message of type ``type_name`` from its CDR bytes (ValueError if it cannot)."""
        cls = self._classes.get(type_name)
        if cls is None:
            cls = self._classes[type_name] = message_class(type_name)
        try:
            return deserialize_message(bytes(data), cls)
        except Exception as error:  # rclpy raises a bare RuntimeError-like type for bad CDR
            raise ValueError(f"cannot deserialize a {type_name}: {error}") from error

    def _connections(self, topics: Collection[str] | None) -> list[Any]:
        connections = list(self._reader.connections)
        if topics is None:
            return connections
        return [c for c in connections if c.topic in topics]

    def raw_messages(
        self,
        topics: Collection[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
        where: RawFilter | None = None,
    ) -> list[tuple[str, str, int, bytes]]:
        """``(topic, type_name, log_time_ns, cdr_bytes)`` of the matching messages, time-ordered.

        ``topics`` None means all topics (an empty collection: none); ``start_ns`` inclusive and
        ``stop_ns`` exclusive bound the log time; ``where`` filters on the raw bytes before anything
        is kept. Ties in log time keep the order in the file.
        """
        connections = self._connections(topics)
        if not connections:
            return []
        kept = []
        for connection, log_ns, data in self._reader.messages(connections, start=start_ns, stop=stop_ns):
            if where is None or where(connection.topic, log_ns, data):
                kept.append((connection.topic, connection.msgtype, int(log_ns), bytes(data)))
        kept.sort(key=lambda item: item[2])  # stable: file order on ties
        return kept

    def messages(
        self,
        topics: Collection[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
        where: RawFilter | None = None,
    ) -> list[BagMessage]:
        """The matching messages deserialized, time-ordered (see :meth:`raw_messages`)."""
        return [BagMessage(topic, type_name, log_ns, self.deserialize(type_name, data))
                for topic, type_name, log_ns, data in self.raw_messages(topics, start_ns, stop_ns, where)]

    def read(self, topics: Iterable[str]) -> dict[str, list[BagMessage]]:
        """Topic → its messages, time-ordered; every topic asked for has an entry (empty if absent)."""
        wanted = list(topics)
        result: dict[str, list[BagMessage]] = {topic: [] for topic in wanted}
        for message in self.messages(set(wanted)):
            result[message.topic].append(message)
        return result

    def nearest_by_header_stamp(
        self, topic: str, stamps_ns: Sequence[int], max_offset_ns: int | None = None
    ) -> list[BagMessage | None]:
        """For each wanted stamp, the message of ``topic`` whose header stamp is nearest to it.

        One pass over the topic; only the chosen messages are deserialized (the first in the bag
        wins a tie). An entry is None when the topic is empty or the nearest stamp is farther than
        ``max_offset_ns``. The topic's type must start with a ``std_msgs/Header``.
        """
        wanted = [int(s) for s in stamps_ns]
        best: list[tuple[int, str, int, bytes] | None] = [None] * len(wanted)
        for connection, log_ns, data in self._reader.messages(self._connections({topic})):
            stamp = header_stamp_ns(data)
            for i, target in enumerate(wanted):
                offset = abs(stamp - target)
                current = best[i]
                if current is None or offset < current[0]:
                    best[i] = (offset, connection.msgtype, int(log_ns), bytes(data))
        result: list[BagMessage | None] = []
        for entry in best:
            if entry is None or (max_offset_ns is not None and entry[0] > max_offset_ns):
                result.append(None)
            else:
                _, type_name, log_ns, data = entry
                result.append(BagMessage(topic, type_name, log_ns, self.deserialize(type_name, data)))
        return result

    # -- lifetime -----------------------------------------------------------------------------
    def close(self) -> None:
        """Close the bag. Idempotent."""
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None:
            reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def read_bag(path: str | Path, topics: Iterable[str]) -> dict[str, list[BagMessage]]:
    """Topic → its messages (time-ordered) of a bag: :meth:`BagReader.read` in one call."""
    with BagReader(path) as reader:
        return reader.read(topics)


__all__ = ["BagMessage", "BagReader", "RawFilter", "header_stamp_ns", "read_bag"]
