"""
segmenter_node: the camera's raw PointCloud2 in, the object's points out.

The segmentation is core/perception/segment.py.

Subscribes `raw_points` (organized or not, XYZ with optional packed rgb/rgba) and publishes the
object's points on `points`, in the input's frame with the input's stamp, for servo_node. An empty
result is published as an empty cloud (servo_node then holds still) and `~/status` (JSON) says why.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data as SENSOR
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from ..core.model.frames import pose_from_xyzquat, transform_points
from ..core.params import SEGMENTER_DEFAULTS, SEGMENTER_PARAMETERS, validate_segmenter
from ..core.perception.segment import SegmentParams, segment
from ..msgs.messages import stamp_ns
from ..msgs.pointcloud import decode_rgb, decode_xyz, encode_xyz, finite_rows
from .params import declare, from_ros
from .run import run_node
from .tf_lookup import tf_lookup

FIELDS = {  # ROS name -> SegmentParams field (core/params/schema.py SEGMENTER_PARAMETERS)
    "crop.min": "crop_min", "crop.max": "crop_max", "voxel.size": "voxel_size",
    "plane.enabled": "plane_enabled", "plane.threshold": "plane_threshold",
    "plane.max_tilt": "plane_max_tilt", "plane.min_fraction": "plane_min_fraction",
    "plane.iterations": "plane_iterations", "colour.enabled": "colour_enabled",
    "colour.hue_min": "hue_min", "colour.hue_max": "hue_max",
    "colour.saturation_min": "saturation_min", "colour.value_min": "value_min",
    "cluster.tolerance": "cluster_tolerance", "cluster.min_points": "cluster_min_points",
    "cluster.select": "cluster_select", "cluster.near_point": "near_point",
}  # frames.*: servo_node's parameters, read by the node itself


class SegmenterNode(Node):
    def __init__(self, transform_lookup=None, **node_options):
        super().__init__("segmenter", **node_options)
        # ConfigError naming a bad parameter
        self.values = validate_segmenter(declare(self, SEGMENTER_PARAMETERS))
        self.params = segment_params(self.values)
        self.camera_to_base = pose_from_xyzquat(self.values["frames.camera_to_base"])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.lookup = None
        if self.values["frames.source"] == "tf":
            self.lookup = transform_lookup or tf_lookup(self, self.values["frames.tf_timeout"])
        self.create_subscription(PointCloud2, "raw_points", self._on_raw, SENSOR)
        self.points_pub = self.create_publisher(PointCloud2, "points", SENSOR)
        self.status_pub = self.create_publisher(String, "~/status", 10)

    def _on_set_parameters(self, params):
        """Take a runtime change whole once the new values validate, or refuse it whole."""
        from rcl_interfaces.msg import SetParametersResult

        values = dict(self.values)
        for p in params:
            if p.name not in SEGMENTER_DEFAULTS:
                return SetParametersResult(successful=False, reason=f"unknown parameter {p.name}")
            if p.name.startswith("frames."):
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} is fixed once the node runs")
            values[p.name] = from_ros(p.value, SEGMENTER_DEFAULTS[p.name])  # array.array: list
        try:
            values = validate_segmenter(values)
            new = segment_params(values)
        except (TypeError, ValueError) as exc:  # ConfigError is a ValueError
            return SetParametersResult(successful=False, reason=str(exc))
        self.values, self.params = values, new
        return SetParametersResult(successful=True)

    def _on_raw(self, msg: PointCloud2):
        t0 = time.perf_counter()
        expected = self.values["frames.camera_frame"]
        problem, kept = "", np.empty((0, 3))
        if expected and msg.header.frame_id != expected:
            problem = f"frame_id '{msg.header.frame_id}' is not frames.camera_frame '{expected}'"
        else:
            grid, problem = decode_xyz(msg, organized=True)
        counts = {}
        if not problem:
            points = grid.reshape(-1, 3)
            finite = finite_rows(points)
            rgb = decode_rgb(msg)
            to_base, problem = self._to_base(msg)
            problem = problem or ("" if finite.any() else "cloud has no finite points")
            if not problem:
                if not finite.all():  # compress: 4x faster than a boolean index at 640x480
                    points = points.compress(finite, axis=0)
                    rgb = None if rgb is None else rgb.compress(finite, axis=0)
                result = segment(transform_points(to_base, points), self.params, rgb)
                kept = points[result.indices]
                problem, counts = result.problem, result.counts
        self.points_pub.publish(encode_xyz(kept, msg.header.frame_id, msg.header.stamp))
        status = {"points_in": int(msg.height * msg.width), "points_out": len(kept),
                  "stages": counts, "problem": problem,
                  "ms": round(1e3 * (time.perf_counter() - t0), 2)}
        self.status_pub.publish(String(data=json.dumps(status)))
        if problem:
            self.get_logger().warning(f"no object: {problem}", throttle_duration_sec=2.0)

    def _to_base(self, msg) -> tuple:
        if self.lookup is None:
            return self.camera_to_base, ""
        try:
            return self.lookup(self.values["frames.base_frame"], msg.header.frame_id,
                               stamp_ns(msg.header)), ""
        except LookupError as exc:
            return None, f"camera -> base: {exc}"


def segment_params(values: dict) -> SegmentParams:
    """Build the SegmentParams of the flat segmenter values; ValueError names a bad one."""
    return SegmentParams(**{field: tuple(values[name]) if isinstance(values[name], (list, tuple))
                            else values[name] for name, field in FIELDS.items()})


def main(args=None):
    return run_node(SegmenterNode, "segmenter_node", args)


if __name__ == "__main__":
    sys.exit(main())
