"""
Online estimate of the per-feature measurement noise, from the features alone.

The second difference of the feature stream, s_t - 2 s_(t-1) + s_(t-2), cancels any motion of
constant velocity and leaves 6 sigma^2 of white noise. Its median absolute value over a window is
robust to the ticks where the motion does change (start, stop, a gated frame), so
    sigma_i = 1.4826 median |d2_i| / sqrt(6)
is the one-frame noise of feature i, whatever the camera, the point count or the stream.
Only new clouds count: a control tick that reuses the last cloud adds no sample. A feature with
no data in a cloud (NaN: an empty region, a residual with no pairs) adds no sample either, and
its sigma is NaN until it has some. Within each block of features of one kind (`blocks`),
sigma is floored at RELATIVE_FLOOR x the block's median: a feature that has read exactly the
same value for a while cannot make its next real change look like 1e20 sigmas.
"""

from __future__ import annotations

from collections import deque

import numpy as np

MAD_TO_SIGMA = 1.4826
RELATIVE_FLOOR = 0.05  # sigma >= this x the median sigma of its block


class FeatureNoise:
    """
    sigma (m,) of each feature's one-frame noise.

    None until `min_samples` second differences.
    """

    def __init__(self, window: int = 60, min_samples: int = 8, blocks: list | None = None):
        """blocks: slices of the feature vector whose features share a unit (None: one)."""
        self.window, self.min_samples = window, min_samples
        self.blocks = blocks or [slice(None)]
        self.reset()

    def reset(self):
        self.recent = deque(maxlen=2)  # the last two feature vectors
        self.samples = None  # (window, m) |second differences|, a ring filled row by row
        self.count = 0  # second differences seen
        self.sigma = None

    def update(self, s: np.ndarray):
        """
        Add the features of one cloud.

        The same cloud again (a tick with no new cloud gives identical features) is not a new
        sample. Returns sigma (m,) or None.
        """
        s = np.asarray(s, float)
        if self.recent and np.array_equal(s, self.recent[-1], equal_nan=True):
            return self.sigma
        if len(self.recent) == 2:
            if self.samples is None or self.samples.shape[1] != len(s):
                self.samples, self.count = np.full((self.window, len(s)), np.nan), 0
            d2 = np.abs(s - 2 * self.recent[1] + self.recent[0])
            self.samples[self.count % self.window] = d2
            self.count += 1
            if self.count >= self.min_samples:
                self.sigma = self._floored(self._median())
        self.recent.append(s)
        return self.sigma

    def _median(self) -> np.ndarray:
        """(m,) MAD sigma of each feature's samples; NaN where it has fewer than min_samples."""
        d2 = np.sort(self.samples[: min(self.count, self.window)], axis=0)  # NaN sorts last
        counted = np.isfinite(d2).sum(axis=0)
        some = counted >= self.min_samples
        columns = np.arange(d2.shape[1])
        low = d2[np.maximum(counted - 1, 0) // 2, columns]
        high = d2[counted // 2, columns]  # median of the finite: the mean of low and high
        return np.where(some, MAD_TO_SIGMA * 0.5 * (low + high) / np.sqrt(6.0), np.nan)

    def _floored(self, sigma: np.ndarray) -> np.ndarray:
        for block in self.blocks:
            part = sigma[block]
            finite = np.sort(part[np.isfinite(part)])
            if len(finite):
                middle = 0.5 * (finite[(len(finite) - 1) // 2] + finite[len(finite) // 2])
                floor = RELATIVE_FLOOR * middle  # the median
                sigma[block] = np.maximum(part, max(floor, 1e-15))  # NaN stays NaN
        return sigma
