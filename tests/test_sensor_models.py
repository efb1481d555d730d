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


# -- drift: the Allan deviation of the simulated readings against the datasheet -------

def _allan(series, h, taus, alpha):
    """Overlapping Allan variance of every column of ``series`` (n, k) (allantools),
    averaged over the k independent columns, and its two-sided 99.9 % chi-square bounds
    from Greenhall's equivalent degrees of freedom (noise type ``alpha``: 0 white,
    -1 flicker, -2 random walk of the measured quantity)."""
    import allantools
    from scipy.stats import chi2

    n, k = series.shape
    avar = np.mean([allantools.oadev(series[:, j], rate=1 / h, data_type="freq",
                                     taus=taus)[1] ** 2 for j in range(k)], axis=0)
    edf = np.array([k * allantools.edf_greenhall(alpha=alpha, d=2, m=int(round(t / h)),
                                                 N=n + 1, overlapping=True) for t in taus])
    lo, hi = chi2.ppf(0.0005, edf) / edf, chi2.ppf(0.9995, edf) / edf
    return avar, lo, hi


def test_allan_deviation_of_white_noise_is_the_velocity_random_walk():
    # sigma per sample at h: N = sigma sqrt(h), ADEV(tau) = N / sqrt(tau) exactly for
    # white samples averaged over tau
    from testbed.world.sensor_models import SensorErrors

    h, sigma, n = 0.01, 1e-10, 100_000
    f, _ = SensorErrors.draw(11, noise_std=sigma).apply(np.zeros((n, 4, 3)), seed=11)
    taus = np.array([0.1, 1.0, 10.0])
    avar, lo, hi = _allan(f.reshape(n, 12), h, taus, alpha=0)
    ratio = avar / (sigma**2 * h / taus)
    assert np.all((lo < ratio) & (ratio < hi)), (ratio, lo, hi)


def test_allan_deviation_of_the_bias_random_walk():
    # K sqrt(tau / 3) (IEEE Std 952): the discrete walk's exact Allan variance is
    # K^2 (tau/3 + h^2/(6 tau)), within 1e-4 of it here
    from testbed.world.sensor_models import DriftState

    h, k, n = 0.1, 2e-11, 100_000
    d = DriftState(12, h, bias_random_walk=k).next(n).reshape(n, 12)
    taus = np.array([1.0, 10.0, 100.0, 1000.0])
    avar, lo, hi = _allan(d, h, taus, alpha=-2)
    ratio = avar / (k**2 * taus / 3)
    assert np.all((lo < ratio) & (ratio < hi)), (ratio, lo, hi)


def test_allan_deviation_of_the_bias_instability_is_flat_at_0664_b():
    # Flicker: ADEV = sqrt(2 ln 2 / pi) B = 0.664 B. The Gauss-Markov sum that makes it
    # has its own exact Allan variance (the sum of each process's), flat to 3 % over
    # 3..3000 s (checked here too): the tolerance is that and the estimate's spread.
    from testbed.world.sensor_models import (
        FLICKER_ADEV,
        FLICKER_PER_DECADE,
        DriftState,
        flicker_taus,
    )

    b, h, n = 1e-9, 0.1, 100_000
    taus = np.array([3.0, 10.0, 100.0, 1000.0])
    var = b**2 * np.log(10.0) / (np.pi * FLICKER_PER_DECADE)
    x = taus[:, None] / flicker_taus()[None]
    exact = np.sum(var / x**2 * (4 * np.exp(-x) - np.exp(-2 * x) + 2 * x - 3), axis=1)
    model = exact / (FLICKER_ADEV * b) ** 2
    assert np.all(np.abs(np.sqrt(model) - 1) < 0.03), np.sqrt(model)
    d = DriftState(13, h, bias_instability=b).next(n).reshape(n, 12)
    avar, lo, hi = _allan(d, h, taus, alpha=-1)
    ratio = avar / (FLICKER_ADEV * b) ** 2
    assert np.all((lo * model.min() < ratio) & (ratio < hi * model.max())), (ratio, lo, hi)


def test_drift_is_the_same_sample_by_sample_and_whole():
    # the live world measures one sample at a time: the same draws, bit for bit
    from testbed.world.sensor_models import DriftState

    whole = DriftState(3, 0.01, 1e-9, 1e-11).next(200)
    one = DriftState(3, 0.01, 1e-9, 1e-11)
    parts = np.concatenate([one.next(1) for _ in range(150)] + [one.next(50)])
    assert np.array_equal(whole, parts)
    assert np.all(whole[0] == 0.0) and np.abs(whole[-1]).max() > 0


def test_drift_off_leaves_the_readings_bit_identical():
    from testbed.world.sensor_models import SensorErrors

    base = SensorErrors.draw(5, bias_max=1e-6, noise_std=1e-10)
    f0, _ = base.apply(IDEAL[:200], seed=5)
    f1, _ = SensorErrors.draw(5, bias_max=1e-6, noise_std=1e-10, bias_instability=0.0,
                              bias_random_walk=0.0).apply(IDEAL[:200], seed=5)
    assert np.array_equal(f0, f1)
    drifting = SensorErrors.draw(5, bias_max=1e-6, noise_std=1e-10, bias_random_walk=1e-11)
    f2, _ = drifting.apply(IDEAL[:200], seed=5, sample_step=0.01)
    # the drift is added, the noise stream untouched
    d = drifting.drift_state(5, 0.01).next(200)
    np.testing.assert_allclose(f2 - d, f0, atol=1e-17)
