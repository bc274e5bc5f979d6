"""The online feature-noise estimate behind controller.law = calibrated."""

import numpy as np

from modal_servo.core.feature_noise import FeatureNoise


def test_noise_is_estimated_through_steady_motion():
    rng = np.random.default_rng(0)
    sigma = np.array([1e-4, 1e-3, 1e-2])
    noise = FeatureNoise(window=200)
    for t in range(400):  # a ramp of 5 noise sigmas per tick, plus one step in the middle
        s = 5 * sigma * t + (10 * sigma if t > 200 else 0) + rng.normal(0, sigma)
        est = noise.update(s)
    np.testing.assert_allclose(est, sigma, rtol=0.15)


def test_unknown_until_enough_samples():
    noise = FeatureNoise(min_samples=8)
    assert all(noise.update(np.ones(3) * i) is None for i in range(9))
    assert noise.update(np.ones(3) * 9) is not None


def test_a_cloud_used_twice_is_one_sample():
    """
    servo_node's timer can tick twice on one cloud.

    Repeats must not make the noise look smaller.
    """
    rng = np.random.default_rng(1)
    once, twice = FeatureNoise(window=400), FeatureNoise(window=400)
    for _ in range(300):
        s = rng.normal(0, 1e-3, 4)
        once.update(s)
        twice.update(s)
        twice.update(s)
    np.testing.assert_allclose(twice.sigma, once.sigma)
