"""
Figures people would rather look at than read.

Graphs with mode shapes, run curves, study curves.
"""

from __future__ import annotations

import numpy as np


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_graph(graph, path, modes=(7, 8, 9, 10, 11)):
    """
    Graph nodes (boundary coloured by latitude) and a few elastic mode shapes.

    Top and side view.
    """
    plt = pyplot()
    modes = [m for m in modes if m in graph.mode_numbers][:5]
    fig, axes = plt.subplots(2, 1 + len(modes), figsize=(3.2 * (1 + len(modes)), 6), squeeze=False)
    x = graph.mesh.nodes
    b = graph.mesh.boundary
    span = max(graph.shape.size)
    for row, (i, j, name) in enumerate(((0, 1, "top (x-y)"), (0, 2, "side (x-z)"))):
        ax = axes[row, 0]
        ax.scatter(x[:, i], x[:, j], s=3, c="0.7")
        sc = ax.scatter(x[b, i], x[b, j], s=6, c=graph.mesh.boundary_coords[:, 0], cmap="coolwarm")
        ax.set_title(f"{graph.num_nodes} nodes, {len(b)} boundary\n{name}", fontsize=9)
        ax.set_aspect("equal")
        for col, number in enumerate(modes, start=1):
            k = graph.mode_numbers.index(number)
            u = graph.modes[:, :, k]
            u = u / np.abs(u).max() * 0.3 * span
            ax = axes[row, col]
            ax.scatter(x[:, i], x[:, j], s=2, c="0.85")
            ax.scatter(
                x[:, i] + u[:, i],
                x[:, j] + u[:, j],
                s=3,
                c=np.linalg.norm(u, axis=1),
                cmap="viridis",
            )
            ax.set_title(f"mode {number}, lambda={graph.eigenvalues[k]:.3g}", fontsize=9)
            ax.set_aspect("equal")
    fig.colorbar(sc, ax=axes[0, 0], label="latitude (rad)", shrink=0.6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


PHASE_COLOURS = {"probe": "tab:orange", "step": "tab:blue", "polish": "tab:green"}


def _shade_phases(ax, t: np.ndarray, phases: list):
    """Shade the spans of controller.law = local_jacobian's probe, step and polish phases."""
    labelled = set()
    start = 0
    phases = [getattr(p, "value", p) for p in phases]  # Phase members or their names from JSON
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            colour = PHASE_COLOURS.get(phases[start])
            if colour:
                end = t[i] if i < len(t) else t[-1]
                ax.axvspan(
                    t[start],
                    end,
                    color=colour,
                    alpha=0.12,
                    lw=0,
                    label=None if phases[start] in labelled else phases[start],
                )
                labelled.add(phases[start])
            start = i


def plot_run(history: dict, path, title: str = "", goal_cloud=None, final_cloud=None):
    """
    Plot the paper's figures for one run.

    Feature error, CD, mesh and grasp error, front/side point views.
    """
    plt = pyplot()
    t = np.asarray(history["t"])
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    ax = axes[0, 0]
    ax.plot(t, history["e_s"], label="||e_s||")
    ax.plot(t, history["z"], label="||z||")
    ax.set_yscale("log")
    ax.set_title("feature error")
    ax.legend()
    ax = axes[0, 1]
    ax.plot(t, history["cd_mm"], label="per frame (noisy)", alpha=0.7)
    if "true_cd_mm" in history and len(history["true_cd_mm"]):
        ax.plot(t, history["true_cd_mm"], label="noise-free surface")
    ax.set_title("Chamfer distance (mm)")
    ax = axes[0, 2]
    if "mesh_rms_mm" in history and len(history["mesh_rms_mm"]):
        ax.plot(t, history["mesh_rms_mm"], label="mesh rms error (mm)")
    ax.plot(t, history["e_d_mm"], label="||e_d|| grasp (mm)")
    ax.set_title("manipulation error")
    for ax in axes[0, 1:]:  # where controller.law = local_jacobian probes, steps and polishes
        _shade_phases(ax, t, history.get("phase", []))
        ax.legend()
    ax = axes[1, 0]
    ax.plot(t, 1e3 * np.asarray(history["speed"]), label="speed (mm/s)")
    ax2 = ax.twinx()
    ax2.plot(t, history["points"], color="0.6", lw=0.8, label="points")
    ax.set_title("command speed and point count")
    ax.set_xlabel("t (s)")
    for col, (i, j, name) in enumerate(((0, 1, "front (x-y)"), (0, 2, "side (x-z)")), start=1):
        ax = axes[1, col]
        if goal_cloud is not None:
            ax.scatter(goal_cloud[:, i], goal_cloud[:, j], s=6, c="tab:green", label="desired")
        if final_cloud is not None:
            ax.scatter(
                final_cloud[:, i], final_cloud[:, j], s=4, c="tab:red", label="measured (final)"
            )
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_study(studies: list, path):
    """One panel per study: e_x (mesh rms, mm) over time for each compared case."""
    plt = pyplot()
    n = len(studies)
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3.6 * rows), squeeze=False)
    for ax, study in zip(axes.ravel(), studies):
        for case in study["cases"]:
            ax.plot(case["t"], case["mesh_rms_mm"], label=case["label"], lw=1)
        ax.set_title(study["title"], fontsize=9)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("mesh rms error (mm)")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
