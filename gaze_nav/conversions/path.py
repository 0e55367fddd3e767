"""``nav_msgs/Path`` <-> numpy arrays, as a message and in its serialized (CDR) form.

A Path is a header and a sequence of ``PoseStamped``, each with its own header: rclpy builds and reads it
as one Python object per field (on an idle core 0.7 ms to build 40 poses, 0.3 ms to serialize them and
0.6–0.8 ms to read them back). The planner's path is on the critical path of every iteration, so the
planner publishes it serialized (``Publisher.publish`` takes the bytes of a message) and the gaze node
subscribes to it raw (``create_subscription(..., raw=True)``): :meth:`PathArrays.serialize` and
:func:`deserialize_path` write and read the bytes directly, a few struct calls per pose.

The format is what ``rclpy.serialization.serialize_message`` writes: the 4-byte encapsulation header
(CDR, little endian: ``00 01 00 00``, what rmw_fastrtps writes on a little-endian machine), then the
fields in order, each primitive aligned to its size from the end of the header; a string is a uint32
length (with the NUL), its bytes and the NUL; a sequence a uint32 count and its elements. Padding is
written as zeros (rclpy leaves whatever its buffer held), so compare messages, not bytes.

Message types only (``nav_msgs``, ``geometry_msgs``, ``std_msgs``); no rclpy.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import Header

from gaze_nav.conversions.time import ns_to_sec_nanosec, ns_to_stamp, stamp_to_ns

__all__ = ["PathArrays", "deserialize_path", "path_arrays_from_msg"]

_NS = 1_000_000_000
_LITTLE = b"\x00\x01"  # CDR_LE


@dataclass(frozen=True, eq=False)
class PathArrays:
    """A ``nav_msgs/Path``'s content.

    Attributes:
        frame_id: the path's ``header.frame_id``.
        stamp_ns: its ``header.stamp`` [ns].
        pose_frame_ids: (N,) each pose's ``header.frame_id``.
        pose_stamps_ns: (N,) int64 each pose's ``header.stamp`` [ns].
        positions: (N, 3) float64 x, y, z [m].
        orientations: (N, 4) float64 quaternions x, y, z, w.
    """

    frame_id: str
    stamp_ns: int
    pose_frame_ids: tuple[str, ...]
    pose_stamps_ns: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray

    @classmethod
    def in_frame(cls, frame_id: str, stamp_ns: int, pose_stamps_ns: np.ndarray, positions: np.ndarray,
                 orientations: np.ndarray) -> PathArrays:
        """A path whose poses are all in ``frame_id``; ``ValueError`` for a negative stamp or arrays whose
        lengths differ."""
        stamps = np.asarray(pose_stamps_ns, dtype=np.int64).reshape(-1)
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        orientations = np.asarray(orientations, dtype=np.float64).reshape(-1, 4)
        if not len(stamps) == len(positions) == len(orientations):
            raise ValueError(f"a path of {len(stamps)} stamps, {len(positions)} positions and "
                             f"{len(orientations)} orientations")
        if stamp_ns < 0 or (len(stamps) and int(stamps.min()) < 0):
            raise ValueError("a negative time cannot be a ROS stamp")
        return cls(frame_id, int(stamp_ns), (frame_id,) * len(stamps), stamps, positions, orientations)

    def __len__(self) -> int:
        return len(self.pose_stamps_ns)

    def yaws(self) -> np.ndarray:
        """(N,) each pose's yaw about z [rad] (from its quaternion)."""
        x, y, z, w = self.orientations.T
        return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def tail(self, first: int) -> PathArrays:
        """The same path from pose ``first`` on (its header kept)."""
        return PathArrays(self.frame_id, self.stamp_ns, self.pose_frame_ids[first:], self.pose_stamps_ns[first:],
                          self.positions[first:], self.orientations[first:])

    def with_header(self, frame_id: str, stamp_ns: int) -> PathArrays:
        """The same poses under another header."""
        return PathArrays(frame_id, int(stamp_ns), self.pose_frame_ids, self.pose_stamps_ns, self.positions,
                          self.orientations)

    def to_msg(self) -> Path:
        """The ``nav_msgs/Path``."""
        msg = Path(header=Header(stamp=ns_to_stamp(self.stamp_ns), frame_id=self.frame_id))
        for frame, stamp, p, q in zip(self.pose_frame_ids, self.pose_stamps_ns.tolist(), self.positions.tolist(),
                                      self.orientations.tolist(), strict=True):
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = ns_to_stamp(stamp), frame
            position, orientation = pose.pose.position, pose.pose.orientation
            position.x, position.y, position.z = p
            orientation.x, orientation.y, orientation.z, orientation.w = q
            msg.poses.append(pose)
        return msg

    def serialize(self) -> bytes:
        """The serialized message (little-endian CDR), as ``Publisher.publish`` takes it."""
        parts = [_LITTLE, b"\x00\x00"]
        offset = _put_header(parts, 0, self.stamp_ns, self.frame_id)
        parts.append(struct.pack("<I", len(self)))
        offset += 4
        frames: dict[str, bytes] = {}
        values = np.concatenate([self.positions, self.orientations], axis=1).astype("<f8", copy=False)
        for frame, stamp, row in zip(self.pose_frame_ids, self.pose_stamps_ns.tolist(), values, strict=True):
            text = frames.get(frame)
            if text is None:
                text = frames[frame] = _string(frame)
            sec, nanosec = ns_to_sec_nanosec(stamp)
            parts += (struct.pack("<iI", sec, nanosec), text)
            offset += 8 + len(text)
            pad = -offset % 8
            parts += (b"\x00" * pad, row.tobytes())
            offset += pad + 56
        return b"".join(parts)


def path_arrays_from_msg(msg: Path) -> PathArrays:
    """The arrays of a ``nav_msgs/Path`` message."""
    poses = msg.poses
    return PathArrays(
        msg.header.frame_id, stamp_to_ns(msg.header.stamp), tuple(p.header.frame_id for p in poses),
        np.array([stamp_to_ns(p.header.stamp) for p in poses], dtype=np.int64),
        np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in poses],
                 dtype=np.float64).reshape(-1, 3),
        np.array([(p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w)
                  for p in poses], dtype=np.float64).reshape(-1, 4),
    )


def deserialize_path(data: bytes) -> PathArrays:
    """The arrays of a serialized ``nav_msgs/Path`` (what a ``raw=True`` subscription receives).

    Raises:
        ValueError: naming the problem (not little-endian CDR, a truncated message, a string without its
            NUL or not UTF-8).
    """
    view = memoryview(data)
    if len(view) < 4 or bytes(view[:2]) != _LITTLE:
        raise ValueError(f"not a little-endian CDR message (encapsulation {bytes(view[:4]).hex() or 'missing'})")
    body = view[4:]
    try:
        stamp_ns, frame_id, offset = _get_header(body, 0)
        offset += -offset % 4
        (count,) = struct.unpack_from("<I", body, offset)
        offset += 4
        if count * 64 > len(body) - offset:  # every pose takes at least 64 bytes
            raise ValueError(f"{count} poses cannot fit in {len(body) - offset} bytes")
        frames, stamps = [], np.empty(count, dtype=np.int64)
        values = np.empty((count, 7), dtype=np.float64)
        doubles = struct.Struct("<7d")
        for i in range(count):
            stamps[i], frame, offset = _get_header(body, offset)
            frames.append(frame)
            offset += -offset % 8
            values[i] = doubles.unpack_from(body, offset)
            offset += 56
    except struct.error as error:
        raise ValueError(f"truncated Path message: {error}") from None
    return PathArrays(frame_id, stamp_ns, tuple(frames), stamps, values[:, :3], values[:, 3:])


def _string(text: str) -> bytes:
    """A CDR string: uint32 length (with the NUL), the UTF-8 bytes, the NUL."""
    raw = text.encode() + b"\x00"
    return struct.pack("<I", len(raw)) + raw


def _put_header(parts: list[bytes], offset: int, stamp_ns: int, frame_id: str) -> int:
    """Append a ``std_msgs/Header`` at ``offset`` (4-aligned); returns the offset after it, 4-aligned."""
    sec, nanosec = ns_to_sec_nanosec(stamp_ns)
    text = _string(frame_id)
    offset += 8 + len(text)
    pad = -offset % 4
    parts += (struct.pack("<iI", sec, nanosec), text, b"\x00" * pad)
    return offset + pad


def _get_header(body: memoryview, offset: int) -> tuple[int, str, int]:
    """Read a ``std_msgs/Header`` at ``offset`` (aligned to 4 first): ``(stamp_ns, frame_id, offset after it)``."""
    offset += -offset % 4
    sec, nanosec, length = struct.unpack_from("<iII", body, offset)
    offset += 12
    end = offset + length
    if length < 1 or end > len(body) or body[end - 1] != 0:
        raise ValueError(f"a string of {length} bytes without its NUL at byte {offset}")
    try:
        text = bytes(body[offset:end - 1]).decode()
    except UnicodeDecodeError as error:
        raise ValueError(f"a frame_id that is not UTF-8: {error}") from None
    return sec * _NS + nanosec, text, end
