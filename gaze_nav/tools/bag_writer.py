"""Write a rosbag2 bag (MCAP storage, zstd-compressed chunks, metadata version 9) without rosbag2.

The container is written with the ``mcap`` library, laid out the way rosbag2's MCAP storage plugin
writes it on Jazzy: profile ``ros2``, one schema per message type (encoding ``ros2msg``, the
concatenated message definitions), one channel per topic (message encoding ``cdr``, channel metadata
``offered_qos_profiles`` (YAML) and ``topic_type_hash`` (RIHS01)), a ``rosbag2`` metadata record with
the serialized bag metadata, and ``metadata.yaml`` beside the file with ``ros_distro: jazzy``. So
``ros2 bag info`` / ``ros2 bag play``, the ``mcap`` CLI, rosbags and this package's
:mod:`gaze_nav.tools.bag_reader` all read it.

Chunks are compressed with zstd (rosbag2's ``zstd_fast``/``zstd_small`` presets write the same) and
finished at the latest :data:`FLUSH_PERIOD_S` after their first message (:meth:`McapBagWriter.flush_if_due`,
called on every write and by the recorder's timer), then written and, by default, ``fsync``-ed: a
recording cut short (SIGKILL, power loss) loses at most the last flush period.
:mod:`gaze_nav.tools.bag_reindex` turns such a file back into a complete bag.

Pure Python, no rclpy: the message definitions and type hashes come from the caller (the recorder
takes them from rosbags' Jazzy type store).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as _McapWriter

#: rosbag2 metadata version written (Jazzy's ``ros2 bag`` reads versions up to 9).
BAG_VERSION = 9

#: ``ros_distro`` written into ``metadata.yaml`` (the message definitions are Jazzy's).
ROS_DISTRO = "jazzy"

#: Uncompressed bytes after which a chunk is finished even before its flush period [B].
CHUNK_SIZE = 4 * 1024 * 1024

#: A chunk is written at most this long after its first message [s] (the loss bound of a crash).
FLUSH_PERIOD_S = 1.0

#: Chunk compressions understood by ``compression=`` (``""``: none).
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}

#: Library string in the MCAP header.
LIBRARY = "gaze_nav bag_writer (mcap python)"


@dataclass
class TopicInfo:
    """One topic of a bag: what ``metadata.yaml`` lists in ``topics_with_message_count``.

    ``offered_qos_profiles`` is the list of QoS mappings of the v9 metadata (see :func:`qos_dict`);
    ``type_description_hash`` is the type's RIHS01 hash (``RIHS01_<hex>``, may be empty).
    """

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]]
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0

    def metadata(self) -> dict[str, Any]:
        """The ``topics_with_message_count`` entry."""
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": self.offered_qos_profiles,
                "type_description_hash": self.type_description_hash,
            },
            "message_count": self.message_count,
        }


def qos_dict(
    history: str = "keep_last",
    depth: int = 10,
    reliability: str = "reliable",
    durability: str = "volatile",
    deadline_ns: int = 0,
    lifespan_ns: int = 0,
    liveliness: str = "automatic",
    liveliness_lease_duration_ns: int = 0,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2's v9 metadata writes it (durations [ns], 0 = unset)."""

    def duration(nanoseconds: int) -> dict[str, int]:
        return {"sec": int(nanoseconds) // 10**9, "nsec": int(nanoseconds) % 10**9}

    return {
        "history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
        "deadline": duration(deadline_ns), "lifespan": duration(lifespan_ns), "liveliness": liveliness,
        "liveliness_lease_duration": duration(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def dump_qos_profiles(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The channel metadata ``offered_qos_profiles``: the v9 list as YAML text."""
    return yaml.safe_dump([dict(p) for p in profiles], default_flow_style=False, sort_keys=False).strip()


def load_qos_profiles(text: str) -> list[dict[str, Any]]:
    """Inverse of :func:`dump_qos_profiles` (also accepts an empty string: no profiles)."""
    loaded = yaml.safe_load(text) if text else []
    return [dict(p) for p in loaded] if isinstance(loaded, list) else []


def bag_metadata(
    relative_path: str,
    topics: Sequence[TopicInfo],
    start_ns: int,
    end_ns: int,
    ros_distro: str = ROS_DISTRO,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a one-file MCAP bag (times [ns] of the first/last message;
    with no message, both are 0)."""
    count = sum(t.message_count for t in topics)
    if count == 0:
        start_ns = end_ns = 0
    duration = max(0, int(end_ns) - int(start_ns))
    return {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": count,
        "topics_with_message_count": [t.metadata() for t in topics],
        "compression_format": "",  # chunk compression is the storage's, as with rosbag2's zstd presets
        "compression_mode": "",
        "relative_file_paths": [relative_path],
        "files": [{"path": relative_path, "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def write_metadata_yaml(bag_dir: Path, information: Mapping[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, then rename); returns its path."""
    path = Path(bag_dir) / "metadata.yaml"
    temporary = path.with_suffix(".yaml.tmp")
    temporary.write_text(yaml.safe_dump({"rosbag2_bagfile_information": dict(information)},
                                        default_flow_style=False, sort_keys=False), encoding="utf-8")
    temporary.replace(path)
    return path


class McapBagWriter:
    """A new rosbag2 MCAP bag directory ``path`` (must not exist) open for writing.

    Args:
        path: the bag directory to create; the file is ``path/<name>.mcap``.
        compression: chunk compression, a key of :data:`COMPRESSIONS` (default zstd).
        chunk_size: uncompressed bytes after which a chunk is finished [B].
        flush_period_s: a chunk is written at most this long after its first message [s]
            (checked on each :meth:`write` and :meth:`flush_if_due`); ``None``: only by size.
        fsync: ``os.fsync`` after each flush (survives a power loss, not only a killed process).
        clock: monotonic clock [s] for the flush period (tests pass a fake one).
        file_name: the MCAP file's name in ``path`` (default ``<name>.mcap``).
        exist_ok: write into an existing directory (the reindexer does); the file must still be new.

    :attr:`relative_path` is the file name ``metadata.yaml`` lists (the reindexer writes a temporary
    file and renames it, so it sets the final name before :meth:`close`).

    Not thread-safe: the caller serializes calls (the recorder holds its lock).
    """

    def __init__(
        self,
        path: str | Path,
        compression: str = "zstd",
        chunk_size: int = CHUNK_SIZE,
        flush_period_s: float | None = FLUSH_PERIOD_S,
        fsync: bool = True,
        clock: Callable[[], float] = time.monotonic,
        file_name: str | None = None,
        exist_ok: bool = False,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression {compression!r}: expected one of {sorted(COMPRESSIONS)}")
        if flush_period_s is not None and not flush_period_s > 0:
            raise ValueError(f"flush_period_s must be positive or None, got {flush_period_s}")
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=exist_ok)  # FileExistsError: rosbag2 writes a new directory
        self.file_path = self.path / (file_name or f"{self.path.name}.mcap")
        self.relative_path = self.file_path.name
        self.compression = compression
        self.flush_period_s = flush_period_s
        self.fsync = fsync
        self._clock = clock
        self._stream = open(self.file_path, "xb")  # closed in close()
        self._mcap = _McapWriter(self._stream, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self.topics: dict[int, TopicInfo] = {}  # channel id → topic
        self._pending_since: float | None = None  # clock time of the first message not yet flushed
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.flushes = 0
        self.closed = False

    # -- connections ----------------------------------------------------------------------------
    def add_connection(
        self,
        topic: str,
        type_name: str,
        msgdef: str,
        type_hash: str = "",
        offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
        serialization_format: str = "cdr",
    ) -> int:
        """Register ``topic`` of ``type_name`` (``pkg/msg/Name``) with its message definition text
        ``msgdef`` (ros2msg); returns the channel id to :meth:`write` with."""
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            encoding = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
            schema_id = self._schemas[type_name] = self._mcap.register_schema(
                type_name, encoding, msgdef.encode("utf-8"))
        profiles = [dict(p) for p in offered_qos_profiles]
        metadata = {"offered_qos_profiles": dump_qos_profiles(profiles)}
        if type_hash:
            metadata["topic_type_hash"] = type_hash
        channel_id = self._mcap.register_channel(topic, serialization_format, schema_id, metadata)
        self.topics[channel_id] = TopicInfo(topic, type_name, profiles, type_hash, serialization_format)
        return channel_id

    # -- messages -------------------------------------------------------------------------------
    def write(self, channel_id: int, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message of channel ``channel_id``, received at ``log_time_ns`` [ns]."""
        info = self.topics[channel_id]
        log_time_ns = int(log_time_ns)
        self._mcap.add_message(channel_id, log_time=log_time_ns, data=bytes(data), publish_time=log_time_ns,
                               sequence=info.message_count)
        info.message_count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)
        if self._pending_since is None:
            self._pending_since = self._clock()
        self.flush_if_due()

    def flush_if_due(self) -> bool:
        """Flush when the oldest unwritten message is :attr:`flush_period_s` old; returns whether it did.

        The recorder calls this also from a timer of a quarter period and flushes at three quarters
        of the period, so a message reaches the file at most one period after it arrived.
        """
        if self._pending_since is None or self.flush_period_s is None or self.closed:
            return False
        if self._clock() - self._pending_since < 0.75 * self.flush_period_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Finish the chunk in progress and write it (and ``fsync`` when enabled)."""
        if self.closed:
            return
        self._mcap.flush()
        if self.fsync:
            os.fsync(self._stream.fileno())
        self._pending_since = None
        self.flushes += 1

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.message_count for t in self.topics.values())

    # -- closing --------------------------------------------------------------------------------
    def information(self) -> dict[str, Any]:
        """The bag's ``rosbag2_bagfile_information`` as of now."""
        return bag_metadata(self.relative_path, list(self.topics.values()), self.start_ns or 0, self.end_ns or 0)

    def close(self) -> None:
        """Write the summary (indexes, statistics, the ``rosbag2`` metadata record) and
        ``metadata.yaml``. Idempotent."""
        if self.closed:
            return
        information = self.information()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            information, default_flow_style=False, sort_keys=False)})
        self._mcap.finish()
        self._stream.flush()
        if self.fsync:
            os.fsync(self._stream.fileno())
        self._stream.close()
        self.closed = True
        write_metadata_yaml(self.path, information)

    def abort(self) -> None:
        """Close the file as it is (no summary, no ``metadata.yaml``). Idempotent."""
        if not self.closed:
            self.closed = True
            self._stream.close()

    def __enter__(self) -> McapBagWriter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


__all__ = [
    "BAG_VERSION", "CHUNK_SIZE", "COMPRESSIONS", "FLUSH_PERIOD_S", "McapBagWriter", "ROS_DISTRO", "TopicInfo",
    "bag_metadata", "dump_qos_profiles", "load_qos_profiles", "qos_dict", "write_metadata_yaml",
]
