"""Synthetic inputs of the benchmarks and probes: a curved sheet seen by a camera above it."""

from __future__ import annotations

import numpy as np

CAMERA_TO_BASE = [0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0]  # looking down at the object, 0.3 m above


def latency_stats(samples_s) -> dict:
    """Return p50, p99 and max (ms) of durations in seconds."""
    a = 1e3 * np.asarray(samples_s)
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def synthetic_sheet(count: int, rng, noise: float = 0.001, deform: float = 0.0) -> np.ndarray:
    """(count, 3) points in the base frame on a 0.12 x 0.09 m gently curved sheet at z = 0."""
    xy = rng.uniform([-0.06, -0.045], [0.06, 0.045], (count, 2))
    z = 0.003 * np.sin(40 * xy[:, 0]) + deform * (xy[:, 0] + 0.06) ** 2 / 0.0144
    return np.c_[xy, z + rng.normal(0, noise, count)]
