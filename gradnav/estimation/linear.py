"""The linear random-walk least-squares problem of the smoothed fit, solved directly.

Minimizes ``sum_k |r_k - Jw_k w_k - Jt_k theta|^2 + sum_k |w_(k+1) - w_k|^2_(Q^-1)``
over the walk w (one 3-vector per sample, ``w_0 = 0``) and the constants theta: the
normal matrix is block tridiagonal in w (banded Cholesky) bordered by the constants
(Schur complement), O(n) in time and memory. :class:`NormalEquations` assembles it a
block of samples at a time; :func:`solve_linear` is the one-call form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve, solveh_banded


@dataclass
class LinearSolution:
    """Solution of the linear random-walk least-squares problem (:func:`solve_linear`).

    Attributes
    ----------
    w : ndarray, shape (n, 3)
        The walk at every sample; ``w[0] = 0``.
    theta : ndarray, shape (p,)
        The constant unknowns.
    theta_cov : ndarray, shape (p, p)
        Their covariance (inverse of the Schur complement of the normal matrix): the
        exact covariance when the rows are whitened with the true noise levels.
    """

    w: NDArray[np.float64]
    theta: NDArray[np.float64]
    theta_cov: NDArray[np.float64]


class NormalEquations:
    """The normal equations of :func:`solve_linear`'s problem, assembled block by block.

    The per-sample blocks ``Jw_k' Jw_k`` (3, 3), ``Jw_k' Jt_k`` (3, p) and ``Jw_k' r_k``
    (3,) are stored, the constants' ``sum Jt_k' Jt_k`` (p, p) and ``sum Jt_k' r_k`` (p,)
    summed: O(n (12 + 3 p)) floats whatever the rows per sample, so a caller may form
    the whitened rows of a few thousand samples at a time (:meth:`add`) and drop them.

    Parameters
    ----------
    n : int
        Samples (>= 2).
    p : int
        Constant unknowns.
    """

    def __init__(self, n: int, p: int) -> None:
        if n < 2:
            raise ValueError(f"need at least 2 samples, got {n}")
        self.n, self.p = int(n), int(p)
        self.a_diag = np.zeros((n, 3, 3))
        self.b = np.zeros((n, 3, p))
        self.g_w = np.zeros((n, 3))
        self.c = np.zeros((p, p))
        self.g_t = np.zeros(p)

    def add(self, start: int, jw: ArrayLike, jt: ArrayLike, r: ArrayLike) -> None:
        """Add the whitened rows of samples ``start .. start + k - 1``.

        Parameters
        ----------
        start : int
            Index of the first of these samples.
        jw : array_like, shape (k, e, 3)
            The rows' sensitivity to w (:func:`solve_linear`).
        jt : array_like, shape (k, e, p)
            Their sensitivity to the constants.
        r : array_like, shape (k, e)
            Their right-hand sides.
        """
        jw, jt, r = (np.asarray(a, dtype=float) for a in (jw, jt, r))
        sl = slice(start, start + len(jw))
        if sl.stop > self.n or jt.shape[2] != self.p:
            raise ValueError(f"rows of samples {start}..{sl.stop - 1} with {jt.shape[2]} "
                             f"constants do not fit {self.n} samples and {self.p} constants")
        self.a_diag[sl] = np.einsum("kei,kej->kij", jw, jw)
        self.b[sl] = np.einsum("kei,kej->kij", jw, jt)
        self.g_w[sl] = np.einsum("kei,ke->ki", jw, r)
        self.c += np.einsum("kei,kej->ij", jt, jt)
        self.g_t += np.einsum("kei,ke->i", jt, r)

    def solve(self, q_inv: ArrayLike, m: ArrayLike | None = None,
              prior_precision: ArrayLike | None = None,
              theta_now: ArrayLike | None = None,
              prior_mean: ArrayLike | None = None) -> LinearSolution:
        """Solve with the walk's prior steps (:func:`solve_linear`'s other parameters).

        ``prior_precision`` may also be a full information matrix (p, p), and
        ``prior_mean`` (p,) the prior's mean (zero if omitted), in the units of x.
        """
        n, p = self.n, self.p
        qi = np.broadcast_to(np.asarray(q_inv, dtype=float), (n - 1, 3, 3))
        mm = np.zeros((n - 1, 3)) if m is None else np.asarray(m, dtype=float)
        c, g_t = self.c, self.g_t
        if prior_precision is not None:
            pp = np.asarray(prior_precision, dtype=float)
            pm = np.diag(pp) if pp.ndim == 1 else pp
            c = c + pm
            off = np.zeros(p) if theta_now is None else np.asarray(theta_now, dtype=float)
            if prior_mean is not None:
                off = off - np.asarray(prior_mean, dtype=float)
            g_t = g_t - pm @ off
        # Upper banded storage over w_1..w_(n-1) (bandwidth 5: the 3x3 blocks and the
        # -Q^-1 off-diagonal ones). A = blockdiag(Jw'Jw) + the walk's tridiagonal (w_k
        # is in steps k-1 and k).
        nw = 3 * (n - 1)
        ab = np.zeros((6, nw), order="F")  # LAPACK's order: factored in place, no copy
        for i in range(3):
            for j in range(i, 3):
                col = ab[5 + i - j, j::3]
                col[:] = self.a_diag[1:, i, j] + qi[:, i, j]
                col[:-1] += qi[1:, i, j]
        for i in range(3):
            for j in range(3):
                ab[5 + i - (3 + j), 3 + j::3] = -qi[1:, i, j]
        # Right-hand sides in Fortran order, solved in place: [g_w | B].
        rhs = np.empty((nw, 1 + p), order="F")
        # Prior step rows: d/dw_k of |w_(k+1) - w_k - m_k|^2 puts Q^-1 (m_(k-1) - m_k) here.
        qm = np.einsum("kij,kj->ki", qi, mm)
        g_w = self.g_w[1:] + qm
        g_w[:-1] -= qm[1:]
        rhs[:, 0] = g_w.reshape(nw)
        del g_w, qm
        bf = self.b[1:].reshape(nw, p)
        rhs[:, 1:] = bf
        sol = solveh_banded(ab, rhs, overwrite_ab=True, overwrite_b=True)
        del ab, rhs
        ainv_g, ainv_b = sol[:, 0], sol[:, 1:]
        if p:
            schur = c - bf.T @ ainv_b
            fac = cho_factor(0.5 * (schur + schur.T))
            theta = cho_solve(fac, g_t - bf.T @ ainv_g)
            cov = cho_solve(fac, np.eye(p))
        else:  # the walk alone (constants held)
            theta, cov = np.empty(0), np.empty((0, 0))
        w = np.zeros((n, 3))
        w[1:] = (ainv_g - ainv_b @ theta).reshape(n - 1, 3)
        return LinearSolution(w, theta, cov)


def solve_linear(jw: ArrayLike, jt: ArrayLike, r: ArrayLike, q_inv: ArrayLike,
                 m: ArrayLike | None = None, prior_precision: ArrayLike | None = None,
                 theta_now: ArrayLike | None = None) -> LinearSolution:
    """Minimize ``sum_k |r_k - Jw_k w_k - Jt_k theta|^2 + sum_k |d_k - m_k|^2_(Q^-1)``.

    (plus ``sum_i P_i (theta_now_i + theta_i)^2`` with a diagonal prior precision P: a
    Gaussian prior of mean 0 on the constants' values, theta being their increment)

    ``d_k = w_(k+1) - w_k`` (k = 0..n-2) with ``w_0 = 0`` fixed: a random walk with
    step covariance Q and prior step means m, observed through whitened rows. The
    same as :class:`NormalEquations` with all rows added at once.

    Parameters
    ----------
    jw : array_like, shape (n, e, 3)
        Whitened rows' sensitivity to w_k at each sample (e equations per sample).
    jt : array_like, shape (n, e, p)
        Sensitivity to the constants theta.
    r : array_like, shape (n, e)
        Whitened right-hand sides.
    q_inv : array_like, shape (3, 3) or (n - 1, 3, 3)
        Inverse of the step covariance Q (symmetric positive definite), one for every
        step or one per step (a step across a gap is longer).
    m : array_like, shape (n - 1, 3), optional
        Prior mean of each step (zero if omitted).
    prior_precision : array_like, shape (p,), optional
        P (zero: no prior), in the units of theta^-2.
    theta_now : array_like, shape (p,), optional
        The constants' current values (zero if omitted).

    Returns
    -------
    LinearSolution

    Raises
    ------
    numpy.linalg.LinAlgError
        If the constants are not determined (singular Schur complement).
    """
    jt = np.asarray(jt, dtype=float)
    n, _, p = jt.shape
    ne = NormalEquations(n, p)
    ne.add(0, jw, jt, r)
    return ne.solve(q_inv, m, prior_precision, theta_now)
