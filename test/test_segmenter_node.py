"""
segmenter_node on real PointCloud2 messages.

In this process (organized and unorganized, with and without RGB, bad input), and as a process over
DDS.
"""

import json

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from dds import spin_until, start_node, stop  # noqa: E402
from modal_servo.core.params import dump_yaml  # noqa: E402
from modal_servo.msgs.pointcloud import decode_xyz, encode_xyz, encode_xyzrgb  # noqa: E402
from test_segment import OBJECT, scene  # noqa: E402

VALUES = {"crop.min": [-0.35, -0.35, -0.1], "crop.max": [0.35, 0.35, 0.3],
          "cluster.tolerance": 0.012}


@pytest.fixture(scope="module")
def segmenter():
    from modal_servo.ros.segmenter_node import SegmenterNode

    context = rclpy.Context()
    rclpy.init(context=context)
    node = SegmenterNode(context=context,
                         parameter_overrides=[Parameter(k, value=v) for k, v in VALUES.items()])
    node.out, node.status = [], []
    node.points_pub.publish = node.out.append
    node.status_pub.publish = lambda m: node.status.append(json.loads(m.data))
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def object_share(points, labels, found):
    """Precision and recall of `found` (k, 3) against the labelled scene (nearest points)."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(points).query(found)
    picked = np.zeros(len(labels), bool)
    picked[i[d < 1e-5]] = True
    truth = labels == OBJECT
    return (picked & truth).sum() / max(len(found), 1), (picked & truth).sum() / truth.sum()


def organized(points, width):
    """Make a height x width organized cloud (row-major) with NaN holes, as a depth camera does."""
    grid = np.full((int(np.ceil(len(points) / width)) * width, 3), np.nan, np.float32)
    grid[: len(points)] = points
    msg = encode_xyz(grid, "camera")
    msg.height, msg.width = len(grid) // width, width
    msg.row_step = 12 * width
    return msg


def test_unorganized_rgb_and_organized_clouds_give_the_object(segmenter):
    points, rgb, labels = scene(0)
    for msg in (encode_xyzrgb(points, rgb, "camera"), organized(points, 640)):
        segmenter._on_raw(msg)
        out, _ = decode_xyz(segmenter.out[-1])
        precision, recall = object_share(points.astype(np.float32), labels, out)
        assert precision >= 0.95 and recall >= 0.95, (precision, recall, segmenter.status[-1])
        assert segmenter.out[-1].header.frame_id == "camera"
        assert segmenter.status[-1]["problem"] == ""


def test_bad_input_gives_an_empty_cloud_and_says_why(segmenter):
    nan = encode_xyz(np.full((50, 3), np.nan), "camera")
    no_z = PointCloud2(height=1, width=2, point_step=8, row_step=16, data=bytes(16),
                       fields=[PointField(name=a, offset=4 * i, datatype=7, count=1)
                               for i, a in enumerate("xy")])
    empty = encode_xyz(np.zeros((0, 3)), "camera")
    for msg, why in ((nan, "no finite points"), (no_z, "missing field(s) z"),
                     (empty, "zero points")):
        segmenter._on_raw(msg)
        assert segmenter.out[-1].width == 0 and why in segmenter.status[-1]["problem"]


def test_segmenter_over_dds(ros, tmp_path):
    node, executor = ros
    params = tmp_path / "segmenter.yaml"
    params.write_text(dump_yaml(VALUES, node_name="segmenter"))
    proc = start_node("modal_servo.ros.segmenter_node", "--ros-args", "--params-file", str(params))
    got, status = [], []
    pub = node.create_publisher(PointCloud2, "raw_points", 10)
    subs = [node.create_subscription(PointCloud2, "points", got.append, qos_profile_sensor_data),
            node.create_subscription(String, "/segmenter/status", status.append, 10)]
    points, rgb, labels = scene(1, tilt_deg=10.0)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 30)
        for _ in range(20):
            pub.publish(encode_xyzrgb(points, rgb, "camera"))
            if spin_until(executor, lambda: got, 0.5):
                break
        assert got, "no segmented cloud came back: " + (proc.stdout.read() if proc.poll() else "")
    finally:
        stop(proc)
        for s in subs:
            node.destroy_subscription(s)
        node.destroy_publisher(pub)
    precision, recall = object_share(points.astype(np.float32), labels, decode_xyz(got[-1])[0])
    assert precision >= 0.95 and recall >= 0.95


def test_the_shipped_segmenter_yaml_holds_every_parameter_and_only_those():
    from modal_servo.core.params import SEGMENTER_DEFAULTS, config_dir, load_yaml

    values = load_yaml(config_dir() / "segmenter.yaml", node_name="segmenter")
    assert set(values) == set(SEGMENTER_DEFAULTS)
    for name, default in SEGMENTER_DEFAULTS.items():
        assert type(values[name]) is type(default), name


def test_a_runtime_parameter_change_applies_whole_or_is_refused_naming_it(segmenter):
    results = segmenter.set_parameters([Parameter("voxel.size", value=0.005)])
    assert results[0].successful and segmenter.params.voxel_size == 0.005
    results = segmenter.set_parameters_atomically([
        Parameter("crop.min", value=[0.5, 0.5, 0.5]), Parameter("cluster.select", value="near")])
    assert not results.successful and segmenter.params.crop_min == tuple(VALUES["crop.min"])
    results = segmenter.set_parameters([Parameter("cluster.select", value="nearest")])
    assert results[0].successful and segmenter.params.cluster_select == "nearest"
    assert not segmenter.set_parameters([Parameter("frames.source", value="tf")])[0].successful
    for name, value in (("plane.max_tilt", 120.0), ("cluster.near_point", [500.0, 0.0, 0.0])):
        result = segmenter.set_parameters([Parameter(name, value=value)])[0]  # out of range
        assert not result.successful and name in result.reason, result.reason
    # over the parameter service (ros2 param set) an array arrives as array.array
    wire = Parameter.from_parameter_msg(Parameter("crop.min", value=[-0.5, -0.5, -0.5])
                                        .to_parameter_msg())
    assert segmenter.set_parameters([wire])[0].successful
    assert segmenter.params.crop_min == (-0.5, -0.5, -0.5)
    assert segmenter.values["crop.min"] == [-0.5, -0.5, -0.5]
    segmenter.set_parameters([Parameter("voxel.size", value=0.0),
                              Parameter("cluster.select", value="largest"),
                              Parameter("crop.min", value=list(VALUES["crop.min"]))])
