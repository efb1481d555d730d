"""Sensor error models: statistics within sampling tolerance, seeding, order of effects."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from testbed.world.sensor_models import SensorErrors

N = 20000
IDEAL = np.broadcast_to(np.array([0.3, -0.7, 9.8]), (N, 4, 3)).copy()


def test_white_noise_std_and_mean():
    e = SensorErrors.draw(1, noise_std=1e-10)
    f, sat = e.apply(IDEAL, seed=1)
    w = f - IDEAL
    assert not sat.any()
    # std within 4 sigma of its sampling error (sigma/sqrt(2N)) over all 12N values.
    n = w.size
    assert np.std(w) == pytest.approx(1e-10, abs=4e-10 / np.sqrt(2 * n))
    assert abs(w.mean()) < 4e-10 / np.sqrt(n)
    # White: lag-1 autocorrelation ~ 0.
    x = w[:, 0, 0]
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 4 / np.sqrt(N)


def test_noise_stream_depends_on_seed_only():
    a, _ = SensorErrors.draw(5, noise_std=1e-10).apply(IDEAL[:100], seed=5)
    b, _ = SensorErrors.draw(5, noise_std=1e-10, bias_max=1e-6).apply(IDEAL[:100], seed=5)
    c, _ = SensorErrors.draw(6, noise_std=1e-10).apply(IDEAL[:100], seed=6)
    bias = SensorErrors.draw(5, bias_max=1e-6).bias
    np.testing.assert_allclose(b - bias, a, atol=1e-15)  # switching biases on keeps noise
    assert np.abs(a - c).max() > 1e-11


def test_biases_uniform_and_constant():
    draws = np.array([SensorErrors.draw(s, bias_max=2e-6).bias for s in range(400)])
    assert np.abs(draws).max() <= 2e-6
    # Uniform on [-a, a]: variance a^2/3.
    assert np.std(draws) == pytest.approx(2e-6 / np.sqrt(3), rel=0.05)
    e = SensorErrors.draw(3, bias_max=2e-6)
    f, _ = e.apply(IDEAL[:50], seed=3)
    np.testing.assert_allclose(f - IDEAL[:50], np.broadcast_to(e.bias, (50, 4, 3)), atol=1e-15)


def test_scale_factor_multiplies_each_axis():
    e = SensorErrors.draw(2, scale_factor_std=1e-4)
    f, _ = e.apply(IDEAL[:3], seed=2)
    np.testing.assert_allclose(f[0], IDEAL[0] * (1 + e.scale), rtol=1e-15)
    draws = np.array([SensorErrors.draw(s, scale_factor_std=1e-4).scale for s in range(300)])
    assert np.std(draws) == pytest.approx(1e-4, rel=0.05)


def test_misalignment_reads_the_vector_in_turned_axes():
    e = SensorErrors.draw(4, misalignment_std=1e-3)
    f, _ = e.apply(IDEAL[:1], seed=4)
    for k in range(4):
        rot = Rotation.from_rotvec(e.misalignment[k])
        np.testing.assert_allclose(f[0, k], rot.inv().apply(IDEAL[0, k]), rtol=1e-14)
        assert np.linalg.norm(f[0, k]) == pytest.approx(np.linalg.norm(IDEAL[0, k]), rel=1e-14)


def test_quantization_rounds_to_the_lsb():
    lsb = 1e-6
    e = SensorErrors.draw(1, noise_std=1e-5, quantization=lsb)
    f, _ = e.apply(IDEAL[:2000], seed=1)
    k = f / lsb
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    # Uniform rounding error on top of the noise: total variance sigma^2 + lsb^2/12.
    assert np.std(f - IDEAL[:2000]) == pytest.approx(np.sqrt(1e-10 + lsb**2 / 12), rel=0.05)


def test_saturation_clips_and_flags():
    e = SensorErrors.draw(1, saturation=5.0)
    f, sat = e.apply(IDEAL[:10], seed=1)
    assert sat[..., 2].all() and not sat[..., :2].any()
    np.testing.assert_array_equal(f[..., 2], 5.0)


def test_ideal_is_the_identity():
    f, sat = SensorErrors.none().apply(IDEAL[:10], seed=0)
    np.testing.assert_array_equal(f, IDEAL[:10])
    assert not sat.any()
