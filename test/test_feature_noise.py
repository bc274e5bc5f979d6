"""The online feature-noise estimate behind controller.law = noise_floor."""

import numpy as np

from modal_servo.core.control.feature_noise import FeatureNoise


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


def test_a_feature_that_reads_the_same_value_is_floored_at_its_blocks_noise():
    """An exactly constant feature (an empty region, once frozen at its goal) had sigma 1e-15."""
    rng = np.random.default_rng(2)
    noise = FeatureNoise(blocks=[slice(0, 4), slice(4, 6)])
    for _ in range(60):
        s = rng.normal(0, 1e-3, 6)
        s[0], s[4] = 0.0, 0.0  # one frozen feature in each block
        noise.update(s)
    sigma = noise.sigma
    assert sigma[0] >= 0.05 * np.median(sigma[:4]) > 1e-5
    assert sigma[4] > 0.02 * sigma[5]  # 0.05 x the median of (0, sigma_5)
    np.testing.assert_allclose(sigma[1:4], 1e-3, rtol=0.35)  # the others keep their own


def test_clouds_without_data_add_no_sample():
    rng = np.random.default_rng(3)
    noise = FeatureNoise()
    for t in range(60):
        s = rng.normal(0, 1e-3, 2)
        s[1] = np.nan if t % 3 else s[1]  # the second feature seen one cloud in three
        noise.update(s)
    assert np.isnan(noise.sigma[1])  # never three fresh clouds in a row: no second difference
    np.testing.assert_allclose(noise.sigma[0], 1e-3, rtol=0.35)


def test_features_with_gaps_take_the_median_of_the_samples_they_have():
    rng = np.random.default_rng(3)
    noise = FeatureNoise(window=40, min_samples=8)
    stream = rng.normal(0.0, 1.0, (40, 6))
    stream[rng.random((40, 6)) < 0.15] = np.nan  # clouds that saw no data there
    stream[:, 5] = np.nan  # a feature never seen
    stream[5:, 4] = np.nan  # a feature seen too seldom
    for s in stream:
        noise.update(s)
    d2 = np.abs(stream[2:] - 2 * stream[1:-1] + stream[:-2])  # 38 samples, all in the window
    counted = np.isfinite(d2).sum(axis=0)
    assert counted[0] >= 8 and counted[4] < 8
    expected = 1.4826 * np.nanmedian(d2[:, :4], axis=0) / np.sqrt(6.0)
    np.testing.assert_allclose(noise._median()[:4], expected)
    assert np.isnan(noise._median()[4:]).all()


def test_the_window_keeps_the_latest_samples_only():
    """After loud clouds, a window of quiet ones: sigma is the median of the quiet ones alone."""
    rng = np.random.default_rng(5)
    noise = FeatureNoise(window=60, min_samples=8)
    loud, quiet = rng.normal(0.0, 1.0, (80, 2)), rng.normal(0.0, 1e-3, (62, 2))
    for s in loud:
        noise.update(s)
    before = noise.sigma.copy()
    for s in quiet:
        noise.update(s)
    d2 = np.abs(quiet[2:] - 2 * quiet[1:-1] + quiet[:-2])  # the last 60 second differences
    np.testing.assert_allclose(noise.sigma, 1.4826 * np.median(d2, axis=0) / np.sqrt(6.0))
    assert (before > 100 * noise.sigma).all()
