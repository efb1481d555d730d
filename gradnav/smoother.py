"""Smoothing of the rate error over the whole record (beyond the paper).

omega* is the integral of the measured angular acceleration, the skew part of N, so
its error is not only the constants Delta omega0 and ``sum_j r_j c_j`` of (3.3) but
also a random walk W(t): the integral of the readings' white noise (about
``h sigma sqrt(n)`` ~ 1.2e-10 s^-1 per axis after 150 s for sigma = 1e-10 m/s^2 and 1 m
arms). In T_E* it enters as ``Phi(omega)Phi(W) + Phi(W)Phi(omega)`` ~ ``2 |omega| |W|``
~ 0.1 E, slowly varying, so it does not average out in the invariant residuals; the
least-squares fit of (4.2) that treats every residual as white then leaks it into
Delta omega0 and c. Here the model is the complete one,

    omega* = omega + Delta omega0 + sum_j r_j c_j + W,    W(t0) = 0,
    W(t_(k+1)) - W(t_k) ~ N(0, Q),

with Q known from the reading noise and the arms, and the invariant residuals
(e1, e2, e3) of :class:`gradnav.matching.Problem` at every sample as measurements.
The maximum-a-posteriori estimate of (theta, W(t_1..t_n)) is a sparse nonlinear least
squares problem, solved by Gauss–Newton; each step is the linear problem that a
Rauch–Tung–Striebel smoother over the augmented state (W, theta) solves, here solved
directly: its normal matrix is block tridiagonal in W (banded Cholesky) bordered by the
few constant unknowns (Schur complement), O(n) in time and memory.

Noise levels, from the data: the reading noise sigma from the white part of the Laplace
residual e1 (``var e1 = 2 sigma^2 sum 1/rho_i^2``; the random walk is smooth and the
6th differences of :func:`gradnav.matching.white_noise_rms` remove it), the
measurement variance of each scaled equation the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve, solveh_banded

from .matching import Epochs, Problem, white_noise_rms
from .quadrature import half_width, partial_weights
from .tensor import check_arms

W_SCALE = 1e-10
"""Typical size of the random-walk rate error, s^-1; the solver works in units of it."""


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


def solve_linear(jw: ArrayLike, jt: ArrayLike, r: ArrayLike, q_inv: ArrayLike,
                 m: ArrayLike | None = None) -> LinearSolution:
    """Minimize ``sum_k |r_k - Jw_k w_k - Jt_k theta|^2 + sum_k |d_k - m_k|^2_(Q^-1)``.

    ``d_k = w_(k+1) - w_k`` (k = 0..n-2) with ``w_0 = 0`` fixed: a random walk with
    step covariance Q and prior step means m, observed through whitened rows.

    Parameters
    ----------
    jw : array_like, shape (n, e, 3)
        Whitened rows' sensitivity to w_k at each sample (e equations per sample).
    jt : array_like, shape (n, e, p)
        Sensitivity to the constants theta.
    r : array_like, shape (n, e)
        Whitened right-hand sides.
    q_inv : array_like, shape (3, 3)
        Inverse of the step covariance Q (symmetric positive definite).
    m : array_like, shape (n - 1, 3), optional
        Prior mean of each step (zero if omitted).

    Returns
    -------
    LinearSolution

    Raises
    ------
    numpy.linalg.LinAlgError
        If the constants are not determined (singular Schur complement).
    """
    jw, jt, r = (np.asarray(a, dtype=float) for a in (jw, jt, r))
    qi = np.asarray(q_inv, dtype=float)
    n, _, p = jt.shape
    if n < 2:
        raise ValueError(f"need at least 2 samples, got {n}")
    mm = np.zeros((n - 1, 3)) if m is None else np.asarray(m, dtype=float)
    # Normal matrix over w_1..w_(n-1): A = blockdiag(Jw'Jw) + the walk's tridiagonal.
    a_diag = np.einsum("kei,kej->kij", jw, jw)[1:]
    a_diag[:-1] += 2 * qi
    a_diag[-1] += qi
    g_w = np.einsum("kei,ke->ki", jw, r)[1:]
    # Prior step rows: d/dw_k of |w_(k+1) - w_k - m_k|^2 puts Q^-1 (m_(k-1) - m_k) here.
    qm = mm @ qi.T
    g_w += qm
    g_w[:-1] -= qm[1:]
    b = np.einsum("kei,kej->kij", jw, jt)[1:]  # (n-1, 3, p)
    c = np.einsum("kei,kej->ij", jt, jt)
    g_t = np.einsum("kei,ke->i", jt, r)
    # Upper banded storage (bandwidth 5: the 3x3 blocks and the -Q^-1 off-diagonal ones).
    nw = 3 * (n - 1)
    ab = np.zeros((6, nw))
    for i in range(3):
        for j in range(i, 3):
            ab[5 + i - j, 3 * np.arange(n - 1) + j] = a_diag[:, i, j]
    for i in range(3):
        for j in range(3):
            ab[5 + i - (3 + j), 3 * np.arange(1, n - 1) + j] = -qi[i, j]
    rhs = np.concatenate([g_w.reshape(nw, 1), b.reshape(nw, p)], axis=1)
    sol = solveh_banded(ab, rhs)
    ainv_g, ainv_b = sol[:, 0], sol[:, 1:]
    bf = b.reshape(nw, p)
    schur = c - bf.T @ ainv_b
    schur = 0.5 * (schur + schur.T)
    fac = cho_factor(schur)
    theta = cho_solve(fac, g_t - bf.T @ ainv_g)
    w = np.zeros((n, 3))
    w[1:] = (ainv_g - ainv_b @ theta).reshape(n - 1, 3)
    return LinearSolution(w, theta, cho_solve(fac, np.eye(p)))


def rate_noise_covariance(arms: ArrayLike, sigma: float) -> NDArray[np.float64]:
    """Covariance of omega_dot* = vee(N) from white reading noise, s^-4, shape (3, 3).

    ``N[:, i] = (a_(i+1) - a_0) / rho_i``; newtonmeter 0 enters two components of
    vee(N), so they are correlated (-1/4 for equal arms).

    Parameters
    ----------
    arms : array_like, shape (3,)
        rho, m.
    sigma : float
        Reading noise per component, m/s^2.
    """
    rho = check_arms(arms)
    g = np.zeros((3, 4, 3))  # d vee(N) / d a_(k, axis)
    for comp, (r, i) in enumerate(((2, 1), (0, 2), (1, 0))):
        # vee_comp = (N[r, i] - N[i, r]) / 2
        for row, col, sgn in ((r, i, 0.5), (i, r, -0.5)):
            g[comp, col + 1, row] += sgn / rho[col]
            g[comp, 0, row] -= sgn / rho[col]
    g = g.reshape(3, 12)
    return sigma**2 * g @ g.T


def walk_step_factor(order: int) -> float:
    """Variance of the composite Newton–Cotes integral of unit white noise, per step.

    A block of 2s steps weighs its samples by the closed rule; the block ends are shared
    by two blocks. For Boole's rule (order 6) this is 1.179: the rule's weights make the
    walk ~9 % larger in spread than a rectangle rule's.
    """
    s = half_width(order)
    w = partial_weights(s)[-1]
    return float((np.sum(w[1:-1] ** 2) + (w[0] + w[-1]) ** 2) / (2 * s))


@dataclass
class SmoothResult:
    """Whole-record smoothing estimate.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        Delta omega0 (s^-1), c[, k2, k3], as :class:`gradnav.matching.Problem` orders them.
    walk : ndarray, shape (n, 3)
        W(t): the rate error of omega* beyond Delta omega0 + sum r_j c_j, s^-1; the
        smoothed rate is ``omega* - Delta omega0 - sum r_j c_j - W``.
    theta_cov : ndarray, shape (p, p)
        Covariance of theta at the solution (with the estimated noise levels).
    reading_noise : float
        sigma used for the walk's step covariance, m/s^2.
    equation_sigma : ndarray, shape (3,)
        White-noise level of each scaled residual equation, s^-2.
    rms : ndarray, shape (3,)
        RMS of the scaled residuals at the solution, s^-2.
    iterations : int
        Gauss–Newton steps taken.
    condition_number : float
        Of the constants' Schur complement with unit diagonal (square root of its
        eigenvalue ratio, comparable to a Jacobian's condition number).
    """

    theta: NDArray[np.float64]
    walk: NDArray[np.float64]
    theta_cov: NDArray[np.float64]
    reading_noise: float
    equation_sigma: NDArray[np.float64]
    rms: NDArray[np.float64]
    iterations: int
    condition_number: float


def _with_walk(ep: Epochs, walk: NDArray) -> Epochs:
    # T_c is formed from omega* - dw0 - r c; the walk is removed the same way.
    return Epochs(ep.t, ep.n_star, ep.omega_star - walk, ep.q, ep.r)


def smooth(problem: Problem, ep: Epochs, theta0: ArrayLike, order: int,
           reading_noise: float | None = None, fixed_theta: bool = False,
           max_iterations: int = 8, tol: float = 1e-6) -> SmoothResult:
    """Joint MAP estimate of the constants and the rate's random walk (Gauss–Newton).

    Parameters
    ----------
    problem : Problem
        The matching problem (error model, T_J, extra unknowns).
    ep : Epochs
        Every sample of the record, evenly spaced, in time order.
    theta0 : array_like, shape (p,)
        Starting constants (the whole-record least-squares fit); W starts at zero.
    order : int
        Quadrature order of omega* (6 or 8), for the walk's step variance.
    reading_noise : float, optional
        sigma of the readings, m/s^2; estimated from the Laplace residual if omitted.
    fixed_theta : bool
        Hold the constants at ``theta0`` and smooth only the walk.
    max_iterations : int
        Gauss–Newton steps at most.
    tol : float
        Stop when no scaled unknown (theta / its scale, W / 1e-10 s^-1) changes by more.

    Returns
    -------
    SmoothResult
    """
    theta = np.array(theta0, dtype=float)
    n, p = len(ep), problem.n_unknowns
    h = float(ep.t[1] - ep.t[0])
    sc = problem.scale
    walk = np.zeros((n, 3))
    res = problem.residuals(ep, theta)
    sig_e = np.array([white_noise_rms(res[:, i]) for i in range(3)])
    if reading_noise is None:
        inv2 = np.sum(1.0 / problem.model.arms**2)
        reading_noise = sig_e[0] / np.sqrt(2.0 * inv2)
    # Q in units of W_SCALE^2 per step.
    q = rate_noise_covariance(problem.model.arms, reading_noise) * (
        h * h * walk_step_factor(order)) / W_SCALE**2
    q_inv = np.linalg.inv(q)
    k = 0
    for k in range(1, max_iterations + 1):
        epw = _with_walk(ep, walk)
        res = problem.residuals(epw, theta)
        jac = problem.jacobian(epw, theta)  # (n, 3, p); dW enters like d(Delta omega0)
        jw = jac[:, :, :3] * (W_SCALE / sig_e[None, :, None])
        jt = jac * (sc / sig_e[None, :, None])
        r = -res / sig_e
        step_prior = -np.diff(walk, axis=0) / W_SCALE
        if fixed_theta:
            jt = np.zeros((n, 3, 0))
        lin = _solve_fixed(jw, r, q_inv, step_prior) if fixed_theta else solve_linear(
            jw, jt, r, q_inv, step_prior)
        walk = walk + lin.w * W_SCALE
        if not fixed_theta:
            theta = theta + lin.theta * sc
        dz = max(np.max(np.abs(lin.w)), np.max(np.abs(lin.theta), initial=0.0))
        if dz < tol:
            break
    epw = _with_walk(ep, walk)
    res = problem.residuals(epw, theta)
    jac = problem.jacobian(epw, theta)
    if fixed_theta:
        cov, cond = np.zeros((p, p)), float("nan")
    else:
        lin = solve_linear(jac[:, :, :3] * (W_SCALE / sig_e[None, :, None]),
                           jac * (sc / sig_e[None, :, None]), np.zeros((n, 3)), q_inv)
        cov = lin.theta_cov * np.outer(sc, sc)
        d = np.sqrt(np.diag(lin.theta_cov))
        ev = np.linalg.eigvalsh(lin.theta_cov / np.outer(d, d))
        cond = float(np.sqrt(ev[-1] / ev[0]))
    return SmoothResult(theta, walk, cov, float(reading_noise), sig_e,
                        np.sqrt(np.mean(res**2, axis=0)), k, cond)


def _solve_fixed(jw: NDArray, r: NDArray, q_inv: NDArray, m: NDArray) -> LinearSolution:
    """:func:`solve_linear` without constants (a zero-column theta)."""
    n = len(jw)
    # One dummy constant with a unit prior row keeps the Schur step regular; it is 0.
    jt = np.zeros((n, jw.shape[1], 1))
    jt[0, 0, 0] = 1.0
    r = r.copy()
    sol = solve_linear(jw, jt, r - 0.0, q_inv, m)
    # The dummy absorbs r[0, 0]; with it free, row (0, 0) is dropped, which only touches
    # w_0 = 0 through Jw_0 (never an unknown): so the walk is exact.
    return LinearSolution(sol.w, np.empty(0), np.empty((0, 0)))
