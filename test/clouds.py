"""Shared test clouds (plain functions, so that fixtures, helper classes and hypothesis tests all use them)."""
import numpy as np


def sheet(rng, n=300, bump=0.0):
    """(n, 3) points on the default graph's 0.06 x 0.09 m sheet (base = camera frame), 0.5 mm noise;
    bump: a parabolic lift (m) of the +x edge."""
    xy = rng.uniform([-0.03, -0.045], [0.03, 0.045], (n, 2))
    return np.c_[xy, 0.0025 + bump * (xy[:, 0] + 0.03) ** 2 / 0.0036 + rng.normal(0, 0.0005, n)]
