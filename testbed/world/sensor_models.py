"""Newtonmeter error models applied to ideal readings, all seeded.

A reading of newtonmeter k (axes x, y, z) is, in this order,

    f_meas = sat(quant((I + S_k) R_k' f + b_k + d_k(t) + w))

with R_k = exp(Phi(m_k)) the small rotation of the sensor axes from the body axes,
S_k = diag of scale-factor errors, b_k a constant bias, d_k(t) its drift (zero at the
first sample), w white Gaussian noise, quant rounding to the LSB and sat clipping to the
range (clipped components are flagged). Arm-length errors are not a readout effect: the
navigator is told rho* instead of the true rho (see nav.toml).

The drift has the two terms a datasheet's Allan deviation curve gives, independent on
each of the twelve axes (:class:`DriftState`):

bias instability B (m/s^2)
    flicker (1/f) noise, whose Allan deviation is flat at ``sqrt(2 ln 2 / pi) B =
    0.664 B`` (IEEE Std 952: the two-sided PSD is ``B^2 / (2 pi f)``, the one-sided
    ``B^2 / (pi f)``). It is the sum of :data:`FLICKER_PER_DECADE` first-order
    Gauss–Markov processes per decade of correlation time from :data:`FLICKER_TAU_S`
    ``[0]`` to ``[1]``, each of variance ``B^2 ln 10 / (pi d)`` (d per decade): their
    one-sided PSDs ``4 s^2 tau / (1 + (2 pi f tau)^2)`` sum to ``B^2 / (pi f)`` between
    ``1 / (2 pi tau_max)`` and ``1 / (2 pi tau_min)``, so the Allan deviation is 0.664 B
    within 3 % from ~30 tau_min to ~tau_max / 3 (the sum of the processes' exact
    Allan variances says so; it falls off outside);
bias random walk K (m/s^2/sqrt(s), "acceleration random walk")
    a Wiener process, increments ``N(0, K^2 h)`` per sample: Allan deviation
    ``K sqrt(tau / 3)``.

The white noise ``noise_std`` sigma per sample is the velocity random walk
``N = sigma sqrt(h)`` (m/s/sqrt(s)): Allan deviation ``N / sqrt(tau)``.
tests/test_sensor_models.py checks all three against allantools' overlapping Allan
deviation.

Each model draws from its own random stream, keyed by (seed, model), so switching one
model on or off leaves the others' draws unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

# Stream keys: fixed forever, so a seed means the same draws in every version.
STREAM_BIAS, STREAM_SCALE, STREAM_MISALIGN, STREAM_NOISE, STREAM_ANOMALY, STREAM_OMEGA0 = (
    1, 2, 3, 4, 5, 6,
)
STREAM_INSTABILITY, STREAM_RANDOM_WALK = 7, 8

#: Correlation times spanned by the bias instability's Gauss–Markov processes, s: its
#: Allan deviation is flat (0.664 B, within 3 %) from ~3 s to ~3000 s (module docstring).
FLICKER_TAU_S = (0.1, 1e4)
#: Gauss–Markov processes per decade of correlation time.
FLICKER_PER_DECADE = 3

#: sqrt(2 ln 2 / pi): the Allan deviation of flicker noise per unit bias instability.
FLICKER_ADEV = float(np.sqrt(2.0 * np.log(2.0) / np.pi))


def flicker_taus() -> NDArray[np.float64]:
    """The bias instability's correlation times, s, log-spaced (:data:`FLICKER_TAU_S`)."""
    lo, hi = np.log10(FLICKER_TAU_S)
    n = int(round((hi - lo) * FLICKER_PER_DECADE)) + 1
    return np.logspace(lo, hi, n)


class DriftState:
    """The bias drift of one run's twelve axes, continued call by call.

    Parameters
    ----------
    seed : int
        The run's seed (streams :data:`STREAM_INSTABILITY`, :data:`STREAM_RANDOM_WALK`).
    sample_step : float
        h, s.
    bias_instability : float
        B, m/s^2 (0: none).
    bias_random_walk : float
        K, m/s^2/sqrt(s) (0: none).
    keep : bool
        Keep every value handed out (:attr:`history`: the truth's ``bias_drift``).

    :meth:`next` of n samples, called any number of times, gives the same values as one
    call over all of them (the streams and the processes' states continue), so the live
    world and ``testbed simulate`` draw the same drift. The drift is zero at sample 0:
    the bias there is the instrument's own.
    """

    def __init__(self, seed: int, sample_step: float, bias_instability: float = 0.0,
                 bias_random_walk: float = 0.0, keep: bool = False) -> None:
        h = float(sample_step)
        self.taus = flicker_taus()
        self._a = np.exp(-h / self.taus)  # (M,)
        var = bias_instability**2 * np.log(10.0) / (np.pi * FLICKER_PER_DECADE)
        self._s = np.sqrt(var * (1.0 - self._a**2))  # each step's innovation
        self._sd = float(np.sqrt(var))
        self._k = float(bias_random_walk) * np.sqrt(h)
        self._gi = rng(seed, STREAM_INSTABILITY) if bias_instability > 0 else None
        self._gw = rng(seed, STREAM_RANDOM_WALK) if bias_random_walk > 0 else None
        self._x: NDArray | None = None  # the Gauss-Markov states (12, M)
        self._x0: NDArray | None = None  # their sum at sample 0 (12,)
        self._w = np.zeros(12)  # the random walk
        self._kept: list[NDArray] | None = [] if keep else None

    @property
    def history(self) -> NDArray[np.float64]:
        """Every drift value handed out so far, (n, 4, 3) m/s^2 (with ``keep``)."""
        if self._kept is None:
            raise RuntimeError("this DriftState keeps no history (keep=False)")
        return np.concatenate(self._kept) if self._kept else np.zeros((0, 4, 3))

    def next(self, n: int) -> NDArray[np.float64]:
        """The drift of the next ``n`` samples, (n, 4, 3) m/s^2."""
        out = np.zeros((n, 12))
        if self._gi is not None:
            m = len(self.taus)
            z = self._gi.normal(0.0, 1.0, (n, 12, m))
            start = 0
            if self._x is None:  # stationary start: the process has run forever
                self._x = z[0] * self._sd
                self._x0 = self._x.sum(axis=1)
                out[0] = 0.0
                start = 1
            if start < n:
                # x_k = a x_(k-1) + s z_k for each process: lfilter's first-order recursion
                # (the same products and sums in any split of the record into calls)
                a, sc = self._a, self._s
                x = np.empty((n - start, 12, m))
                for j in range(m):
                    x[:, :, j], _ = lfilter([sc[j]], [1.0, -a[j]], z[start:, :, j], axis=0,
                                            zi=(a[j] * self._x[:, j])[None])
                out[start:] = x.sum(axis=2) - self._x0
                self._x = x[-1].copy()
        if self._gw is not None:
            steps = self._gw.normal(0.0, 1.0, (n, 12)) * self._k
            w = self._w
            for i in range(n):
                out[i] += w
                w = w + steps[i]
            self._w = w
        out = out.reshape(n, 4, 3)
        if self._kept is not None:
            self._kept.append(out.copy())
        return out


def rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of one error model's draws for ``seed``."""
    return np.random.default_rng([seed, stream])


@dataclass(frozen=True)
class SensorErrors:
    """Drawn error parameters of the four newtonmeters.

    Attributes
    ----------
    bias : ndarray, shape (4, 3)
        m/s^2.
    scale : ndarray, shape (4, 3)
        Scale-factor errors (dimensionless).
    misalignment : ndarray, shape (4, 3)
        Rotation vectors of the sensor axes relative to the body, rad.
    noise_std, quantization, saturation : float
        m/s^2 (0 means off).
    bias_instability : float
        B, m/s^2 (0: none; :class:`DriftState`).
    bias_random_walk : float
        K, m/s^2/sqrt(s) (0: none).
    """

    bias: NDArray[np.float64]
    scale: NDArray[np.float64]
    misalignment: NDArray[np.float64]
    noise_std: float = 0.0
    quantization: float = 0.0
    saturation: float = 0.0
    bias_instability: float = 0.0
    bias_random_walk: float = 0.0

    @property
    def drifts(self) -> bool:
        """Whether the biases drift."""
        return self.bias_instability > 0 or self.bias_random_walk > 0

    def drift_state(self, seed: int, sample_step: float, keep: bool = False) -> DriftState:
        """A run's drift, from its first sample (:class:`DriftState`)."""
        return DriftState(seed, sample_step, self.bias_instability, self.bias_random_walk,
                          keep)

    @classmethod
    def none(cls) -> SensorErrors:
        """Ideal sensors."""
        z = np.zeros((4, 3))
        return cls(bias=z, scale=z.copy(), misalignment=z.copy())

    @classmethod
    def draw(
        cls,
        seed: int,
        bias_max: float = 0.0,
        scale_factor_std: float = 0.0,
        misalignment_std: float = 0.0,
        noise_std: float = 0.0,
        quantization: float = 0.0,
        saturation: float = 0.0,
        bias_instability: float = 0.0,
        bias_random_walk: float = 0.0,
    ) -> SensorErrors:
        """Draw the constant parameters for ``seed`` (uniform biases, Gaussian rest)."""
        return cls(
            bias=rng(seed, STREAM_BIAS).uniform(-bias_max, bias_max, (4, 3)),
            scale=rng(seed, STREAM_SCALE).normal(0.0, scale_factor_std, (4, 3)),
            misalignment=rng(seed, STREAM_MISALIGN).normal(0.0, misalignment_std, (4, 3)),
            noise_std=noise_std,
            quantization=quantization,
            saturation=saturation,
            bias_instability=bias_instability,
            bias_random_walk=bias_random_walk,
        )

    def apply(
        self, ideal: NDArray[np.float64], seed: int, noise: np.random.Generator | None = None,
        drift: DriftState | None = None, sample_step: float | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Turn ideal readings into measured ones.

        Parameters
        ----------
        ideal : ndarray, shape (n, 4, 3)
            Ideal specific force in the body-aligned site axes, m/s^2.
        seed : int
            Seed of the noise stream.
        noise : numpy.random.Generator, optional
            The noise stream to continue (``rng(seed, STREAM_NOISE)`` once, then handed
            sample by sample: the draws are the same as one call over all samples).
        drift : DriftState, optional
            The drift to continue (as ``noise``); a drifting model without one starts
            its own, which needs ``sample_step``.
        sample_step : float, optional
            h, s: for a drift started here.

        Returns
        -------
        readings : ndarray, shape (n, 4, 3)
            m/s^2.
        saturated : ndarray of bool, shape (n, 4, 3)
            Components clipped by the range.
        """
        rot = Rotation.from_rotvec(self.misalignment).as_matrix()  # (4, 3, 3)
        # The sensor axes are turned by R_k: it reads the ideal vector's coordinates in
        # them, R_k' f.
        f = np.einsum("kji,nkj->nki", rot, ideal)
        f = f * (1.0 + self.scale) + self.bias
        if self.drifts:
            if drift is None:
                if sample_step is None:
                    raise ValueError("drifting biases need the sample step (or a DriftState)")
                drift = self.drift_state(seed, sample_step)
            f = f + drift.next(len(f))
        if self.noise_std > 0:
            gen = rng(seed, STREAM_NOISE) if noise is None else noise
            f = f + gen.normal(0.0, self.noise_std, f.shape)
        if self.quantization > 0:
            f = np.round(f / self.quantization) * self.quantization
        saturated = np.zeros(f.shape, dtype=bool)
        if self.saturation > 0:
            saturated = np.abs(f) > self.saturation
            f = np.clip(f, -self.saturation, self.saturation)
        return f, saturated
