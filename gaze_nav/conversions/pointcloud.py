"""numpy <-> ``sensor_msgs/PointCloud2`` (the wheels have no sensor_msgs_py).

Reading honours each field's datatype and offset, ``point_step`` padding, ``row_step`` padding,
``is_bigendian`` and organized clouds (``height > 1``); it validates the layout before touching the
buffer, so a malformed cloud raises ``ValueError`` naming the problem instead of reading garbage.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

#: PointField datatype -> numpy dtype (native order; byte order applied per cloud).
_DATATYPES = {
    PointField.INT8: np.dtype(np.int8),
    PointField.UINT8: np.dtype(np.uint8),
    PointField.INT16: np.dtype(np.int16),
    PointField.UINT16: np.dtype(np.uint16),
    PointField.INT32: np.dtype(np.int32),
    PointField.UINT32: np.dtype(np.uint32),
    PointField.FLOAT32: np.dtype(np.float32),
    PointField.FLOAT64: np.dtype(np.float64),
}
_DATATYPE_OF = {dtype: code for code, dtype in _DATATYPES.items()}


def _structured_dtype(msg: PointCloud2, names: Sequence[str]) -> np.dtype:
    """A numpy structured dtype reading ``names`` out of one point of ``msg``."""
    fields = {f.name: f for f in msg.fields}
    order = ">" if msg.is_bigendian else "<"
    formats, offsets = [], []
    for name in names:
        field = fields.get(name)
        if field is None:
            have = ", ".join(f.name for f in msg.fields) or "none"
            raise ValueError(f"PointCloud2 has no field {name!r} (fields: {have})")
        dtype = _DATATYPES.get(field.datatype)
        if dtype is None:
            raise ValueError(f"PointCloud2 field {name!r} has unknown datatype {field.datatype}")
        if field.count != 1:
            raise ValueError(f"PointCloud2 field {name!r} has count {field.count}; only 1 is supported")
        if field.offset + dtype.itemsize > msg.point_step:
            raise ValueError(
                f"PointCloud2 field {name!r} (offset {field.offset}, {dtype.itemsize} bytes) "
                f"overruns point_step {msg.point_step}"
            )
        formats.append(dtype.newbyteorder(order))
        offsets.append(field.offset)
    return np.dtype({"names": list(names), "formats": formats, "offsets": offsets,
                     "itemsize": msg.point_step})


def _check_layout(msg: PointCloud2) -> None:
    if msg.point_step <= 0:
        raise ValueError(f"PointCloud2 point_step {msg.point_step} must be > 0")
    if msg.height * msg.width == 0:
        return
    if msg.row_step < msg.width * msg.point_step:
        raise ValueError(
            f"PointCloud2 row_step {msg.row_step} < width {msg.width} x point_step {msg.point_step}"
        )
    expected = msg.row_step * msg.height
    if len(msg.data) != expected:
        raise ValueError(
            f"PointCloud2 data has {len(msg.data)} bytes, expected row_step x height = "
            f"{msg.row_step} x {msg.height} = {expected}"
        )


def read_fields(msg: PointCloud2, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Columns ``names`` of a cloud as 1-D arrays of length ``height * width``, native byte order.

    Raises ``ValueError`` for a missing field, an unknown datatype, or a ``data`` length that does not
    match ``row_step * height``.
    """
    dtype = _structured_dtype(msg, names)
    _check_layout(msg)
    count = msg.height * msg.width
    if count == 0:
        return {name: np.empty(0, dtype=dtype.fields[name][0].newbyteorder("=")) for name in names}
    buffer = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    rows = buffer.reshape(msg.height, msg.row_step)[:, : msg.width * msg.point_step]
    points = np.ascontiguousarray(rows).view(dtype).reshape(count)
    return {name: points[name].astype(points.dtype.fields[name][0].newbyteorder("="), copy=True)
            for name in names}


def read_xyz(msg: PointCloud2, skip_nans: bool = True) -> np.ndarray:
    """Points (N,3) float32 from fields x, y, z; rows with NaN/inf dropped when ``skip_nans``."""
    fields = {f.name: f for f in msg.fields}
    x, y, z = (fields.get(n) for n in "xyz")
    if (
        x is not None and y is not None and z is not None
        and all(f.datatype == PointField.FLOAT32 and f.count == 1 for f in (x, y, z))
        and y.offset == x.offset + 4 and z.offset == x.offset + 8 and x.offset + 12 <= msg.point_step
    ):
        # Fast path (the common layout): one strided float32 view, no per-field copies.
        _check_layout(msg)
        buffer = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
        rows = buffer.reshape(msg.height, msg.row_step)[:, : msg.width * msg.point_step] if msg.height else buffer
        packed = rows.reshape(-1) if rows.flags.c_contiguous else np.ascontiguousarray(rows).reshape(-1)
        view = np.ndarray(
            shape=(msg.height * msg.width, 3), dtype=">f4" if msg.is_bigendian else "<f4", buffer=packed,
            offset=x.offset, strides=(msg.point_step, 4),
        ) if msg.height * msg.width else np.empty((0, 3), np.float32)
        xyz = view.astype(np.float32)
    else:
        columns = read_fields(msg, ("x", "y", "z"))
        xyz = np.stack([columns["x"], columns["y"], columns["z"]], axis=1).astype(np.float32, copy=False)
    if skip_nans:
        # One pass over a summed column: NaN and inf propagate through the sum (and an overflowing sum
        # of huge coordinates is dropped too, which is what a sensor point of 1e38 m deserves).
        xyz = xyz[np.isfinite(xyz.sum(axis=1))]
    return xyz


def make_cloud(header: Header, columns: Mapping[str, np.ndarray], height: int = 1) -> PointCloud2:
    """A little-endian, unpadded PointCloud2 from equally long 1-D columns (packed in given order).

    With ``height > 1`` the cloud is organized as ``height`` rows of ``N / height`` points.
    """
    if not columns:
        raise ValueError("a PointCloud2 needs at least one field")
    arrays = {name: np.asarray(values).reshape(-1) for name, values in columns.items()}
    lengths = {len(values) for values in arrays.values()}
    if len(lengths) != 1:
        raise ValueError(f"PointCloud2 columns differ in length: {sorted(lengths)}")
    count = lengths.pop()
    if height < 1 or count % height:
        raise ValueError(f"{count} points cannot form {height} rows")
    fields, formats, offset = [], [], 0
    for name, values in arrays.items():
        dtype = values.dtype.newbyteorder("=")
        if dtype not in _DATATYPE_OF:
            raise ValueError(f"column {name!r} has unsupported dtype {values.dtype}")
        fields.append(PointField(name=name, offset=offset, datatype=_DATATYPE_OF[dtype], count=1))
        formats.append(dtype.newbyteorder("<"))
        offset += dtype.itemsize
    packed = np.empty(count, dtype=np.dtype({"names": list(arrays), "formats": formats}))
    for name, values in arrays.items():
        packed[name] = values
    floats = [values for values in arrays.values() if values.dtype.kind == "f"]
    msg = PointCloud2()
    msg.header = header
    msg.height = height
    msg.width = count // height
    msg.fields = fields
    msg.is_bigendian = False
    msg.point_step = offset
    msg.row_step = offset * msg.width
    msg.data = packed.tobytes()
    msg.is_dense = bool(all(np.isfinite(values).all() for values in floats))
    return msg


def make_xyz_cloud(header: Header, xyz: np.ndarray) -> PointCloud2:
    """An unorganized x, y, z float32 cloud from points (N,3)."""
    xyz = np.ascontiguousarray(np.asarray(xyz, dtype=np.float32).reshape(-1, 3))
    msg = PointCloud2()
    msg.header = header
    msg.height = 1
    msg.width = len(xyz)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate("xyz")]
    msg.is_bigendian = False
    msg.point_step = 12
    msg.row_step = 12 * len(xyz)
    msg.data = xyz.astype("<f4", copy=False).tobytes()
    msg.is_dense = bool(np.isfinite(xyz).all())
    return msg
