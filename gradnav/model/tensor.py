"""Gradiometric operations (paper §3): N, omega_dot*, T_E* and the invariants (4.1).

All functions take stacks: a leading sample axis (or none) before the last one or two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Index of the six upper-triangle components of a symmetric 3x3 tensor (row-major):
#: xx, xy, xz, yy, yz, zz.
TRIU = np.triu_indices(3)


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Phi(v): the skew matrix with ``Phi(v) @ p == cross(v, p)``.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Vectors.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"skew: expected vectors of shape (..., 3), got {v.shape}")
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(m: ArrayLike) -> NDArray[np.float64]:
    """Vector of the skew part: ``Phi(vee(M)) == (M - M') / 2``.

    Parameters
    ----------
    m : array_like, shape (..., 3, 3)
        Matrices.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    m = np.asarray(m, dtype=float)
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def sym(m: ArrayLike) -> NDArray[np.float64]:
    """Symmetric part ``(M + M') / 2``, shape (..., 3, 3)."""
    m = np.asarray(m, dtype=float)
    return 0.5 * (m + np.swapaxes(m, -1, -2))


def check_readings(specific_force: ArrayLike) -> NDArray[np.float64]:
    """Return readings as a float array (n, 4, 3) after checking shape and finiteness."""
    f = np.asarray(specific_force, dtype=float)
    if f.ndim != 3 or f.shape[1:] != (4, 3):
        raise ValueError(f"readings must have shape (n, 4, 3), got {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("readings contain NaN or infinite values")
    return f


def check_arms(arms: ArrayLike) -> NDArray[np.float64]:
    """Return arm lengths rho (3,), m, after checking they are positive and finite."""
    rho = np.asarray(arms, dtype=float)
    if rho.shape != (3,) or not np.all(np.isfinite(rho)) or np.any(rho <= 0):
        raise ValueError(f"arms must be 3 positive lengths in m, got {arms!r}")
    return rho


def differences(specific_force: ArrayLike) -> NDArray[np.float64]:
    """Raw difference matrices D = [a1 - a0, a2 - a0, a3 - a0] (columns).

    Parameters
    ----------
    specific_force : array_like, shape (n, 4, 3)
        Readings a_0..a_3, m/s^2.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        ``D[k, :, i] = a_{i+1} - a_0``, m/s^2.
    """
    f = check_readings(specific_force)
    return np.swapaxes(f[:, 1:, :] - f[:, :1, :], 1, 2)


def n_matrix(specific_force: ArrayLike, arms: ArrayLike) -> NDArray[np.float64]:
    """N = [n1 n2 n3], n_i = (a_i - a_0) / rho_i (paper §3).

    Parameters
    ----------
    specific_force : array_like, shape (n, 4, 3)
        m/s^2.
    arms : array_like, shape (3,)
        rho_i, m.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        s^-2. Noise-free, ``N = Phi(omega_dot) + Phi(omega)^2 - T_E`` (3.1).
    """
    return differences(specific_force) / check_arms(arms)


def omega_dot_star(n: ArrayLike) -> NDArray[np.float64]:
    """omega_dot* from (3.2): ``Phi(omega_dot*) = (N - N') / 2``; shape (..., 3), s^-2."""
    return vee(n)


def tensor_estimate(n: ArrayLike, omega: ArrayLike) -> NDArray[np.float64]:
    """T_E* of (3.4): ``-(N + N')/2 + Phi(omega*)^2``.

    Parameters
    ----------
    n : array_like, shape (..., 3, 3)
        N, s^-2.
    omega : array_like, shape (..., 3)
        omega*, absolute, body axes, s^-1.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Symmetric, s^-2.
    """
    w = skew(omega)
    return -sym(n) + w @ w


def invariants(t: ArrayLike) -> NDArray[np.float64]:
    """Invariants (4.1): I1 = -tr T, I2 = sum of principal 2x2 minors, I3 = -det T.

    Parameters
    ----------
    t : array_like, shape (..., 3, 3)
        Symmetric tensor, s^-2.

    Returns
    -------
    ndarray, shape (..., 3)
        (I1, I2, I3) in s^-2, s^-4, s^-6.
    """
    t = np.asarray(t, dtype=float)
    tr = np.trace(t, axis1=-2, axis2=-1)
    tr2 = np.einsum("...ij,...ji->...", t, t)
    return np.stack([-tr, 0.5 * (tr * tr - tr2), -np.linalg.det(t)], axis=-1)


def cofactors(t: ArrayLike) -> NDArray[np.float64]:
    """Matrix A of the cofactors A_ij of T, shape (..., 3, 3) (``d det T = sum A_ij dT_ij``)."""
    t = np.asarray(t, dtype=float)
    a = np.empty_like(t)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            # Cyclic index order gives the cofactor sign without (-1)^(i+j).
            a[..., i, j] = t[..., i1, j1] * t[..., i2, j2] - t[..., i1, j2] * t[..., i2, j1]
    return a
