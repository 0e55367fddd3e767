"""numpy <-> ``sensor_msgs/Image`` (the wheels have no cv_bridge).

Supported encodings: mono8, mono16, bgr8, rgb8, 32FC1. Rows may be padded (``step`` larger than
``width * bytes per pixel``); ``is_bigendian`` is honoured for multi-byte encodings.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import Image
from std_msgs.msg import Header

#: encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "mono8": (np.dtype(np.uint8), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "bgr8": (np.dtype(np.uint8), 3),
    "rgb8": (np.dtype(np.uint8), 3),
    "32FC1": (np.dtype(np.float32), 1),
}


def _layout(encoding: str) -> tuple[np.dtype, int]:
    try:
        return ENCODINGS[encoding]
    except KeyError:
        raise ValueError(
            f"unsupported image encoding {encoding!r} (supported: {', '.join(ENCODINGS)})"
        ) from None


def image_to_array(msg: Image) -> np.ndarray:
    """Pixels of an Image: (H, W) for one channel, (H, W, 3) for bgr8/rgb8 (channel order kept).

    Raises ``ValueError`` naming an unsupported encoding, a ``step`` too small for the width, or a
    ``data`` length that does not match ``step * height``.
    """
    dtype, channels = _layout(msg.encoding)
    row_bytes = msg.width * channels * dtype.itemsize
    if msg.width == 0 or msg.height == 0:
        raise ValueError(f"empty image {msg.width}x{msg.height}")
    if msg.step < row_bytes:
        raise ValueError(f"image step {msg.step} < width {msg.width} x {channels * dtype.itemsize} bytes")
    if len(msg.data) != msg.step * msg.height:
        raise ValueError(
            f"image data has {len(msg.data)} bytes, expected step x height = {msg.step} x {msg.height}"
        )
    buffer = np.frombuffer(memoryview(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)
    rows = np.ascontiguousarray(buffer[:, :row_bytes])
    order = ">" if msg.is_bigendian else "<"
    pixels = rows.view(dtype.newbyteorder(order)).astype(dtype, copy=False)
    shape = (msg.height, msg.width, channels) if channels > 1 else (msg.height, msg.width)
    return pixels.reshape(shape)


def array_to_image(array: np.ndarray, encoding: str, header: Header | None = None) -> Image:
    """An unpadded little-endian Image of ``encoding`` from an array of the matching shape."""
    dtype, channels = _layout(encoding)
    array = np.asarray(array)
    expected_ndim = 3 if channels > 1 else 2
    if array.ndim != expected_ndim or (channels > 1 and array.shape[2] != channels):
        raise ValueError(f"array of shape {array.shape} does not fit encoding {encoding!r}")
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = False
    msg.step = msg.width * channels * dtype.itemsize
    msg.data = np.ascontiguousarray(array, dtype=dtype.newbyteorder("<")).tobytes()
    return msg
