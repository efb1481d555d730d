"""The online navigator's filter: a square-root information filter over a random walk.

:class:`WalkSRIF` keeps the information of ``x = (w_k, theta)`` as an upper-triangular
``[R | z]`` (Bierman's SRIF): each sample is one Householder QR of R, the walk's step
rows and the sample's rows, which eliminates ``w_(k-1)``, so R stays (3 + p) x (3 + p).
For a linear problem the constants and ``w_n`` it gives after the last sample *are* the
batch solution of :func:`gradnav.estimation.linear.solve_linear` (tests/test_online.py
checks it to rounding). :meth:`WalkSRIF.add_noise` lets some constants jump (a gap's
error of the attitude), and the prior may be any Gaussian (what a part before a split
told of the constants).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgeqrf, dtrtri, dtrtrs

__all__ = ["WalkSRIF"]


class WalkSRIF:
    """Square-root information filter of :func:`~gradnav.estimation.linear.solve_linear`.

    Minimizes ``sum_k |r_k - Jw_k w_k - Jt_k theta|^2 + sum_k |w_(k+1) - w_k - m_k|^2_(Q_k^-1)
    + sum_i P_i (theta_now_i + theta_i)^2`` with ``w_0 = 0``, one sample at a time:
    ``|R x - z|^2`` over ``x = (w_k, theta)`` holds everything seen so far.

    Parameters
    ----------
    p : int
        Number of constants theta.
    prior_precision : array_like, shape (p,) or (p, p), optional
        P (0: none): a diagonal, or a whole information matrix.
    theta_now : array_like, shape (p,), optional
        The constants' current values (zero if omitted).
    prior_mean : array_like, shape (p,), optional
        The prior's mean (zero if omitted): the prior term is then
        ``(theta_now + theta - mean)' P (theta_now + theta - mean)``.
    """

    def __init__(self, p: int, prior_precision: ArrayLike | None = None,
                 theta_now: ArrayLike | None = None,
                 prior_mean: ArrayLike | None = None) -> None:
        self.p = int(p)
        pp = np.zeros(p) if prior_precision is None else np.asarray(prior_precision,
                                                                    dtype=float)
        off = np.zeros(p) if theta_now is None else np.asarray(theta_now, dtype=float)
        if prior_mean is not None:
            off = off - np.asarray(prior_mean, dtype=float)
        if pp.ndim == 1:
            sp = np.sqrt(pp)
            self._r, self._z = np.diag(sp), -sp * off
        else:  # rows L'(off + x) with L L' = P, made upper-triangular
            ev, vec = np.linalg.eigh(0.5 * (pp + pp.T))
            lt = (vec * np.sqrt(np.maximum(ev, 0.0))).T
            t = _qr_r(np.column_stack([lt, -lt @ off]))
            self._r, self._z = np.triu(t[:p, :p]), t[:p, p].copy()
        self.n = 0  # samples seen
        np_ = 3 + self.p
        # the general update's matrix, columns (w_(k-1), w_k, theta, z); the R part of a
        # QR result is upper-triangular below its garbage (Householder vectors)
        self._a = np.zeros((np_ + 9, np_ + 4), order="F")
        self._up = np.triu(np.ones((np_, np_ + 1)))
        self._s_last: NDArray | None = None

    def update(self, rows: NDArray | None, s_step: NDArray | None = None,
               m: NDArray | None = None) -> float:
        """The next sample: the walk's step to it (not before sample 0), then its rows.

        Parameters
        ----------
        rows : ndarray, shape (e, 3 + p + 1), or None
            The sample's rows ``[Jw_k, Jt_k, r_k]`` (None: a missing sample, no rows).
        s_step : ndarray, shape (3, 3)
            Upper square root of the step's information, ``S'S = Q^-1`` (ignored at
            sample 0).
        m : ndarray, shape (3,), optional
            The step's prior mean.

        Returns
        -------
        float
            What the sample adds to the least-squares cost ``|R x - z|^2`` at the new
            optimum (the QR's last diagonal entry, squared): on whitened rows of a model
            that holds, about the number of rows on average.
        """
        p, e = self.p, 0 if rows is None else len(rows)
        np_ = 3 + p
        if self.n == 0:  # w_0 = 0: the rows on theta alone
            if e:
                t = _qr_r(np.vstack([np.column_stack([self._r, self._z]), rows[:, 3:]]))
                self._r, self._z = np.triu(t[:p, :p]), t[:p, p].copy()
            self.n = 1
            return float(t[p, p]) ** 2 if e else 0.0
        sm = np.zeros(3) if m is None else s_step @ m
        if self.n == 1:  # the first step: w_1 = d_0, columns (w_1, theta, z)
            blocks = [np.column_stack([np.zeros((p, 3)), self._r, self._z]),
                      np.column_stack([s_step, np.zeros((3, p)), sm])]
            if e:
                blocks.append(rows)
            t = _qr_r(np.vstack(blocks))
            self._rz = t[:np_, :np_ + 1] * self._up
            self.n = 2
            return float(t[np_, np_]) ** 2 if e else 0.0
        # eliminating w_(k-1) keeps R (3 + p) square
        a = self._a
        a[:np_, :3] = self._rz[:, :3]
        a[:np_, 6:] = self._rz[:, 3:]
        if s_step is not self._s_last:
            a[np_:np_ + 3, :3] = -s_step
            a[np_:np_ + 3, 3:6] = s_step
            self._s_last = s_step
        a[np_:np_ + 3, -1] = sm
        if e:
            a[np_ + 3:np_ + 3 + e, 3:] = rows
            t = _qr_r(a[:np_ + 3 + e])
        else:
            t = _qr_r(a[:np_ + 3])
        self._rz = t[3:3 + np_, 3:] * self._up
        self.n += 1
        return float(t[np_ + 3, np_ + 3]) ** 2 if e else 0.0

    @property
    def _rr(self) -> tuple[NDArray, NDArray]:
        if self.n <= 1:
            return self._r, self._z
        return self._rz[:, :-1], self._rz[:, -1]

    def estimate(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The least-squares (w_k, theta) of everything so far: (3,), (p,).

        Raises
        ------
        numpy.linalg.LinAlgError
            If the information is singular (too little seen yet).
        """
        r, z = self._rr
        x = _tri_solve(r, z)
        if self.n <= 1:
            return np.zeros(3), x
        return x[:3], x[3:]

    def covariance(self) -> NDArray[np.float64]:
        """Covariance of (w_k, theta), (3 + p, 3 + p) (w rows zero at sample 0)."""
        r, _ = self._rr
        rinv = _tri_solve(r)
        cov = rinv @ rinv.T
        if self.n <= 1:
            out = np.zeros((3 + self.p, 3 + self.p))
            out[3:, 3:] = cov
            return out
        return cov

    def add_noise(self, cols: NDArray, cov: NDArray) -> None:
        """Constants ``theta[cols]`` jump by N(0, cov) (k, k) before the next sample.

        The SRIF's time update: with ``theta_c = theta_c' - nu``, ``nu ~ N(0, cov)``, the
        rows ``R x - z`` over the old constants become rows over the new ones and nu,
        and one QR eliminates nu.
        """
        cols = np.asarray(cols)
        k = len(cols)
        s_nu = np.linalg.cholesky(np.linalg.inv(cov)).T  # S'S = cov^-1
        if self.n <= 1:
            r, z = self._r, self._z
            off = 0
        else:
            r, z = self._rz[:, :-1], self._rz[:, -1]
            off = 3
        np_ = len(r)
        a = np.zeros((k + np_, k + np_ + 1))
        a[:k, :k] = s_nu
        a[k:, :k] = -r[:, off + cols]
        a[k:, k:k + np_] = r
        a[k:, -1] = z
        t = _qr_r(a)[k:k + np_, k:]
        if self.n <= 1:
            self._r, self._z = np.triu(t[:, :np_]), t[:, np_].copy()
        else:
            self._rz = t * self._up

    def add_constants(self, precision: ArrayLike) -> None:
        """Append constants to theta, each with a prior N(its value now, 1 / precision).

        What the filter has seen does not depend on them (zero columns), so the rows so
        far keep their values and each new constant adds one prior row: R stays
        upper-triangular.
        """
        sp = np.sqrt(np.asarray(precision, dtype=float))
        k = len(sp)
        if self.n <= 1:
            r = np.zeros((self.p + k, self.p + k))
            r[:self.p, :self.p] = self._r
            r[self.p:, self.p:] = np.diag(sp)
            self._r, self._z = r, np.concatenate([self._z, np.zeros(k)])
        else:
            np_ = 3 + self.p
            rz = np.zeros((np_ + k, np_ + k + 1))
            rz[:np_, :np_] = self._rz[:, :np_]
            rz[:np_, -1] = self._rz[:, -1]
            rz[np_:, np_:np_ + k] = np.diag(sp)
            self._rz = rz
        self.p += k
        np_ = 3 + self.p
        self._a = np.zeros((np_ + 9, np_ + 4), order="F")
        self._up = np.triu(np.ones((np_, np_ + 1)))
        self._s_last = None

    def state(self) -> tuple:
        """A copy of everything (for :meth:`restore`)."""
        return (self.n, self._r.copy(), self._z.copy(),
                None if self.n <= 1 else self._rz.copy())

    def restore(self, state: tuple) -> None:
        """Back to a :meth:`state`."""
        self.n, r, z, rz = state
        self._r, self._z = r.copy(), z.copy()
        if rz is not None:
            self._rz = rz.copy()
        self._s_last = None

    def shift(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Move the origin to the estimate: returns it (as :meth:`estimate`), then z = 0."""
        w, th = self.estimate()
        if self.n <= 1:
            self._z = np.zeros_like(self._z)
        else:
            self._rz[:, -1] = 0.0
        return w, th


def _qr_r(a: NDArray) -> NDArray[np.float64]:
    """The triangular factor of a's Householder QR (upper part meaningful)."""
    qr, _, _, info = dgeqrf(a)
    if info:
        raise np.linalg.LinAlgError(f"QR failed (LAPACK info {info})")
    return qr


def _tri_solve(r: NDArray, b: NDArray | None = None) -> NDArray[np.float64]:
    """``R^-1 b`` for upper-triangular R, or ``R^-1`` when b is None.

    LAPACK's dtrtrs and dtrtri directly: scipy's solve_triangular with a matrix right-hand
    side goes through a threaded BLAS whose start-up costs milliseconds on a busy host.
    """
    d = np.abs(np.diag(r))
    if not np.all(np.isfinite(r)) or np.min(d) <= 1e-12 * np.max(d):
        raise np.linalg.LinAlgError("singular information (too little data yet)")
    x, info = dtrtri(r) if b is None else dtrtrs(r, b)
    if info:
        raise np.linalg.LinAlgError(f"triangular solve failed (LAPACK info {info})")
    return x
