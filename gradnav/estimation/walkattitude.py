"""The walk's and the constants' share of the attitude integral Psi (issue 19).

Psi is integrated from omega* less the constants, so the rate walk W of omega* turns it
by ``eps(t) = int Psi W dt`` (body axes at t0) and a change d theta of the constants by
``-G d theta``, ``G = int Psi [I, r_j] dt`` (:func:`attitude_sensitivity`). Both grow with
the record: eps is a double integral of the readings' noise, ~T^1.5 (0.003" at 150 s,
0.02" at 600 s, 0.7" at 1 h). :class:`WalkAttitudeSRIF` carries (W, eps, constants)
through a record exactly; the smoothed fit's last steps
(:func:`gradnav.estimation.smoother.smooth`) and the online navigator
(:mod:`gradnav.live.online`) both use it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgeqrf, dtrtri

W_SCALE = 1e-10
"""Typical size of the random-walk rate error, s^-1; the solvers work in units of it."""


def step_roots(q: NDArray, step_var: ArrayLike | None, n: int) -> list[NDArray]:
    """Upper square roots S_k of the walk steps' information (scaled), ``S'S = Q_k^-1``."""
    one = np.linalg.cholesky(np.linalg.inv(q / W_SCALE**2)).T
    out = [one] * (n - 1)
    if step_var is not None:
        extra = np.asarray(step_var, dtype=float)
        for k in np.flatnonzero(np.any(extra > 0, axis=1)):
            out[k] = np.linalg.cholesky(np.linalg.inv(
                (q + extra[k, :, None] * np.eye(3)) / W_SCALE**2)).T
    return out


def attitude_sensitivity(psi: NDArray, r: NDArray, h: float) -> NDArray[np.float64]:
    """``G_k = int_t0^t_k Psi [I, r_1 .. r_m] dt`` (trapezoid), shape (n, 3, 3 + m).

    Psi_k turns by ``-G_k d theta`` (t0 body axes, rad) when Delta omega0 and c change
    by ``d theta``: they are subtracted from the rate it integrates.
    """
    n, m = len(psi), r.shape[1]
    rate = np.concatenate([psi, np.einsum("kab,kjb->kaj", psi, r)], axis=2)  # (n, 3, 3+m)
    g = np.zeros((n, 3, 3 + m))
    g[1:] = np.cumsum(0.5 * h * (rate[1:] + rate[:-1]), axis=0)
    return g


class WalkAttitudeSRIF:
    """Square-root information filter over ``x_k = (w_k, e_k, theta)``, exact in e.

    The walk w (units of :data:`W_SCALE`) steps by ``d_k ~ N(0, Q_k)``; its attitude
    integral e (units of ``h W_SCALE``, t0 body axes) follows it by the trapezoid rule,
    ``e_k = e_(k-1) + (Psi_(k-1) w_(k-1) + Psi_k w_k) / 2``, with no noise of its own:
    the step substitutes ``e_(k-1)`` in the information rows (so e stays exactly the
    integral of w; a noise-free state needs no inverse of its step covariance, which
    is where the normal equations of the double integral lose ~16 digits over 1 h).
    Then ``w_(k-1)`` is eliminated by one Householder QR with the step's rows and the
    sample's rows, so R stays (6 + p) x (6 + p). ``w_0 = e_0 = 0`` enter as rows of
    weight :attr:`ANCHOR` (a prior sigma of 1e-6 of their units: 1e-16 s^-1 and
    1e-18 rad), theta's prior as :class:`gradnav.live.online.WalkSRIF`'s.

    Parameters
    ----------
    p : int
        Number of constants theta.
    prior_precision : array_like, shape (p,) or (p, p)
        Prior precision on theta: its diagonal (0: none), or a whole information matrix
        (what an earlier part of the record told, :class:`~gradnav.estimation.matching.
        Prior`).
    theta_now : array_like, shape (p,)
        The constants' current values.
    prior_mean : array_like, shape (p,), optional
        The prior's mean (0 if omitted), in theta's units.
    """

    ANCHOR = 1e6

    def __init__(self, p: int, prior_precision: ArrayLike, theta_now: ArrayLike,
                 prior_mean: ArrayLike | None = None) -> None:
        self.p = int(p)
        nx = 6 + self.p
        info = np.asarray(prior_precision, dtype=float)
        mean = np.zeros(self.p) if prior_mean is None else np.asarray(prior_mean, dtype=float)
        if info.ndim == 1:
            root = np.diag(np.sqrt(info))
        else:  # an upper-triangular root of a positive semi-definite matrix: R'R = info
            w, v = np.linalg.eigh(0.5 * (info + info.T))
            root = np.linalg.qr(np.sqrt(np.maximum(w, 0.0))[:, None] * v.T, mode="r")
        self._rz = np.zeros((nx, nx + 1))
        self._rz[:6, :6] = self.ANCHOR * np.eye(6)
        self._rz[6:, 6:nx] = root
        self._rz[6:, nx] = root @ (mean - np.asarray(theta_now, dtype=float))
        self._a = np.zeros((nx + 3 + 6, nx + 4), order="F")
        self._up = np.triu(np.ones((nx, nx + 1)))
        self.n = 0

    def update(self, rows: NDArray | None, s_step: NDArray | None,
               psi_prev: NDArray | None, psi_k: NDArray) -> float:
        """Sample k: the step from k - 1 (not at k = 0), then its rows.

        Returns what the sample adds to the least-squares cost at the new optimum (as
        :meth:`gradnav.live.online.WalkSRIF.update`).

        Parameters
        ----------
        rows : ndarray, shape (e, 6 + p + 1), or None
            ``[Jw_k, Je_k, Jt_k, r_k]`` whitened (None: no measurement).
        s_step : ndarray, shape (3, 3)
            Upper square root of the step's information (``S'S = Q^-1``).
        psi_prev, psi_k : ndarray, shape (3, 3)
            Psi at samples k - 1 and k.
        """
        nx = 6 + self.p
        e = 0 if rows is None else len(rows)
        if self.n == 0:  # x_0 itself: the anchor rows and the first sample's
            self.n = 1
            if not e:
                return 0.0
            t = _qr_r(np.vstack([self._rz, rows]))
            self._rz = t[:nx] * self._up
            return float(t[nx, nx]) ** 2
        a, rz = self._a, self._rz
        re = rz[:, 3:6]
        # columns (w_(k-1), w_k, e_k, theta, z): e_(k-1) = e_k - (P w_(k-1) + P_k w_k)/2
        a[:nx, :3] = rz[:, :3] - 0.5 * re @ psi_prev
        a[:nx, 3:6] = -0.5 * re @ psi_k
        a[:nx, 6:] = rz[:, 3:]
        a[nx:nx + 3, :3] = -s_step
        a[nx:nx + 3, 3:6] = s_step
        a[nx:nx + 3, 6:] = 0.0
        if e:
            a[nx + 3:nx + 3 + e, :3] = 0.0
            a[nx + 3:nx + 3 + e, 3:] = rows
        t = _qr_r(a[:nx + 3 + e])
        self._rz = t[3:3 + nx, 3:] * self._up
        self.n += 1
        return float(t[nx + 3, nx + 3]) ** 2 if e else 0.0

    def shift(self) -> NDArray[np.float64]:
        """Move the origin to the estimate: returns it (:meth:`solution`'s x), then z = 0."""
        x, _ = self.solution()
        self._rz[:, -1] = 0.0
        return x

    def solution(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The least-squares x_k = (w_k, e_k, theta) and its covariance."""
        nx = 6 + self.p
        r, z = self._rz[:, :nx], self._rz[:, nx]
        d = np.abs(np.diag(r))
        if not np.all(np.isfinite(r)) or np.min(d) <= 1e-14 * np.max(d):
            raise np.linalg.LinAlgError("singular information in the attitude pass")
        rinv, info = dtrtri(r)
        if info:
            raise np.linalg.LinAlgError(f"triangular inverse failed (LAPACK info {info})")
        return rinv @ z, rinv @ rinv.T


def _qr_r(a: NDArray) -> NDArray[np.float64]:
    """The triangular factor of a's Householder QR (upper part meaningful)."""
    qr, _, _, info = dgeqrf(a)
    if info:
        raise np.linalg.LinAlgError(f"QR failed (LAPACK info {info})")
    return qr
