"""Shared test clouds: plain functions, so that fixtures, helpers and hypothesis all use them."""

import numpy as np


def sheet(rng, n=300, bump=0.0):
    """
    Sample n points on the default graph's 0.06 x 0.09 m sheet, (n, 3), 0.5 mm noise.

    Base frame = camera frame; bump: a parabolic lift (m) of the +x edge.
    """
    xy = rng.uniform([-0.03, -0.045], [0.03, 0.045], (n, 2))
    return np.c_[xy, 0.0025 + bump * (xy[:, 0] + 0.03) ** 2 / 0.0036 + rng.normal(0, 0.0005, n)]
