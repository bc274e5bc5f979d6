"""`modal-servo bench`: per-stage latency of the servo step (p50 / p99 / max, ms), with the dense
Kronecker-product reference and the Cartesian baseline side by side. Speed lives here, never in tests."""
from __future__ import annotations

import time

import numpy as np

from .config import ServoConfig
from .features import FeatureExtractor
from .graph import GraphSpec, build_graph
from .pointcloud import decode_xyz


def _stats(samples) -> dict:
    a = 1e3 * np.asarray(samples)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def _time(fn, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def dense_reference_features(ex: FeatureExtractor, points: np.ndarray) -> np.ndarray:
    """The same equations with explicit matrices: Psi = Wn kron I3 (3l x 3n), Phi(n_p) (3n x m)."""
    from .features import shepard

    origin = ex.local_frame_origin(points)
    coords, u = ex._coords_and_projection(points, origin)
    w, cols = ex._weights(coords, ex.params.r_s_running, ex.support_set)
    wn, keep = shepard(w)
    Psi = np.kron(wn, np.eye(3))
    Phi = ex._b_modes[cols].reshape(-1, ex.graph.num_modes)
    s = np.linalg.solve(np.diag(ex.A), Phi.T @ (Psi.T @ u[keep].ravel()))
    return s / keep.sum() if ex.params.normalize == "points" else s


def _cloud_msg(points, organized_shape=None):
    from types import SimpleNamespace

    pts = points.astype(np.float32)
    h, w = organized_shape or (1, len(pts))
    fields = [SimpleNamespace(name=a, offset=4 * i, datatype=7, count=1) for i, a in enumerate("xyz")]
    return SimpleNamespace(height=h, width=w, fields=fields, is_bigendian=False, point_step=16, row_step=16 * w,
                           data=np.concatenate([pts, np.zeros((len(pts), 1), np.float32)], 1).tobytes(),
                           is_dense=False)


def run_bench(args) -> int:
    from .cli import Progress, _write_json

    repeats = 30 if args.quick else 200
    sizes = [100, 300, 3000, 307200]
    graphs = [210, 418] if args.quick else [210, 418, 2000]
    rng = np.random.default_rng(0)
    results = {"repeats": repeats, "graphs": {}}
    bar = Progress("bench", 30)
    total = len(graphs) * len(sizes)
    done = 0
    for n_nodes in graphs:
        t = time.perf_counter()
        graph = build_graph(GraphSpec(node_count=n_nodes), use_cache=False)
        cold = time.perf_counter() - t
        t = time.perf_counter()
        build_graph(GraphSpec(node_count=n_nodes))
        cached = time.perf_counter() - t
        entry = {"cold_build_s": cold, "cached_load_ms": 1e3 * cached, "clouds": {}}
        config = ServoConfig.from_values({"graph.node_count": n_nodes})
        for l in sizes:
            xy = rng.uniform([-0.06, -0.05], [0.06, 0.05], (l, 2))
            pts = np.c_[xy, 0.003 * np.sin(40 * xy[:, 0])]
            organized = (480, 640) if l == 307200 else None
            if organized:
                pts[rng.random(l) < 0.2] = np.nan  # holes like a real depth image
            msg = _cloud_msg(pts, organized)
            raw = bytes(msg.data)
            row = {"memcpy": _stats(_time(lambda: bytearray(raw), repeats)),
                   "decode": _stats(_time(lambda: decode_xyz(msg), repeats))}
            cloud, _ = decode_xyz(msg)
            if len(cloud) > 5000:
                stride = max(1, len(cloud) // 3000)
                row["downsample"] = _stats(_time(lambda: cloud[::stride], repeats))
                cloud = cloud[::stride]
            ex = FeatureExtractor(graph, config.propagation, config.stiffness_scale)
            ex.initialize(cloud)
            row["features"] = _stats(_time(lambda: ex.features(cloud), repeats))
            if len(cloud) <= 3000:
                rep = max(3, repeats // 10)
                row["dense_reference"] = _stats(_time(lambda: dense_reference_features(ex, cloud), rep))
                row["speedup_vs_dense_p50"] = row["dense_reference"]["p50"] / row["features"]["p50"]
            entry["clouds"][str(l)] = row
            done += 1
            bar(done / total, f"{n_nodes} nodes, {l} points")
        results["graphs"][str(n_nodes)] = entry
    bar.done()
    print(f"\n{'nodes':>6}{'points':>8}{'decode p50/p99':>18}{'features p50/p99':>20}{'dense p50':>11}{'speedup':>9}")
    for n, entry in results["graphs"].items():
        for l, row in entry["clouds"].items():
            d, f = row["decode"], row["features"]
            dense = row.get("dense_reference", {}).get("p50", float("nan"))
            print(f"{n:>6}{l:>8}{d['p50']:>9.3f}/{d['p99']:<8.3f}{f['p50']:>10.3f}/{f['p99']:<9.3f}{dense:>11.2f}"
                  f"{row.get('speedup_vs_dense_p50', float('nan')):>9.1f}")
        print(f"       graph {n}: cold build {entry['cold_build_s']:.2f} s, cached {entry['cached_load_ms']:.1f} ms")
    _write_json(args.json, results)
    return 0
