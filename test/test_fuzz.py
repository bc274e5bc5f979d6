"""
Hostile PointCloud2 messages, property-based (hypothesis); random servo states: test_fuzz_core.

servo_node's own callbacks run in this process on real sensor_msgs/PointCloud2 messages (no DDS
spin needed): whatever arrives, nothing raises, a rejected cloud never reaches the servo, a warning
names the problem, and every command stays finite and inside the speed limits.
"""

import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
rclpy = pytest.importorskip("rclpy")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402

from modal_servo.core.runtime.status import HoldReason  # noqa: E402
from modal_servo.msgs.pointcloud import decode_xyz, encode_xyz  # noqa: E402
from clouds import sheet  # noqa: E402
from dds import servo_node  # noqa: E402

MAX_LINEAR, MAX_ANGULAR = 0.02, 0.2
# examples per property: CI's budget; MODAL_SERVO_FUZZ_EXAMPLES=10000 for a deep run (the
# cloud properties take about 8 ms an example here, the servo states about 0.2 s)
EXAMPLES = int(os.environ.get("MODAL_SERVO_FUZZ_EXAMPLES", "3000"))


def budget(examples: int):
    """Hypothesis settings of `examples` examples, no deadline, no health checks."""
    return settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck))


FUZZ = budget(EXAMPLES)


@pytest.fixture(scope="module")
def node():
    """Start a ServoNode (gate off: only decoding and the servo's own checks stand)."""
    n = servo_node({"frames.camera_frame": "camera", "gate.enabled": "false",
                    "safety.pose_timeout": 60.0, "safety.cloud_timeout": 60.0})
    rng = np.random.default_rng(0)
    n.session.servo.set_goal(sheet(rng, bump=0.01))
    from geometry_msgs.msg import PoseStamped

    p = PoseStamped()
    p.header.frame_id, p.pose.position.x, p.pose.orientation.w = "base_link", 0.03, 1.0
    n._on_pose(p)
    n.refresh_pose = lambda: n._on_pose(p)  # a slow machine may take > pose_timeout to get here
    n._on_points(encode_xyz(sheet(rng), "camera"))
    assert n.session.plan_start(*n._times()) == ""
    n.session.start_job.future.result()
    assert n.session.apply_start() == ""
    assert n.session.servo.started
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


DATATYPES = st.integers(0, 9)  # 1..8 are valid PointField types; 0 and 9 are not
NAMES = st.sampled_from(["x", "y", "z", "rgb", "intensity", "X", ""])


@st.composite
def hostile_clouds(draw):
    names = draw(st.lists(NAMES, min_size=0, max_size=5))
    if draw(st.booleans()):
        names = ["x", "y", "z"] + names
    fields = [
        PointField(
            name=n,
            offset=draw(st.integers(0, 40)),
            datatype=draw(DATATYPES),
            count=draw(st.integers(0, 3)),
        )
        for n in names
    ]
    msg = PointCloud2()
    msg.header.frame_id = draw(st.sampled_from(["camera", "camera", "camera", "base_link", ""]))
    msg.height = draw(st.sampled_from([0, 1, 1, 2, 3, 480, 10_000_000]))
    msg.width = draw(st.sampled_from([0, 1, 3, 7, 50, 640, 10_000_000]))
    msg.fields = fields
    msg.is_bigendian = draw(st.booleans())
    msg.point_step = draw(st.sampled_from([0, 1, 4, 12, 13, 16, 32]))
    msg.row_step = draw(
        st.sampled_from(
            [
                0,
                msg.point_step * min(msg.width, 2**20),
                msg.point_step * min(msg.width, 2**20) + 3,
                2**31,
            ]
        )
    )
    values = draw(st.lists(st.floats(width=32, allow_nan=True, allow_infinity=True), max_size=600))
    raw = np.asarray(values, np.float32).tobytes()
    msg.data = raw[: draw(st.integers(0, len(raw)))] if draw(st.booleans()) else raw
    msg.is_dense = draw(st.booleans())
    return msg


@FUZZ
@given(msg=hostile_clouds())
def test_hostile_clouds_never_raise_and_never_reach_the_servo_when_rejected(node, msg):
    before, n_warn = node.session.cloud, len(node.warnings)
    node._on_points(msg)  # must not raise
    points, problem = decode_xyz(msg)
    if problem or msg.header.frame_id != "camera":
        assert node.session.cloud is before  # the rejected cloud never reaches the servo
        assert len(node.warnings) == n_warn + 1 and node.warnings[-1].startswith(
            "cloud rejected: "
        )
        said = node.warnings[-1]
        assert (problem and problem in said) or "frame_id" in said
    node.published.clear()
    node.refresh_pose()
    node._control()  # a tick on whatever is stored: never raises, command bounded
    (v,) = node.published
    assert np.isfinite(v).all()
    assert np.linalg.norm(v[:3]) <= MAX_LINEAR * (1 + 1e-9) and np.linalg.norm(
        v[3:]
    ) <= MAX_ANGULAR * (1 + 1e-9)


@FUZZ
@given(
    scale=st.floats(1e3, 1e30),
    n=st.integers(1, 400),
    seed=st.integers(0, 2**16),
    mix=st.booleans(),
)
@example(scale=1e3, n=1, seed=686, mix=True)  # once one point at 42 m, centroid 0.14 m off
def test_absurd_coordinates_give_a_zero_twist_and_say_why(node, scale, n, seed, mix):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1, 1, (n, 3)) * scale
    if mix:  # a few absurd points among a good cloud, all one way, so that its centroid is
        # >= 3 m off (a far point that leaves the centroid within features.outlier_radius is
        # dropped by the extractor instead, and the arm may move on the good points)
        way = rng.normal(size=3)
        far = way / np.linalg.norm(way) * scale * rng.uniform(1, 2, (max(1, n // 10), 1))
        pts = np.vstack([sheet(rng), far])
    node._on_points(encode_xyz(pts, "camera"))
    node.published.clear()
    node.refresh_pose()
    node._control()
    (v,) = node.published
    assert not v.any()
    assert node.session.holding.reason is HoldReason.CLOUD_REJECTED
