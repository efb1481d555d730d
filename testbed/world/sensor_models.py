"""Newtonmeter error models applied to ideal readings, all seeded.

A reading of newtonmeter k (axes x, y, z) is, in this order,

    f_meas = sat(quant((I + S_k) R_k' f + b_k + w))

with R_k = exp(Phi(m_k)) the small rotation of the sensor axes from the body axes,
S_k = diag of scale-factor errors, b_k a constant bias, w white Gaussian noise, quant
rounding to the LSB and sat clipping to the range (clipped components are flagged).
Arm-length errors are not a readout effect: the navigator is told rho* instead of the
true rho (see nav.toml).

Each model draws from its own random stream, keyed by (seed, model), so switching one
model on or off leaves the others' draws unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

# Stream keys: fixed forever, so a seed means the same draws in every version.
STREAM_BIAS, STREAM_SCALE, STREAM_MISALIGN, STREAM_NOISE, STREAM_ANOMALY, STREAM_OMEGA0 = (
    1, 2, 3, 4, 5, 6,
)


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
    """

    bias: NDArray[np.float64]
    scale: NDArray[np.float64]
    misalignment: NDArray[np.float64]
    noise_std: float = 0.0
    quantization: float = 0.0
    saturation: float = 0.0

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
    ) -> SensorErrors:
        """Draw the constant parameters for ``seed`` (uniform biases, Gaussian rest)."""
        return cls(
            bias=rng(seed, STREAM_BIAS).uniform(-bias_max, bias_max, (4, 3)),
            scale=rng(seed, STREAM_SCALE).normal(0.0, scale_factor_std, (4, 3)),
            misalignment=rng(seed, STREAM_MISALIGN).normal(0.0, misalignment_std, (4, 3)),
            noise_std=noise_std,
            quantization=quantization,
            saturation=saturation,
        )

    def apply(
        self, ideal: NDArray[np.float64], seed: int, noise: np.random.Generator | None = None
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
