"""PointCloud2 decoding against clouds built field by field (no DDS)."""

import struct
from types import SimpleNamespace

import numpy as np
import pytest

from modal_servo.msgs.pointcloud import FLOAT32, FLOAT64, UINT32, decode_xyz


def field(name, offset, datatype, count=1):
    return SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count)


def cloud_msg(points, layout="xyz32", big=False, organized=None, pad=0, dense=True):
    """Build a PointCloud2-like message byte by byte with struct (independent of the decoder)."""
    e = ">" if big else "<"
    pts = np.asarray(points, float)
    if layout == "xyz32":
        fields, step, pack = (
            [field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32)],
            12,
            lambda p: struct.pack(e + "3f", *p),
        )
    elif layout == "xyz64_rgb":  # doubles, then packed rgb, then padding
        fields = [
            field("x", 0, FLOAT64),
            field("y", 8, FLOAT64),
            field("z", 16, FLOAT64),
            field("rgb", 24, UINT32),
        ]
        step, pack = 32, lambda p: struct.pack(e + "3dI4x", *p, 0x00FF8800)
    elif layout == "rgb_first":  # rgb before xyz, intensity after, odd point_step
        fields = [
            field("rgb", 0, UINT32),
            field("x", 4, FLOAT32),
            field("y", 8, FLOAT32),
            field("z", 12, FLOAT32),
            field("intensity", 16, FLOAT32),
        ]
        step, pack = 21, lambda p: struct.pack(e + "I3ff1x", 7, *p, 0.5)
    elif layout == "count3":  # normals with count 3 between the coordinates
        fields = [
            field("x", 0, FLOAT32),
            field("normal", 4, FLOAT32, 3),
            field("y", 16, FLOAT32),
            field("z", 20, FLOAT32),
        ]
        step, pack = 24, lambda p: struct.pack(e + "f3fff", p[0], 0.0, 0.0, 1.0, p[1], p[2])
    h, w = organized if organized else (1, len(pts))
    row = [b"".join(pack(p) for p in pts[r * w:][:w]) + b"\0" * pad for r in range(h)]
    return SimpleNamespace(
        height=h,
        width=w,
        fields=fields,
        is_bigendian=big,
        point_step=step,
        row_step=w * step + pad,
        data=b"".join(row),
        is_dense=dense,
    )


@pytest.fixture()
def points():
    return np.random.default_rng(3).uniform(-1, 1, (24, 3))


@pytest.mark.parametrize("layout", ["xyz32", "xyz64_rgb", "rgb_first", "count3"])
@pytest.mark.parametrize("big", [False, True])
def test_layouts_and_endianness(points, layout, big):
    out, problem = decode_xyz(cloud_msg(points, layout, big=big))
    assert problem == ""
    tol = 1e-6 if layout != "xyz64_rgb" else 0
    np.testing.assert_allclose(out, points, atol=tol)


def test_organized_cloud_with_row_padding_and_nan_holes(points):
    pts = points.copy()
    pts[[2, 7, 11]] = np.nan
    msg = cloud_msg(pts, organized=(4, 6), pad=5, dense=True)  # NaNs although marked dense
    flat, problem = decode_xyz(msg)
    assert problem == "" and len(flat) == 21
    np.testing.assert_allclose(flat, points[np.isfinite(pts).all(1)], atol=1e-6)
    grid, _ = decode_xyz(msg, organized=True)
    assert grid.shape == (4, 6, 3) and np.isnan(grid[0, 2]).all()
    np.testing.assert_allclose(grid[3, 5], points[23], atol=1e-6)


@pytest.mark.parametrize("layout", ["xyz32", "count3", "rgb_first"])
def test_organized_cloud_without_row_padding_keeps_its_holes(points, layout):
    """A depth camera's plain float32 layout: (h, w, 3) in pixel order, NaN where no depth."""
    pts = points.copy()
    pts[[0, 9, 23]] = np.nan
    grid, problem = decode_xyz(cloud_msg(pts, layout, organized=(4, 6)), organized=True)
    assert problem == "" and grid.shape == (4, 6, 3) and grid.dtype == np.float64
    np.testing.assert_allclose(grid.reshape(-1, 3), pts, atol=1e-6)  # NaN where pts is


@pytest.mark.parametrize("layout", ["xyz32", "count3"])
def test_non_finite_points_leave_a_plain_cloud_in_order(points, layout):
    """x, y, z adjoining or not: a NaN or inf in any coordinate drops that point alone."""
    pts = points.copy()
    pts[3, 0], pts[8, 1], pts[15, 2], pts[20, 1] = np.nan, np.inf, -np.inf, np.nan
    flat, problem = decode_xyz(cloud_msg(pts, layout))
    assert problem == "" and flat.dtype == np.float64
    np.testing.assert_allclose(flat, points[np.isfinite(pts).all(1)], atol=1e-6)


@pytest.mark.parametrize("layout", ["xyz32", "count3", "xyz64_rgb"])
def test_float32_points_are_the_clouds_own_values(points, layout):
    """dtype=float32 (servo_node): the float64 decode's values; a view of the data if finite."""
    msg = cloud_msg(points, layout)
    single, _ = decode_xyz(msg, dtype=np.float32)
    double, _ = decode_xyz(msg)
    assert single.dtype == np.float32 and single.shape == double.shape
    np.testing.assert_array_equal(single.astype(np.float64), double.astype(np.float32))
    view = np.shares_memory(single, np.frombuffer(msg.data, np.uint8))
    assert view == (layout == "xyz32")  # float32 x, y, z adjoining: no copy
    pts = points.copy()
    pts[5] = np.nan
    holed, _ = decode_xyz(cloud_msg(pts, layout), dtype=np.float32)
    assert len(holed) == len(points) - 1 and holed.dtype == np.float32


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda m: setattr(m, "fields", m.fields[:2]), "missing field"),
        (lambda m: setattr(m.fields[0], "datatype", UINT32), "datatype"),
        (lambda m: setattr(m, "point_step", 8), "does not fit"),
        (lambda m: setattr(m, "row_step", 5), "row_step"),
        (lambda m: setattr(m, "data", m.data[:-7]), "bytes"),
        (lambda m: setattr(m, "width", 0), "zero points"),
        (lambda m: (setattr(m, "width", 10_000_000), setattr(m, "height", 10)), "declares"),
        (lambda m: setattr(m, "data", struct.pack("<3f", np.nan, 0, 0) * 24), "no finite"),
    ],
)
def test_bad_messages_name_the_problem(points, mutate, match):
    msg = cloud_msg(points)
    mutate(msg)
    out, problem = decode_xyz(msg)
    assert match in problem and out.shape == (0, 3)


def test_not_a_cloud():
    out, problem = decode_xyz(object())
    assert "not a PointCloud2" in problem and len(out) == 0
