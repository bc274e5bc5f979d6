"""
sensor_msgs/PointCloud2 <-> numpy without rclpy (works on any object with the message's fields).

decode_xyz handles what real drivers send: row_step padding, organized clouds, NaNs in clouds
marked dense, big-endian data, fields with count > 1, xyz float32 or float64 mixed with other
fields (packed rgb, intensity, ...). It never raises on a bad message: it returns a problem string.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# sensor_msgs/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
_SIZES = {INT8: 1, UINT8: 1, INT16: 2, UINT16: 2, INT32: 4, UINT32: 4, FLOAT32: 4, FLOAT64: 8}
_FLOATS = {FLOAT32: "f4", FLOAT64: "f8"}
MAX_POINTS = 20_000_000  # refuse clouds declaring more points than this


def decode_xyz(msg, organized: bool = False, dtype=np.float64):
    """
    -> (points, problem).

    points: (l, 3) with non-finite points dropped, or (h, w, 3) with NaNs kept when
    organized=True; problem: '' or a message naming the bad field. dtype: the points' (float64,
    or float32: a float32 cloud's own values with no conversion, a view of the message's data
    where x, y, z adjoin and every point is finite).
    """
    layout, problem = _layout(msg)
    if problem:
        return np.empty((0, 3), dtype), problem
    if layout.plain_float32():
        return _decode_organized(layout, dtype) if organized else _decode_plain(layout, dtype)
    points, problem = _decode_general(layout, organized)
    return points.astype(dtype, copy=False), problem


@dataclass(frozen=True)
class _Layout:
    """A PointCloud2's checked layout: sizes, the x, y, z fields and the data buffer."""

    height: int
    width: int
    point_step: int
    row_step: int
    fields: dict  # name -> PointField
    buf: object  # the data, bytes-like
    endian: str  # '<' or '>'
    offsets: list  # x, y, z byte offsets in a point
    needed: int  # bytes the header says the data holds

    def plain_float32(self) -> bool:
        """Return whether x, y, z are aligned little-endian float32 with no row padding."""
        return (
            self.row_step == self.width * self.point_step
            and self.point_step % 4 == 0
            and self.endian == "<"
            and all(
                self.fields[a].datatype == FLOAT32 and int(self.fields[a].offset) % 4 == 0
                for a in "xyz"
            )
        )


def _layout(msg) -> tuple:
    """Return (_Layout, '') of a PointCloud2, or (None, a problem naming the bad field)."""
    try:
        height, width = int(msg.height), int(msg.width)
        point_step, row_step = int(msg.point_step), int(msg.row_step)
        data = msg.data
        fields = {f.name: f for f in msg.fields}
    except (AttributeError, TypeError, ValueError) as exc:
        return None, f"not a PointCloud2: {exc}"
    if height < 0 or width < 0:
        return None, f"negative height/width ({height} x {width})"
    n = height * width
    if n == 0:
        return None, "cloud has zero points (height or width is 0)"
    if n > MAX_POINTS:
        return None, (
            f"cloud declares {n} points (height {height} x width {width}), more than {MAX_POINTS}"
        )
    missing = [a for a in "xyz" if a not in fields]
    if missing:
        return None, (
            f"missing field(s) {', '.join(missing)} (has: {', '.join(fields) or 'none'})"
        )
    if point_step <= 0:
        return None, f"point_step is {point_step}"
    for a in "xyz":
        f = fields[a]
        if f.datatype not in _FLOATS:
            return None, (
                f"field '{a}' has datatype {f.datatype}, expected FLOAT32 (7) or FLOAT64 (8)"
            )
        if f.offset < 0 or f.offset + _SIZES[f.datatype] > point_step:
            return None, f"field '{a}' (offset {f.offset}) does not fit in point_step {point_step}"
    if row_step < width * point_step:
        return None, (
            f"row_step {row_step} is less than width * point_step = {width * point_step}"
        )
    buf = memoryview(data).cast("B") if not isinstance(data, (bytes, bytearray)) else data
    needed = (height - 1) * row_step + width * point_step
    if len(buf) < needed:
        return None, (
            f"data has {len(buf)} bytes, header needs {needed} (height {height}, row_step "
            f"{row_step})"
        )
    endian = ">" if bool(msg.is_bigendian) else "<"
    offsets = [int(fields[a].offset) for a in "xyz"]
    layout = _Layout(height, width, point_step, row_step, fields, buf, endian, offsets, needed)
    return layout, ""


def _float32_table(layout: _Layout) -> tuple[np.ndarray, list]:
    """(n, point_step / 4) float32 view of a plain cloud's data, and the x, y, z columns."""
    n, step = layout.height * layout.width, layout.point_step // 4
    table = np.frombuffer(layout.buf, dtype="<f4", count=n * step).reshape(n, step)
    return table, [o // 4 for o in layout.offsets]


def _xyz_columns(table: np.ndarray, c: list) -> np.ndarray:
    """(n, 3) x, y, z of a float32 table: a view where they adjoin, else a gather."""
    return table[:, c[0]:c[0] + 3] if c == [c[0], c[0] + 1, c[0] + 2] else table[:, c]


def _decode_plain(layout: _Layout, dtype):
    """Little-endian float32 xyz, no row padding: finite test on a view, one gather of points."""
    table, c = _float32_table(layout)
    finite = finite_rows(_xyz_columns(table, c))
    if not finite.any():
        return np.empty((0, 3), dtype), "cloud has no finite points"
    # the finite points' rows copied whole (compress: 2.3x faster than a boolean index of
    # point_step-byte records at 640x480)
    kept = table if finite.all() else table.compress(finite, axis=0)
    return _xyz_columns(kept, c).astype(dtype, copy=False), ""


def finite_rows(points: np.ndarray) -> np.ndarray:
    """
    (n,) mask of the points (n, 3) whose x, y and z are all finite.

    NaN and inf propagate into x + y + z, taken in one BLAS pass (a view's columns too): 10-20x
    faster than np.isfinite(points).all(axis=1) at 640x480.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        return np.isfinite(points @ np.ones(3, points.dtype))


def _decode_organized(layout: _Layout, dtype):
    """Little-endian float32 xyz, no row padding: (h, w, 3), NaNs kept, one conversion."""
    xyz = _xyz_columns(*_float32_table(layout))
    return xyz.astype(dtype, copy=False).reshape(layout.height, layout.width, 3), ""


def _decode_general(layout: _Layout, organized: bool):
    """Any float32/float64 layout, byte order and row padding, through a structured dtype."""
    height, width, fields = layout.height, layout.width, layout.fields
    dtype = np.dtype(
        {
            "names": list("xyz"),
            "formats": [layout.endian + _FLOATS[fields[a].datatype] for a in "xyz"],
            "offsets": layout.offsets,
            "itemsize": layout.point_step,
        }
    )
    raw = np.frombuffer(layout.buf, dtype=np.uint8, count=layout.needed)
    row_bytes = width * layout.point_step
    if layout.row_step == row_bytes:
        rows = raw
    else:  # drop the padding at the end of each row
        size = height * layout.row_step
        padded = np.frombuffer(layout.buf, dtype=np.uint8, count=min(len(layout.buf), size))
        padded = np.concatenate([padded, np.zeros(size - len(padded), np.uint8)])
        rows = np.ascontiguousarray(padded.reshape(height, layout.row_step)[:, :row_bytes])
    rec = (
        rows.view(dtype).reshape(height, width) if rows.size else np.empty((height, width), dtype)
    )
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=-1).astype(np.float64)
    if organized:
        return pts, ""
    pts = pts.reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(pts).all(axis=1)
    pts = pts[finite]
    if len(pts) == 0:
        return np.empty((0, 3)), "cloud has no finite points"
    return pts, ""


def encode_xyz(points, frame_id: str = "", stamp=None, msg_type=None, shape=None):
    """
    (l, 3) -> PointCloud2 with x, y, z FLOAT32 fields, height 1 (or shape: (height, width)).

    msg_type: the message class (sensor_msgs.msg.PointCloud2); imported lazily so the core stays
    ROS-free. shape: a depth image's layout, height rows of width points (height x width = l).
    """
    if msg_type is None:
        from sensor_msgs.msg import PointCloud2 as msg_type  # noqa: N813
    from sensor_msgs.msg import PointField

    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    msg = msg_type()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.height, msg.width = shape or (1, len(pts))
    if msg.height * msg.width != len(pts):
        raise ValueError(f"shape {shape} does not hold {len(pts)} points")
    msg.fields = [
        PointField(name=a, offset=4 * i, datatype=FLOAT32, count=1) for i, a in enumerate("xyz")
    ]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * msg.width
    msg.is_dense = bool(np.isfinite(pts).all())
    msg.data = pts.tobytes()
    return msg


def decode_rgb(msg) -> np.ndarray | None:
    """
    Return (height * width, 3) colours in [0, 1] from a packed `rgb`/`rgba` field, or None.

    The packed field (FLOAT32 or UINT32, as PCL writes it) holds B, G, R(, A) bytes in
    little-endian order; rows follow row_step. Call after decode_xyz has accepted the message.
    """
    fields = {f.name: f for f in msg.fields}
    f = fields.get("rgb") or fields.get("rgba")
    if f is None or f.datatype not in (FLOAT32, UINT32) or f.offset + 4 > msg.point_step:
        return None
    height, width = int(msg.height), int(msg.width)
    step, row = int(msg.point_step), int(msg.row_step)
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if len(buf) < (height - 1) * row + width * step:
        return None
    starts = (np.arange(height)[:, None] * row + np.arange(width)[None] * step + f.offset).ravel()
    bgr = buf[starts[:, None] + np.arange(3)[None]]  # (n, 3) B, G, R bytes
    if bool(msg.is_bigendian):
        bgr = buf[starts[:, None] + np.arange(3, 0, -1)[None]]
    return bgr[:, ::-1].astype(float) / 255.0


def encode_xyzrgb(points, rgb, frame_id: str = "", stamp=None, msg_type=None):
    """(l, 3) points and (l, 3) colours in [0, 1] -> PointCloud2 with x, y, z and packed rgb."""
    if msg_type is None:
        from sensor_msgs.msg import PointCloud2 as msg_type  # noqa: N813
    from sensor_msgs.msg import PointField

    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    table = np.zeros(len(pts), dtype=[("xyz", "<f4", 3), ("rgb", "u1", 4)])
    table["xyz"] = pts
    table["rgb"][:, :3] = np.clip(np.round(np.asarray(rgb)[:, ::-1] * 255), 0, 255)  # B, G, R
    msg = msg_type()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.height, msg.width = 1, len(pts)
    msg.fields = [PointField(name=a, offset=4 * i, datatype=FLOAT32, count=1)
                  for i, a in enumerate("xyz")]
    msg.fields.append(PointField(name="rgb", offset=12, datatype=FLOAT32, count=1))
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 16, 16 * len(pts)
    msg.is_dense = bool(np.isfinite(pts).all())
    msg.data = table.tobytes()
    return msg
