"""
`modal-servo bench`.

Per-stage latency of servo_node's step (p50 / p99 / max, ms) by cloud size and graph size (decode,
thin by the stride, transform camera -> graph, parametric coordinates and supports, features,
controller, Twist), with the dense Kronecker-product reference, the Cartesian baseline and a plain
memory copy side by side; `--dds` adds end-to-end latency over DDS (also 640x480 raw scenes at
30 and 15 Hz through segmenter_node) and `--record` bag_recorder's
drop counts. Speed lives here, never in tests.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..core.runtime.baselines.cartesian import CartesianDiminishingRigidity
from ..core.runtime.config import ServoConfig
from ..core.model.features import FeatureExtractor
from ..core.model.frames import pose_from_xyzquat, transform_points
from ..core.model.graph import GraphSpec, build_graph
from ..msgs.pointcloud import decode_xyz
from ..core.perception.segment import SegmentParams, segment
from ..core.runtime.servo import ShapeServo, feature_vector
from ..msgs.messages import twist_message
from ..ros.harness.probe_process import latency_stats
from ..ros.harness.processes import rss_kb
from ..sim.physics.synthetic import (
    CAMERA_TO_BASE,
    RAW_SEGMENT,
    raw_scene,
    synthetic_sheet,
)

SIZES = (100, 300, 3000, 307200)  # 307200 = 640 x 480 organized, with NaN holes
VARIANTS = 4  # noisy clouds cycled through, so that no stage sees the same input twice in a row


def _time(fn, repeats, inputs=(None,)):
    """Wall time (s) of fn(x) for x cycling through inputs."""
    out = []
    for i in range(repeats):
        x = inputs[i % len(inputs)]
        t = time.perf_counter()
        fn(x)
        out.append(time.perf_counter() - t)
    return out


def dense_reference_features(ex: FeatureExtractor, points: np.ndarray) -> np.ndarray:
    """
    Compute the features of docs/method.md 3-4 written out plainly, with explicit matrices.

    For the speed ratio and as an independent check: Psi = Wn kron I3 (3l x 3n0), Phi(n_p) (3n0 x
    m), s = (K~ + I6)^-1 Phi^T Psi^T u.
    """
    g, p = ex.graph, ex.params
    origin = points.mean(axis=0) - np.array([0.0, 0.0, g.shape.size[2]])
    coords = g.shape.parametric_coords(points - origin, camera_facing=p.camera_facing)  # (l, 2)
    u = points - g.shape.surface(coords[:, 0], coords[:, 1])  # (l, 3)
    nodes = g.mesh.boundary_coords[ex.support_set]  # (n0, 2)
    dz = coords[:, None, 0] - nodes[None, :, 0]
    ds = (coords[:, None, 1] - nodes[None, :, 1] + np.pi) % (2 * np.pi) - np.pi
    r2 = p.r_s_running * g.mean_edge_sqdist
    w = np.exp(-(dz**2 + ds**2) / p.c**2)
    if np.isfinite(r2):
        floor = np.exp(-r2 / p.c**2)
        w = np.where(dz**2 + ds**2 <= r2, (w - floor) / (1 - floor), 0.0)
    keep = w.sum(axis=1) > 0
    wn = w[keep] / w[keep].sum(axis=1, keepdims=True)
    Psi = np.kron(wn, np.eye(3))  # (3l, 3n0)
    Phi = g.modes[g.mesh.boundary[ex.support_set]].reshape(-1, g.num_modes)  # (3n0, m)
    s = np.linalg.inv(np.diag(ex.A)) @ (Phi.T @ (Psi.T @ u[keep].ravel()))
    return s / keep.sum() if p.normalize == "points" else s


def cloud_message(points_cam: np.ndarray, organized_shape=None):
    """Make a PointCloud2-shaped object (x y z + pad float32, 16-byte points) without rclpy."""
    from types import SimpleNamespace

    pts = points_cam.astype(np.float32)
    h, w = organized_shape or (1, len(pts))
    fields = [
        SimpleNamespace(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")
    ]
    return SimpleNamespace(
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * w,
        data=np.concatenate([pts, np.zeros((len(pts), 1), np.float32)], 1).tobytes(),
        is_dense=False,
    )


def _frames(count: int, rng, camera_to_base):
    """Return VARIANTS (camera-frame points, message, pixel ids) of the shape and the goal."""
    base_to_camera = np.linalg.inv(camera_to_base)
    organized = (480, 640) if count == 307200 else None
    frames = []
    for _ in range(VARIANTS):
        pts = transform_points(base_to_camera, synthetic_sheet(count, rng))
        if organized:
            pts[rng.random(count) < 0.2] = np.nan  # holes like a real depth image
        frames.append((pts, cloud_message(pts, organized), np.arange(count)))
    goal = synthetic_sheet(min(count, 3000), rng, deform=0.01)
    return frames, goal


def bench_size(graph, config: ServoConfig, count: int, repeats: int, rng) -> dict:
    """Every stage of servo_node's step on `count`-point clouds."""
    camera_to_base = pose_from_xyzquat(CAMERA_TO_BASE)
    frames, goal = _frames(count, rng, camera_to_base)
    msgs = [m for _, m, _ in frames]
    pose = np.eye(4)[None]
    pose[0, :3, 3] = [0.06, 0.0, 0.0]  # grasp at the free edge
    servo = ShapeServo(config, graph)
    servo.set_goal(goal)
    servo.start(transform_points(camera_to_base, decode_xyz(msgs[0])[0]), pose,
                camera_to_base[:3, 3])
    decoded = [decode_xyz(m)[0] for m in msgs]  # camera frame
    camera_to_graph = servo.base_to_graph @ camera_to_base
    strided = [np.ascontiguousarray(p[:: servo.stride]) for p in decoded]
    thinned = [transform_points(camera_to_graph, p) for p in strided]  # graph frame
    ex, ctl = servo.extractor, servo.controller
    s_values = [feature_vector(ex.features(p), p, servo.positions) for p in thinned]  # s

    def whole_step(msg):  # as servo_node: decode, servo step (thin, to graph frame...), twist
        points, _ = decode_xyz(msg, dtype=np.float32)
        out = servo.step(points, pose, points_to_base=camera_to_base)
        twist_message(out.twists[0], True, "base_link")

    row = {
        "points_used": int(len(thinned[0])),
        # the same messages' bytes in the same order as decode: both read them from memory
        "memcpy": latency_stats(_time(lambda m: bytearray(m.data), repeats, msgs)),
        "decode": latency_stats(
            _time(lambda m: decode_xyz(m, dtype=np.float32), repeats, msgs)
        ),
        "downsample": latency_stats(
            _time(lambda p: np.ascontiguousarray(p[:: servo.stride]), repeats, decoded)
        ),
        "transform": latency_stats(
            _time(lambda p: transform_points(camera_to_graph, p), repeats, strided)
        ),
        "coords_supports": latency_stats(
            _time(lambda p: _coords_and_supports(ex, p), repeats, thinned)
        ),
        "features": latency_stats(_time(ex.features, repeats, thinned)),
        "position_features": latency_stats(
            _time(servo.positions.values if servo.positions else len, repeats, thinned)
        ),
        "controller": latency_stats(_time(ctl.step, repeats, s_values)),
        "encode_twist": latency_stats(
            _time(lambda v: twist_message(v, True, "base_link"), repeats, [np.full(6, 0.01)])
        ),
        "whole_step": latency_stats(_time(whole_step, repeats, msgs)),
    }
    row["decode_vs_memcpy_p50"] = row["decode"]["p50"] / row["memcpy"]["p50"]
    if count <= 3000:
        row.update(_references(ex, thinned, frames, config, pose, max(3, repeats // 10)))
        row["speedup_vs_dense_p50"] = row["dense_reference"]["p50"] / row["features"]["p50"]
        row["whole_step_vs_cartesian_p50"] = (
            row["whole_step"]["p50"] / row["cartesian_step"]["p50"]
        )
    return row


def _coords_and_supports(ex, points: np.ndarray):
    """Compute the extractor's weights of a cloud as features() does: factored or (l, n0)."""
    coords, _ = ex._coords_and_projection(points, ex.local_frame_origin(points))
    if ex.factored(ex.params.r_s_running):
        ex._lattice.factors(coords)
    else:
        ex._weights(coords, ex.params.r_s_running, ex.support_set)


def _references(ex, thinned: list, frames: list, config, pose, repeats: int) -> dict:
    """Time the dense Kronecker features and the Cartesian baseline's step on the same clouds."""
    camera_to_base = pose_from_xyzquat(CAMERA_TO_BASE)
    cart = CartesianDiminishingRigidity(
        transform_points(camera_to_base, frames[0][0]), frames[0][2], config.values
    )
    return {
        "dense_reference": latency_stats(
            _time(lambda p: dense_reference_features(ex, p), repeats, thinned)
        ),
        "cartesian_step": latency_stats(_time(
            lambda f: cart.step(transform_points(camera_to_base, f[0]), f[2], pose), repeats,
            frames,
        )),
    }


def run_bench(*, quick: bool = False, json_path: str | None = None, dds: bool = False,
              record: bool = False, record_minutes: float = 1.0,
              overrides: dict | None = None) -> int:
    """
    Time every stage of the servo step (and, with dds/record, DDS latency and recording).

    overrides: servo parameters over the benchmark's (graph size, fixed graph, known camera, no
    gate), e.g. controller.position_points.
    """
    from .support.console import write_json

    repeats = 30 if quick else 300
    rng = np.random.default_rng(0)
    results = {"repeats": repeats, "rss_mb_start": rss_kb() / 1e3}
    results["graphs"] = bench_graphs((210, 418) if quick else (210, 418, 2000), repeats, rng,
                                     overrides or {})
    results["segmenter"] = bench_segmenter(max(5, repeats // 10), rng)
    if record:
        from ..core.params import config_dir
        from ..ros.harness.record_probe import measure_in_subprocess

        large = str(config_dir() / "fastdds_large_clouds.xml")
        results["record"] = [
            measure_in_subprocess(300, 60 * record_minutes),
            measure_in_subprocess(307200, 30.0),
            measure_in_subprocess(307200, 30.0, fastdds_profile=large),
        ]
    if dds:
        from ..core.params import config_dir
        from ..ros.harness.latency_probe import measure_in_subprocess

        seconds, large = (10 if quick else 30), str(config_dir() / "fastdds_large_clouds.xml")
        results["dds"] = [
            measure_in_subprocess(n, seconds, profile)
            for n in (300, 3000)
            for profile in (None, large)
        ] + [measure_in_subprocess(307200, seconds, large, raw=True, rate_hz=hz)
             for hz in (30, 15)]  # 640x480 raw through segmenter_node
    results["rss_mb_end"] = rss_kb() / 1e3
    print_table(results)
    write_json(json_path, results)
    return 0


def bench_graphs(graphs: tuple, repeats: int, rng, overrides: dict) -> dict:
    """Every stage at every cloud size of SIZES, on graphs of these node counts; by node count."""
    from .support.console import Progress

    out = {}
    bar = Progress("bench", 30)
    done, total = 0, len(graphs) * len(SIZES)
    for n_nodes in graphs:
        t = time.perf_counter()
        graph = build_graph(GraphSpec(node_count=n_nodes), use_cache=False)
        cold = time.perf_counter() - t
        build_graph(GraphSpec(node_count=n_nodes))  # makes sure it is in the cache
        t = time.perf_counter()
        build_graph(GraphSpec(node_count=n_nodes))
        cached = time.perf_counter() - t
        entry = {"cold_build_s": cold, "cached_load_ms": 1e3 * cached, "clouds": {}}
        config = ServoConfig.from_values(
            {
                "graph.node_count": n_nodes,
                "graph.fit": False,
                "frames.camera_to_base": CAMERA_TO_BASE,
                "gate.enabled": False,
                **overrides,
            }
        )
        for count in SIZES:
            bar(done / total, f"{n_nodes} nodes, {count} points")
            entry["clouds"][str(count)] = bench_size(
                graph, config, count, repeats if count < 307200 else max(10, repeats // 5), rng
            )
            done += 1
        out[str(n_nodes)] = entry
    bar(1.0, "done")
    bar.done()
    return out


def bench_segmenter(repeats: int, rng) -> dict:
    """Time the segmenter (crop, 5 mm voxels, plane, clustering) on raw scenes by size."""
    params = RAW_SEGMENT
    out = {}
    for count in (300, 30_000, 307_200):
        scenes = [raw_scene(count, rng) for _ in range(3)]
        params_n = params if count > 3000 else SegmentParams(**{**params.__dict__,
                                                                "voxel_size": 0.0,
                                                                "cluster_tolerance": 0.05,
                                                                "cluster_min_points": 5})
        row = latency_stats(_time(lambda p: segment(p, params_n), repeats, scenes))
        row["points_out"] = int(len(segment(scenes[0], params_n).indices))
        out[str(count)] = row
    return out


def print_table(results: dict):
    stages = (
        "decode",
        "downsample",
        "transform",
        "coords_supports",
        "features",
        "position_features",
        "controller",
        "encode_twist",
        "whole_step",
    )
    print(f"\nlatency p50 / p99 (ms), {results['repeats']} frames per size")
    print(
        f"{'nodes':>5} {'points':>7} "
        + " ".join(f"{s[:11]:>13}" for s in stages)
        + f" {'dense x':>8} {'cart x':>7} {'decode/memcpy':>13}"
    )
    for n, entry in results["graphs"].items():
        for count, row in entry["clouds"].items():
            cells = " ".join(f"{row[s]['p50']:>6.3f}/{row[s]['p99']:<6.3f}" for s in stages)
            print(
                f"{n:>5} {count:>7} {cells} {row.get('speedup_vs_dense_p50', float('nan')):>8.1f} "
                f"{row.get('whole_step_vs_cartesian_p50', float('nan')):>7.2f} "
                f"{row['decode_vs_memcpy_p50']:>13.1f}"
            )
        print(
            f"      graph {n}: cold build {entry['cold_build_s']:.2f} s, from cache "
            f"{entry['cached_load_ms']:.1f} ms"
        )
    for d in results.get("dds", []):
        what = (f"640x480 raw at {d['rate_hz']:.0f} Hz through segmenter_node" if d.get("raw")
                else f"{d['points']} points")
        print(
            f"DDS cloud -> twist, {what}: p50 {d['p50']:.2f} ms, p99 {d['p99']:.2f} "
            f"ms, max {d['max']:.2f} ms "
            f"({d['samples']} clouds, {d['unanswered']} unanswered; "
            f"{Path(d['fastdds_profile']).name})"
            + (f"; segmenter p50 {d['segmenter']['p50']:.2f} ms, p99 {d['segmenter']['p99']:.2f} "
               "ms" if d.get("raw") else "")
        )
    for r in results.get("record", []):
        print(
            f"recording {r['points']}-point clouds at 15 Hz + poses at 100 Hz for "
            f"{r['seconds']:.0f} s: "
            f"sent {r['sent']}, recorded {r['recorded']}, dropped {r['dropped']} "
            f"({r['bag_mb']:.0f} MB, {r['mb_per_s']:.1f} MB/s; {Path(r['fastdds_profile']).name})"
        )
    for count, row in results.get("segmenter", {}).items():
        print(f"segmenter, {count} raw points: p50 {row['p50']:.2f} ms, p99 {row['p99']:.2f} ms, "
              f"max {row['max']:.2f} ms ({row['points_out']} object points)")
    print(f"RSS {results['rss_mb_start']:.0f} MB at start, {results['rss_mb_end']:.0f} MB at end")
    print(
        "(dense x: shipped features vs the dense Kronecker reference; cart x: whole step / "
        "Cartesian baseline step)"
    )


def add_arguments(parser):
    parser.add_argument("--json")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--dds", action="store_true", help="also measure end-to-end latency over DDS"
    )
    parser.add_argument(
        "--record", action="store_true",
        help="also count bag_recorder's drops: 300-point clouds for --record-minutes, 640x480 "
             "for 30 s",
    )
    parser.add_argument("--record-minutes", type=float, default=10.0)


def run(args) -> int:
    from .support.console import servo_overrides

    return run_bench(quick=args.quick, json_path=args.json, dds=args.dds, record=args.record,
                     record_minutes=args.record_minutes, overrides=servo_overrides(args))
