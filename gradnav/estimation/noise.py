"""The smoothed fit's noise model: what white reading noise does to omega* and T_E*.

The readings' white noise (sigma per component) enters omega_dot* = vee(N) and the
tensor T_E* = -sym(N) + Phi(omega*)^2 through the differences a_i - a_0, so both are
correlated across components (newtonmeter 0 enters every difference), with covariances
constant in body axes (:func:`rate_noise_covariance`, :func:`tensor_noise_covariance`).
omega* integrates omega_dot* by the Newton–Cotes quadrature, so its error is a random
walk whose step variance is :func:`walk_step_factor` times ``h^2 Q``; a bridged gap adds
its own (:func:`bridge_step_var`). :func:`noise_model` puts these together for the
smoothed fit (:mod:`gradnav.estimation.smoother`) and the online filter
(:mod:`gradnav.live.online`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.estimation.matching import (
    Epochs,
    Problem,
    white_noise_rms,
)
from gradnav.model.quadrature import half_width, partial_weights
from gradnav.model.tensor import TRIU, check_arms, sym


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


def tensor_noise_covariance(arms: ArrayLike, sigma: float) -> NDArray[np.float64]:
    """Covariance of the six components of ``-sym(N)`` from white reading noise.

    Parameters
    ----------
    arms : array_like, shape (3,)
        The effective arms (what the readings' differences are divided by), m.
    sigma : float
        Reading noise per component, m/s^2.

    Returns
    -------
    ndarray, shape (6, 6)
        s^-4, components in :data:`TRIU` order; body axes, constant in time.
    """
    rho = check_arms(arms)
    g = np.zeros((6, 12))
    for k in range(4):
        for ax in range(3):
            d = np.zeros((3, 3))  # dD for a unit error of newtonmeter k, axis ax
            if k:
                d[ax, k - 1] = 1.0
            else:
                d[ax, :] = -1.0
            g[:, 3 * k + ax] = -sym(d / rho)[TRIU]
    return sigma**2 * g @ g.T


def estimate_reading_noise(problem: Problem, ep: Epochs, theta: NDArray) -> float:
    """The readings' sigma (m/s^2) from the white part of the Laplace residual at theta.

    ``var e1 = 2 sigma^2 sum 1/rho_i^2`` (module docstring); ``ep`` the measured samples.
    """
    e1 = problem.residuals(ep, theta)[:, 0]
    inv = 1.0 / effective_arms(problem, problem.split(theta)[1])
    return white_noise_rms(e1) / np.sqrt(2.0 * np.sum(inv**2))


def noise_model(problem: Problem, theta: NDArray, reading_noise: float, h: float,
                order: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The tensor rows' whitening and the walk's step covariance at theta.

    Returns
    -------
    lw : ndarray, shape (6, 6)
        Lower Cholesky factor of the inverse tensor noise covariance: rows ``L' r``.
    q : ndarray, shape (3, 3)
        Covariance of one sample's step of the walk, s^-2.
    """
    arms = effective_arms(problem, problem.split(theta)[1])
    # Whitening: L L' = R^-1, rows L' r; constant over the record (body axes).
    lw = np.linalg.cholesky(np.linalg.inv(tensor_noise_covariance(arms, reading_noise)))
    q = rate_noise_covariance(arms, reading_noise) * h * h * walk_step_factor(order)
    return lw, q


def effective_arms(problem: Problem, c: NDArray) -> NDArray[np.float64]:
    """What the readings' differences are divided by in the corrected N, m (3,).

    The error model's :meth:`~gradnav.model.errormodels.ErrorModel.effective_arms`: the arm
    model's ``N_c = D (1/rho* + d)`` rescales, the bias model's ``N_c = D / rho* - B`` does not.
    """
    return problem.model.effective_arms(c)


def bridge_step_var(bridges, n: int) -> NDArray[np.float64] | None:
    """Extra variance of the walk's steps across bridged gaps, s^-2, shape (n - 1, 3).

    A bridge's estimated error of omega* (:attr:`gradnav.model.quadrature.Bridge.added_error`,
    its first three components) spread evenly over the ``count + 1`` steps from the last
    sample before the gap to the first after it; None without bridges.
    """
    if not bridges:
        return None
    var = np.zeros((n - 1, 3))
    for b in bridges:
        lo, hi = max(b.first - 1, 0), min(b.first + b.count, n - 1)
        if hi > lo:
            var[lo:hi] += np.asarray(b.added_error[:3]) ** 2 / (hi - lo)
    return var
