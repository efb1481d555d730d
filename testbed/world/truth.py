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


def cube_positions() -> NDArray[np.float64]:
    """The 24 rotations of a cube (every body axis up or down, four headings), (24, 3, 3).

    In a path from the identity on which each next one is the nearest unvisited (90 or
    120 degrees), as a multi-position calibration visits them (IEEE Std 1293).
    """
    group = Rotation.create_group("O").as_matrix()
    left = list(range(len(group)))
    start = int(np.argmin([np.abs(g - np.eye(3)).sum() for g in group]))
    order = [start]
    left.remove(start)
    while left:
        cur = group[order[-1]]
        angles = [Rotation.from_matrix(cur.T @ group[i]).magnitude() for i in left]
        nxt = left[int(np.argmin(np.round(angles, 9)))]
        order.append(nxt)
        left.remove(nxt)
    return np.round(group[order])


@dataclass(frozen=True)
class PositionsMotion(Motion):
    """A multi-position table: held on the Earth at each position, turned between them.

    Position k's attitude is ``C_k = C0 P_k`` (``positions`` (K, 3, 3) body rotations,
    cycled); it is held for ``dwell`` s (omega = C_k' u_J: fixed relative to J), then
    turned to the next about the fixed body axis e_k of ``C_k' C_(k+1)`` by the angle
    ``phi(x) = Phi (x - sin(2 pi x) / (2 pi))``, x = tau / move over ``move`` s, whose
    rate and acceleration are zero at both ends. Absolute rate, body axes:
    ``omega = e_k phi' + R(e_k phi)' C_k' u_J``.
    """

    mat_je0: NDArray[np.float64]
    earth_rate: NDArray[np.float64]
    positions: NDArray[np.float64]
    dwell: float
    move: float

    def _segments(self, t: NDArray):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        period = self.dwell + self.move
        seg = np.floor(t / period).astype(int)
        tau = t - seg * period
        k = len(self.positions)
        c_a = self.mat_je0 @ self.positions[seg % k]
        c_b = self.mat_je0 @ self.positions[(seg + 1) % k]
        turn = Rotation.from_matrix(np.swapaxes(c_a, 1, 2) @ c_b).as_rotvec()
        total = np.linalg.norm(turn, axis=1)
        axis = turn / np.where(total > 0, total, 1.0)[:, None]
        x = np.clip((tau - self.dwell) / self.move, 0.0, 1.0)
        moving = tau > self.dwell
        phi = np.where(moving, total * (x - np.sin(2 * np.pi * x) / (2 * np.pi)), 0.0)
        dphi = np.where(moving, total * (1 - np.cos(2 * np.pi * x)) / self.move, 0.0)
        ddphi = np.where(moving, total * 2 * np.pi * np.sin(2 * np.pi * x) / self.move**2,
                         0.0)
        rot = Rotation.from_rotvec(axis * phi[:, None]).as_matrix()
        u_b = np.einsum("nji,nkj,k->ni", rot, c_a, self.earth_rate)  # R' C_k' u_J
        return axis, dphi, ddphi, u_b

    def omega(self, t):
        """The absolute rate, shape (n, 3), s^-1."""
        axis, dphi, _, u_b = self._segments(t)
        return axis * dphi[:, None] + u_b

    def omega_dot(self, t):
        """Its derivative ``e phi'' - phi' e x (R' C_k' u_J)``, shape (n, 3), s^-2."""
        axis, dphi, ddphi, u_b = self._segments(t)
        return axis * ddphi[:, None] - dphi[:, None] * np.cross(axis, u_b)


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
