"""
Online estimate of the per-feature measurement noise, from the features alone.

The second difference of the feature stream, s_t - 2 s_(t-1) + s_(t-2), cancels any motion of
constant velocity and leaves 6 sigma^2 of white noise. Its median absolute value over a window is
robust to the ticks where the motion does change (start, stop, a gated frame), so
    sigma_i = 1.4826 median |d2_i| / sqrt(6)
is the one-frame noise of feature i, whatever the camera, the point count or the stream.
Only new clouds count: a control tick that reuses the last cloud adds no sample.
"""

from __future__ import annotations

from collections import deque

import numpy as np

MAD_TO_SIGMA = 1.4826


class FeatureNoise:
    """
    sigma (m,) of each feature's one-frame noise.

    None until `min_samples` second differences.
    """

    def __init__(self, window: int = 60, min_samples: int = 8):
        self.window, self.min_samples = window, min_samples
        self.reset()

    def reset(self):
        self.recent = deque(maxlen=2)  # the last two feature vectors
        self.d2 = deque(maxlen=self.window)  # |second differences|, (m,) each
        self.sigma = None

    def update(self, s: np.ndarray):
        """
        Add the features of one cloud.

        The same cloud again (a tick with no new cloud gives identical features) is not a new
        sample. Returns sigma (m,) or None.
        """
        s = np.asarray(s, float)
        if self.recent and np.array_equal(s, self.recent[-1]):
            return self.sigma
        if len(self.recent) == 2:
            self.d2.append(np.abs(s - 2 * self.recent[1] + self.recent[0]))
            if len(self.d2) >= self.min_samples:
                self.sigma = (
                    MAD_TO_SIGMA * np.median(np.asarray(self.d2), axis=0) / np.sqrt(6.0) + 1e-15
                )
        self.recent.append(s)
        return self.sigma
