"""Truth trajectories of prescribed motions: attitude, absolute rate and its derivative.

A prescribed motion gives the absolute angular velocity omega(t) in body axes (and its
derivative analytically); the attitude mat_ie(t) is integrated from Psi' = Psi Phi(omega)
by classical RK4 on the unit quaternion with ``substeps`` steps per sample. With the
default 10 substeps of 1 ms the truncation error over 150 s of the paper's motion is
below the ~1e-13 that rounding accumulates over 1.5 million steps (tests/test_truth.py
checks order 4 on coarse steps and the agreement with 4x finer steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation


def mat_ij(earth_rate: NDArray, t: NDArray) -> NDArray[np.float64]:
    """Attitude of the geographic frame J in inertial space: rotation by |u| t about u.

    Parameters
    ----------
    earth_rate : ndarray, shape (3,)
        u_J (= u_I), rad/s.
    t : ndarray, shape (n,)
        s.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        ``mat_ij(t)``, J-coordinates to I-coordinates.
    """
    return Rotation.from_rotvec(np.outer(np.asarray(t, float), earth_rate)).as_matrix()


class Motion:
    """A prescribed absolute angular velocity law, body axes."""

    def omega(self, t: NDArray) -> NDArray[np.float64]:
        """Absolute rate omega(t), shape (n, 3), s^-1."""
        raise NotImplementedError

    def omega_dot(self, t: NDArray) -> NDArray[np.float64]:
        """Its time derivative, shape (n, 3), s^-2."""
        raise NotImplementedError


@dataclass(frozen=True)
class SineMotion(Motion):
    """omega_i = alpha_i sin(nu_i t) (paper §7)."""

    amplitude: NDArray[np.float64]
    frequency: NDArray[np.float64]

    def omega(self, t):
        """Omega = alpha sin(nu t), shape (n, 3), s^-1."""
        return np.asarray(self.amplitude) * np.sin(np.outer(t, self.frequency))

    def omega_dot(self, t):
        """Omega_dot = alpha nu cos(nu t), shape (n, 3), s^-2."""
        nu = np.asarray(self.frequency)
        return np.asarray(self.amplitude) * nu * np.cos(np.outer(t, nu))


@dataclass(frozen=True)
class ConstantMotion(Motion):
    """A constant absolute rate, body axes (the Earth-fixed body: omega = C' u_J)."""

    omega_body: NDArray[np.float64]

    def omega(self, t):
        """The constant rate, shape (n, 3), s^-1."""
        return np.broadcast_to(self.omega_body, (len(np.atleast_1d(t)), 3)).copy()

    def omega_dot(self, t):
        """Zero, shape (n, 3), s^-2."""
        return np.zeros((len(np.atleast_1d(t)), 3))


def _qdot(q: tuple, w: tuple) -> tuple:
    # 0.5 * q (x) (0, w), scalar first; plain floats are ~10x faster than numpy here.
    q0, q1, q2, q3 = q
    w1, w2, w3 = w
    return (
        0.5 * (-q1 * w1 - q2 * w2 - q3 * w3),
        0.5 * (q0 * w1 + q2 * w3 - q3 * w2),
        0.5 * (q0 * w2 - q1 * w3 + q3 * w1),
        0.5 * (q0 * w3 + q1 * w2 - q2 * w1),
    )


TRUTH_BLOCK = 4096
"""Samples whose substep rates :func:`integrate_attitude` evaluates at once."""


def integrate_attitude(
    motion: Motion, q0: NDArray, t: NDArray, substeps: int = 10
) -> NDArray[np.float64]:
    """Integrate the body quaternion q_ie over the sample times ``t``.

    Parameters
    ----------
    motion : Motion
        Absolute angular velocity law, body axes.
    q0 : ndarray, shape (4,)
        q_ie at ``t[0]``, scalar first.
    t : ndarray, shape (n,)
        Equally spaced sample times, s.
    substeps : int
        RK4 steps per sample interval.

    Returns
    -------
    ndarray, shape (n, 4)
        Unit quaternions q_ie(t), scalar first, sign-continuous.
    """
    t = np.asarray(t, float)
    n = len(t)
    out = np.empty((n, 4))
    out[0] = q0 / np.linalg.norm(q0)
    if n == 1:
        return out
    dt = (t[1] - t[0]) / substeps
    q = tuple(out[0])
    # omega at every half substep, vectorized, for a block of samples at a time: as
    # Python floats the whole record's would take ~5 KB a sample (1.7 GB for 1 h).
    per = 2 * substeps
    for lo in range(1, n, TRUTH_BLOCK):
        hi = min(lo + TRUTH_BLOCK, n)
        grid = t[0] + 0.5 * dt * np.arange(per * (lo - 1), per * (hi - 1) + 1)
        w = [tuple(row) for row in motion.omega(grid).tolist()]
        k = 0
        for i in range(lo, hi):
            for _ in range(substeps):
                wa, wm, wb = w[k], w[k + 1], w[k + 2]
                k1 = _qdot(q, wa)
                k2 = _qdot(tuple(a + 0.5 * dt * b for a, b in zip(q, k1, strict=True)), wm)
                k3 = _qdot(tuple(a + 0.5 * dt * b for a, b in zip(q, k2, strict=True)), wm)
                k4 = _qdot(tuple(a + dt * b for a, b in zip(q, k3, strict=True)), wb)
                q = tuple(
                    a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                    for a, b1, b2, b3, b4 in zip(q, k1, k2, k3, k4, strict=True)
                )
                k += 2
            norm = sum(c * c for c in q) ** 0.5
            q = tuple(c / norm for c in q)
            out[i] = q
    return out


@dataclass(frozen=True)
class PivotTrack:
    """The pivot O in the inertial world frame I at the sample times.

    Attributes
    ----------
    pos : ndarray, shape (n, 3)
        O - O_0 (O_0: its rest point, the world origin of the field), m.
    vel, acc : ndarray, shape (n, 3)
        Its inertial velocity (m/s) and acceleration (m/s^2).
    """

    pos: NDArray[np.float64]
    vel: NDArray[np.float64]
    acc: NDArray[np.float64]

    @classmethod
    def still(cls, n: int) -> PivotTrack:
        """A pivot at rest at O_0 over ``n`` samples."""
        return cls(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)))


@dataclass(frozen=True)
class Trajectory:
    """Truth of one run at the sample times.

    Attributes
    ----------
    t : ndarray, shape (n,)
        s.
    quat_ie : ndarray, shape (n, 4)
        Body attitude in inertial space, scalar first.
    omega, omega_dot : ndarray, shape (n, 3)
        Absolute angular rate (s^-1) and acceleration (s^-2), body axes.
    mat_je : ndarray, shape (n, 3, 3)
        C(t), body to ENU.
    pivot : PivotTrack or None
        The pivot's track; None: at rest at O_0 (a law that ignores carriages).
    """

    t: NDArray[np.float64]
    quat_ie: NDArray[np.float64]
    omega: NDArray[np.float64]
    omega_dot: NDArray[np.float64]
    mat_je: NDArray[np.float64]
    pivot: PivotTrack | None = None


def prescribed_trajectory(
    motion: Motion, mat_je0: NDArray, earth_rate: NDArray, t: NDArray, substeps: int = 10
) -> Trajectory:
    """Truth of a prescribed motion starting from ``C(t[0]) = mat_je0``.

    I coincides with J at t = 0, so ``mat_ie(t) = mat_ij(t) mat_je(t)``.
    """
    t = np.asarray(t, float)
    m_ij0 = mat_ij(earth_rate, t[:1])[0]
    q0 = Rotation.from_matrix(m_ij0 @ mat_je0).as_quat(scalar_first=True)
    q = integrate_attitude(motion, q0, t, substeps)
    m_ie = Rotation.from_quat(q, scalar_first=True).as_matrix()
    m_je = np.einsum("nji,njk->nik", mat_ij(earth_rate, t), m_ie)
    return Trajectory(t, q, motion.omega(t), motion.omega_dot(t), m_je)
