"""`modal-servo graph`: build (or load) the modal graph the parameters describe; its summary."""

from __future__ import annotations

import time

from .support.console import servo_overrides, write_json


def add_arguments(parser):
    parser.add_argument("--json")
    parser.add_argument("--png")
    parser.add_argument("--no-cache", action="store_true")


def run(args) -> int:
    from ..core.model.graph import build_graph
    from ..core.runtime.config import ServoConfig

    config = ServoConfig.from_values(servo_overrides(args))
    t0 = time.perf_counter()
    graph = build_graph(config.graph, use_cache=not args.no_cache)
    summary = graph.summary()
    summary["build_seconds"] = time.perf_counter() - t0
    ev = graph.eigenvalues
    more = " ..." if graph.num_modes > 8 else ""
    print(
        f"modal graph: {summary['nodes']} nodes ({summary['boundary_nodes']} boundary), "
        f"{summary['tets']} tets, {graph.num_modes} modes {list(graph.mode_numbers)[:8]}{more}"
    )
    print(f"  size {graph.shape.size} m, squareness {graph.shape.squareness}")
    print(
        f"  eigenvalues: rigid {ev[:min(6, len(ev))].max():.2e} (max), first elastic "
        f"{graph.first_elastic_eigenvalue:.4e}, last {ev[-1]:.4e}"
    )
    print(f"  mean squared boundary edge length dbar = {graph.mean_edge_sqdist:.4f} rad^2")
    print(
        f"  built in {summary['build_seconds'] * 1e3:.1f} ms "
        f"({'cache' if graph.from_cache else 'cold solve'})"
    )
    write_json(args.json, summary)
    if args.png:
        from .support.plots import plot_graph

        plot_graph(graph, args.png)
        print(f"  figure: {args.png}")
    return 0
