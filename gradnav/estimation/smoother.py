"""Whole-record smoothing: rate random walk, coefficients and attitude together.

omega* is the integral of the measured angular acceleration (the skew part of N), so
besides the constants of (3.3) its error holds a random walk W(t), the integral of the
readings' white noise (~ h sigma sqrt(n) ~ 1.2e-10 s^-1 per axis after 150 s for
sigma = 1e-10 m/s^2 and 1 m arms). The model here is the complete one,

    omega* = omega + Delta omega0 + sum_j r_j c_j + W,    W(t0) = 0,
    W(t_(k+1)) - W(t_k) ~ N(0, Q),

and the measurement is the whole tensor at every sample, not only its invariants:

    T_E*(t_k) = Psi_k' C*' F_k' T_J F_k C* Psi_k + dT(Delta omega0, c, W_k) + noise,

with C* (the attitude at t0) a third group of unknowns. The noise of T_E* is
``-sym(dN)``, six components fed by twelve readings; newtonmeter 0 enters every
difference, so they are correlated, with a covariance that is *constant in body axes*
(:func:`tensor_noise_covariance`), and the fit is weighted by it.

Where the gain over the ``whole_record`` method comes from: that method averages the
tensors in the frame of t0 and takes one V'W, which keeps only the mean tensor. This fit
keeps every sample's tensor with its own Earth-rotation increment F_k: over 150 s the
vertical turns ~37' in the body, and the direction in which T_J's principal axes drift
tells north, as a gyrocompass's does. A Cramér–Rao bound on the §7 trajectory (seed 0,
everything else known) gives 0.25' of azimuth with per-sample F_k against 1.18' with the
tensor frozen at t0; the weighting itself buys ~20 % (0.31' unweighted). SPEC §4's
1.2' / 0.09" are the floor of the averaged estimator, not of the data.

The maximum-a-posteriori estimate of (Delta omega0, c, C*, W(t_1..t_n)) is a sparse
nonlinear least-squares problem, solved by Gauss–Newton from the whole-record fit; each
step is the linear problem that a Rauch–Tung–Striebel smoother over the augmented state
(W, constants) solves, here solved directly (:func:`solve_linear`): the normal matrix is
block tridiagonal in W (banded Cholesky) bordered by the constants (Schur complement),
O(n) in time and memory. Q comes from the reading noise and the arms
(:func:`rate_noise_covariance`, :func:`walk_step_factor`); the reading noise from the
white part of the Laplace residual (``var e1 = 2 sigma^2 sum 1/rho_i^2``).

Measured on the §7 scenario (150 s, seeds 0-9; median / worst; errors at the record's
end): whole record 0.37" / 0.73" vertical, 1.57' / 3.45' azimuth; smoothed 0.09" /
0.18", 0.22' / 0.40' (better on every seed), rho 2.2e-9 -> 4e-10 m, Delta omega0
2.3e-10 -> 4e-11 s^-1 (worst). The walk adds no attitude accuracy (the same fit without
it gives the same attitude) but makes the reported uncertainties honest; with the true
rates and coefficients the averaged V'W still errs by 1.3' RMS and this fit by 0.24'.
It grows with the record's length faster than sqrt(T) (true rates and coefficients,
seeds 0-11: 40 s 2.5' -> 1.7', 80 s 1.9' -> 0.7', 150 s 1.4' -> 0.27' RMS), so on a
40 s record the attitude is not reliably better (rho and Delta omega0 still are).

Long records (issue 19). Psi is integrated from omega* less the constants, so the walk
turns it by ``eps(t) = int Psi W dt`` (t0 body axes) and a change d theta of the
constants by ``-G d theta``, ``G = int Psi [I, r_j] dt``. Both grow with the record:
eps is a double integral of the readings' noise, ~T^1.5 (0.003" at 150 s, 0.02" at
600 s, 0.7" at 1 h). The banded steps leave them out (eps is dense in W); they were
0.72" of the 0.78" vertical error of the 1 h record (paper1993, seed 3) against a sigma
of 0.015", the sigma being C*'s alone. So after the banded steps come the full model's
(:func:`_attitude_passes`, one :class:`gradnav.estimation.walkattitude.WalkAttitudeSRIF`
pass over the record each): the constants, C*, ``eps_end`` and the end attitude's
covariance, exactly; the end attitude is ``F C* exp(-Phi(eps_end)) Psi_end``. The walk
enters Psi through eps only; its share of the rate terms is the banded steps' W,
unchanged.

Neglected, and why: the correlation between a sample's tensor noise and that sample's
share of the walk's step (one step of ~1e4); second order in eps (~1e-6 rad) and W.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gradnav.estimation.linear import NormalEquations
from gradnav.estimation.matching import (
    Epochs,
    MatchResult,
    Prior,
    Problem,
    chunks,
    fit_quality,
)
from gradnav.estimation.methods import Method, MethodContext, MethodResult
from gradnav.estimation.noise import bridge_step_var, estimate_reading_noise, noise_model
from gradnav.estimation.walkattitude import (
    W_SCALE,
    WalkAttitudeSRIF,
    attitude_sensitivity,
    step_roots,
)
from gradnav.exceptions import ConvergenceError, IllConditionedError
from gradnav.model.errormodels import corrected
from gradnav.model.tensor import TRIU, skew

ATT_SCALE = 1e-6
"""Typical size of the attitude correction, rad."""
U_SCALE = 1e-10
"""Typical size of an anomaly coordinate, s^-2."""
"""The six independent components of a symmetric tensor: xx, xy, xz, yy, yz, zz."""



def unknown_scales(problem: Problem, free: NDArray, u_sd: NDArray
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Units and prior precisions of the smoothed fit's constant unknowns.

    Parameters
    ----------
    problem : Problem
        The matching problem.
    free : ndarray of int
        The estimated ones among Delta omega0 and c (all, or none when held).
    u_sd : ndarray, shape (u,)
        Prior 1 sigma of each anomaly coordinate, s^-2 (inf: none).

    Returns
    -------
    sc : ndarray, shape (len(free) + 3 + u,)
        The unit of each unknown (free constants, attitude, anomaly coordinates).
    prior : ndarray, same shape
        Prior precision in those units (0: none): the error model's tolerance on c.
    """
    nu = len(u_sd)
    sc = np.concatenate([problem.scale[free], np.full(3, ATT_SCALE), np.full(nu, U_SCALE)])
    tol_c = np.concatenate([np.full(3, np.inf), problem.model.tolerance])[free]
    prior = np.concatenate([(sc[:len(free)] / tol_c) ** 2, np.zeros(3), (U_SCALE / u_sd) ** 2])
    return sc, prior



def tensor_rows(problem: Problem, ep: Epochs, theta: NDArray, free: NDArray, sc: NDArray,
                mat: NDArray, psi: NDArray, t_j_ref: NDArray, lw: NDArray, ub: NDArray,
                u: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The whitened, linearized tensor equations of every sample of ``ep``.

    ``T_E*(t_k) - Psi_k' C*' (F_k' T_J F_k + U_k) C* Psi_k`` at the current unknowns,
    with its derivatives in the units ``sc`` (:func:`unknown_scales`).

    Parameters
    ----------
    problem : Problem
        The matching problem.
    ep : Epochs
        The samples, omega* already less the current walk; k of them.
    theta : ndarray, shape (p,)
        Current Delta omega0, c[, k2, k3].
    free : ndarray of int
        Which of Delta omega0, c are unknowns.
    sc : ndarray
        Units of the unknowns (free constants, attitude, u).
    mat : ndarray, shape (3, 3)
        Current C*.
    psi : ndarray, shape (k, 3, 3)
        Psi(t_k, t0).
    t_j_ref : ndarray, shape (k, 3, 3)
        ``F_k' T_J F_k``, s^-2.
    lw : ndarray, shape (6, 6)
        Whitening (:func:`noise_model`).
    ub : ndarray, shape (k, u, 3, 3)
        ``F_k' B_j F_k`` of the anomaly basis (u may be 0).
    u : ndarray, shape (u,)
        Current anomaly coordinates, s^-2.

    Returns
    -------
    r : ndarray, shape (k, 6)
        Raw residuals (TRIU components), s^-2.
    rw : ndarray, shape (k, 6)
        Whitened right-hand sides (:func:`solve_linear`'s r).
    jw : ndarray, shape (k, 6, 3)
        Whitened sensitivity to the walk, per :data:`W_SCALE`.
    jt : ndarray, shape (k, 6, len(sc))
        Whitened sensitivity to the constants, per unit of ``sc``.
    """
    pt = np.swapaxes(psi, -1, -2)
    gens = skew(np.eye(3))
    t_c, _, w_c = problem.tensor(ep, theta)
    dt = problem.tensor_jacobian(ep, w_c)  # (n, 3 + m, 3, 3); W enters like dw0
    s_ref = mat.T @ (t_j_ref + np.einsum("kjab,j->kab", ub, u)) @ mat
    r = (t_c - pt @ s_ref @ psi)[:, TRIU[0], TRIU[1]]
    # C* = C0 exp(Phi(delta)): d(C*' S C*) = S Phi(delta) - Phi(delta) S.
    d_att = -(pt[:, None] @ (s_ref[:, None] @ gens - gens @ s_ref[:, None]) @ psi[:, None])
    d_u = -(pt[:, None] @ mat.T @ ub @ mat @ psi[:, None])
    jt = np.concatenate([dt[:, free], d_att, d_u], axis=1)[:, :, TRIU[0], TRIU[1]]
    jt = np.einsum("ab,kpb->kap", lw.T, jt * sc[None, :, None])
    jw = np.einsum("ab,kpb->kap", lw.T, dt[:, :3, TRIU[0], TRIU[1]] * W_SCALE)
    rw = -r @ lw
    return r, rw, jw, jt



@dataclass
class SmoothResult:
    """Whole-record smoothing estimate (:func:`smooth`).

    Attributes
    ----------
    theta : ndarray, shape (p,)
        Delta omega0 (s^-1), c[, k2, k3] in :class:`gradnav.estimation.matching.Problem` order
        (k2, k3 are not in the tensor model and keep their starting values).
    walk : ndarray, shape (n, 3)
        W(t), s^-1: the smoothed rate is ``omega* - Delta omega0 - sum r_j c_j - W``.
    mat_ref : ndarray, shape (3, 3)
        C* = C(t0), mat_je.
    cov : ndarray, shape (3 + m + 3 + u, 3 + m + 3 + u)
        Covariance of (Delta omega0, c, attitude, u) at the solution; the attitude part
        is the rotation vector of ``C*_true' C*`` (body axes at t0), rad; u the anomaly
        coordinates, s^-2 (none unless ``u_basis`` is given).
    reading_noise : float
        sigma used, m/s^2.
    rms : float
        RMS of the whitened tensor residuals (~1 when the noise model fits).
    iterations : int
        Gauss–Newton steps taken.
    converged : bool
        Whether the last Gauss–Newton step was below the tolerance (the covariance is
        the solution's only then).
    """

    theta: NDArray[np.float64]
    walk: NDArray[np.float64]
    mat_ref: NDArray[np.float64]
    cov: NDArray[np.float64]
    reading_noise: float
    rms: float
    iterations: int
    converged: bool = True
    u: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    """The anomaly's coordinates on ``u_basis``, s^-2 (:func:`smooth`)."""
    walk_attitude: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    """``eps_end = int_t0^t_end Psi W dt`` (t0 body axes), rad: the walk's turn of
    Psi(t_end). The attitude at the end is ``F C* exp(-Phi(eps_end)) Psi_end``, Psi_end
    integrated from omega* corrected for theta (:class:`Smoothed`)."""
    end_cov: NDArray[np.float64] | None = None
    """Covariance (3, 3), rad^2, of that end attitude's error rotation in body axes at
    t0: C*'s error less the errors of eps_end and of the constants carried through
    Psi(t_end), with their correlations: the end attitude's sigma."""
    attitude_passes: int = 0
    """Passes of :class:`~gradnav.estimation.walkattitude.WalkAttitudeSRIF` after the
    banded Gauss–Newton steps."""


def anomaly_basis(t_j: ArrayLike) -> NDArray[np.float64]:
    """Five symmetric trace-0 unit tensors (Frobenius) in T_J's eigenframe, (5, 3, 3).

    The first two are diagonal there (``diag(1, -1, 0)/sqrt 2``, ``diag(1, 1, -2)/sqrt 6``):
    they change T_J's eigenvalues, i.e. its invariants, and are the paper's two extra
    unknowns. The other three (``(e_i e_j' + e_j e_i')/sqrt 2``, i < j) turn its
    eigenvectors by ``u / (sqrt 2 (lambda_j - lambda_i))`` rad to first order: the
    tensor cannot tell them from an attitude error (only the Earth's rotation of T_J
    over the record separates them, weakly).
    """
    _, v = np.linalg.eigh(np.asarray(t_j, dtype=float))
    m = np.zeros((5, 3, 3))
    m[0] = np.diag([1.0, -1.0, 0.0]) / np.sqrt(2)
    m[1] = np.diag([1.0, 1.0, -2.0]) / np.sqrt(6)
    for k, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
        m[2 + k, i, j] = m[2 + k, j, i] = 1 / np.sqrt(2)
    return v @ m @ v.T


def smooth(problem: Problem, ep: Epochs, theta0: ArrayLike, mat_ref0: ArrayLike,
           psi: ArrayLike, t_j_ref: ArrayLike, order: int,
           reading_noise: float | None = None, fixed_theta: bool = False,
           max_iterations: int = 20, tol: float = 1e-3, present: ArrayLike | None = None,
           step_var: ArrayLike | None = None, u_basis: ArrayLike | None = None,
           u_sd: ArrayLike | None = None, prior: Prior | None = None,
           attitude_walk: bool = True) -> SmoothResult:
    """MAP estimate of the constants, the attitude C* and the rate walk (Gauss–Newton).

    Parameters
    ----------
    problem : Problem
        The matching problem (error model, extra unknowns).
    ep : Epochs
        Every sample of the record, evenly spaced, in time order.
    theta0 : array_like, shape (p,)
        Starting constants (the whole-record least-squares fit); W starts at zero.
    mat_ref0 : array_like, shape (3, 3)
        Starting C* on the chosen branch (the averaged tensors' V'W).
    psi : array_like, shape (n, 3, 3)
        Body attitude increments Psi(t_k, t0).
    t_j_ref : array_like, shape (n, 3, 3)
        ``F_k' T_J F_k``: the J tensor at t_k in the J axes of t0, s^-2.
    order : int
        Quadrature order of omega* (6 or 8), for the walk's step variance.
    reading_noise : float, optional
        sigma of the readings, m/s^2; estimated from the Laplace residual if omitted.
    fixed_theta : bool
        Hold Delta omega0 and c at ``theta0``; estimate only C* and the walk.
    max_iterations : int
        Gauss–Newton steps at most.
    tol : float
        Converged when no constant (Delta omega0, c, attitude) moves by more than ``tol``
        of its own posterior standard deviation, and no walk value by more than ``tol``
        of 1e-10 s^-1 (its scale), in a step. Relative to the uncertainty, because an
        absolute floor would sit below rounding for the best-determined unknowns (the
        attitude flutters at ~1e-11 rad on a 40 s record).
    present : array_like of bool, shape (n,), optional
        Samples measured; at the others (bridged gaps) the tensor terms are absent and
        the walk alone links its neighbours, so across a gap of g samples it may move
        g + 1 steps' worth. All present if omitted.
    step_var : array_like, shape (n - 1, 3), optional
        Extra variance of each walk step, s^-2 (a bridge's estimated error, spread over
        the steps across its gap).
    u_basis : array_like, shape (n, u, 3, 3), optional
        An anomaly ``U = sum_j u_j B_j`` (constant in the Earth-fixed J) estimated with
        the rest: ``F_k' B_j F_k`` per sample, s^-2 per unit u_j; u starts at 0.
    u_sd : array_like, shape (u,), optional
        Prior 1 sigma of each u_j, s^-2 (inf: no prior, the default).
    prior : Prior, optional
        What earlier data told of theta (a part before a split): replaces the error
        budget's prior on Delta omega0 and c where it knows them.
    attitude_walk : bool
        After the banded steps, the full model's steps (:func:`_attitude_passes`):
        the walk's and the constants' share of Psi, the end attitude and its
        covariance (``walk_attitude``, ``end_cov``). Off: the banded fit alone, as
        before issue 19 (Psi as integrated from theta0, end_cov None).

    The error model's :attr:`~gradnav.model.errormodels.ErrorModel.tolerance` is a prior
    on the coefficients (mean 0).

    Returns
    -------
    SmoothResult
    """
    theta = np.array(theta0, dtype=float)
    theta_start = theta.copy()
    psi = np.asarray(psi, dtype=float)
    t_j_ref = np.asarray(t_j_ref, dtype=float)
    n, m = len(ep), problem.model.n_params
    nc = 3 + m  # Delta omega0 and c: the constants in the tensor model
    h = float(ep.t[1] - ep.t[0])
    used = np.ones(n, dtype=bool) if present is None else np.asarray(present, dtype=bool)
    free = np.empty(0, dtype=int) if fixed_theta else np.arange(nc)
    ub = np.zeros((n, 0, 3, 3)) if u_basis is None else np.asarray(u_basis, dtype=float)
    nu = ub.shape[1]
    usd = np.full(nu, np.inf) if u_sd is None else np.asarray(u_sd, dtype=float)
    u = np.zeros(nu)
    sc, budget = unknown_scales(problem, free, usd)
    nf = len(free)
    p_info, p_mean = np.diag(budget), np.zeros(len(sc))
    if prior is not None and nf:
        carried = prior.info[np.ix_(free, free)]
        told = np.diag(carried) > 0
        p_info[:nf, :nf] = np.where(np.outer(told, told), carried * np.outer(sc[:nf], sc[:nf]),
                                    p_info[:nf, :nf] * np.outer(~told, ~told))
        p_mean[:nf] = np.where(told, prior.mean[free] / sc[:nf], 0.0)
    if reading_noise is None:
        reading_noise = estimate_reading_noise(problem, ep.select(used), theta)
    mat = np.array(mat_ref0, dtype=float)
    walk = np.zeros((n, 3))
    p = nf + 3 + nu
    iterations = 0
    converged = False
    for iterations in range(1, max_iterations + 1):  # noqa: B007 (reported)
        lw, q = noise_model(problem, theta, reading_noise, h, order)
        q_inv = np.linalg.inv(q / W_SCALE**2)
        if step_var is not None:  # the steps across a bridged gap are less certain
            extra = np.asarray(step_var, dtype=float)
            steps = np.flatnonzero(np.any(extra > 0, axis=1))
            q_inv = np.broadcast_to(q_inv, (n - 1, 3, 3)).copy()
            q_inv[steps] = np.linalg.inv((q + extra[steps, :, None] * np.eye(3))
                                         / W_SCALE**2)
        # The rows of a few thousand samples at a time (CHUNK): only their normal
        # equations' blocks are kept, O(n) but not O(n e p).
        ne = NormalEquations(n, p)
        ss, n_ss = 0.0, 0  # the whitened residuals' sum of squares (the rms)
        for sl in chunks(n):
            ok = used[sl]
            epw = Epochs(ep.t[sl], ep.n_star[sl], ep.omega_star[sl] - walk[sl], ep.q[sl],
                         ep.r[sl])
            _, rw, jw, jt = tensor_rows(problem, epw, theta, free, sc, mat, psi[sl],
                                        t_j_ref[sl], lw, ub[sl], u)
            jt[~ok], jw[~ok], rw[~ok] = 0.0, 0.0, 0.0  # no measurement in a gap
            ne.add(sl.start, jw, jt, rw)
            ss += float(np.sum(rw[ok] ** 2))
            n_ss += rw[ok].size
            del epw, jt, jw, rw
        now = np.concatenate([theta[free], np.zeros(3), u]) / sc
        lin = ne.solve(q_inv, -np.diff(walk, axis=0) / W_SCALE, p_info, now, p_mean)
        del ne
        walk += lin.w * W_SCALE
        theta[free] += lin.theta[:nf] * sc[:nf]
        mat = mat @ Rotation.from_rotvec(lin.theta[nf:nf + 3] * ATT_SCALE).as_matrix()
        u = u + lin.theta[nf + 3:] * U_SCALE
        sd = np.sqrt(np.maximum(np.diag(lin.theta_cov), 0.0))
        if np.max(np.abs(lin.w)) < tol and np.all(np.abs(lin.theta) <= tol * sd):
            converged = True
            break
    # At convergence the last step is ~0: its normal matrix is the solution's.
    rms = float(np.sqrt(ss / n_ss))
    cov = np.zeros((nc + 3 + nu, nc + 3 + nu))
    idx = np.concatenate([free, nc + np.arange(3 + nu)])
    cov[np.ix_(idx, idx)] = lin.theta_cov * np.outer(sc, sc)
    out = SmoothResult(theta, walk, mat, cov, float(reading_noise), rms, iterations,
                       converged, u)
    if converged and attitude_walk:
        out = _attitude_passes(out, problem, ep, psi, t_j_ref, ub, used, free, sc, p_info,
                               p_mean, reading_noise, h, order, step_var, theta_start, tol,
                               max_iterations)
    return out


def _attitude_passes(sm: SmoothResult, problem: Problem, ep: Epochs, psi0: NDArray,
                     t_j_ref: NDArray, ub: NDArray, used: NDArray, free: NDArray,
                     sc: NDArray, p_info: NDArray, p_mean: NDArray,
                     reading_noise: float, h: float,
                     order: int, step_var: ArrayLike | None, theta0: ArrayLike,
                     tol: float, max_passes: int) -> SmoothResult:
    """The full model's Gauss–Newton steps: the walk's and the constants' share of Psi.

    Psi_k is integrated from omega* less the walk and the constants, so it turns by
    ``-(eps_k + G_k d theta)`` (t0 body axes) when they change: ``eps = int Psi W dt``
    and ``G_k = int Psi [I, r_j] dt`` (:func:`attitude_sensitivity`). The banded steps
    of :func:`smooth` leave both out (eps is dense in W); over 1 h eps reaches ~0.7",
    50x the attitude's sigma (issue 19). Here every step is one pass of
    :class:`WalkAttitudeSRIF` over the record, linearized at the current constants and
    C* and at W = eps = 0 (the model is linear in them to ~1e-9 of the noise), which
    gives the constants, C*, eps_end and their joint covariance exactly.
    """
    n, nf = len(ep), len(free)
    nc = 3 + problem.model.n_params
    nu = ub.shape[1]
    theta, mat, u = sm.theta.copy(), sm.mat_ref.copy(), sm.u.copy()
    th0 = np.asarray(theta0, dtype=float)
    g_att = attitude_sensitivity(psi0, ep.r, h)[:, :, free]  # rad per unit of theta
    g_att_sc = g_att * (sc[:nf] / ATT_SCALE)
    e_scale = h * W_SCALE  # eps unit: e_(k+1) = e_k + (Psi_k w_k + Psi_(k+1) w_(k+1)) / 2
    lw, q = noise_model(problem, theta, reading_noise, h, order)
    s_steps = step_roots(q, step_var, n)
    p = nf + 3 + nu
    done = False
    passes = 0
    for passes in range(1, max_passes + 1):  # noqa: B007 (reported)
        turn0 = g_att @ (theta - th0)[free]  # Psi at theta (first order from theta0)
        psi = Rotation.from_rotvec(-turn0).as_matrix() @ psi0
        now = np.concatenate([theta[free], np.zeros(3), u]) / sc
        srif = WalkAttitudeSRIF(p, p_info, now, p_mean)
        for sl in chunks(n):
            _, rw, jw, jt = tensor_rows(problem, ep.select(sl), theta, free, sc, mat,
                                        psi[sl], t_j_ref[sl], lw, ub[sl], u)
            j_att = jt[:, :, nf:nf + 3]
            jt[:, :, :nf] -= j_att @ g_att_sc[sl]
            rows = np.concatenate([jw, -j_att * (e_scale / ATT_SCALE), jt, rw[:, :, None]],
                                  axis=2)
            for i, k in enumerate(range(sl.start, sl.stop)):
                srif.update(rows[i] if used[k] else None, s_steps[k - 1] if k else None,
                            psi[k - 1] if k else None, psi[k])
            del rows, jw, jt, rw
        x, cov_x = srif.solution()
        d_th = x[6:]
        theta[free] += d_th[:nf] * sc[:nf]
        mat = mat @ Rotation.from_rotvec(d_th[nf:nf + 3] * ATT_SCALE).as_matrix()
        u = u + d_th[nf + 3:] * U_SCALE
        eps_end = x[3:6] * e_scale
        sd = np.sqrt(np.maximum(np.diag(cov_x)[6:], 0.0))
        if np.all(np.abs(d_th) <= tol * sd):
            done = True
            break
    # the end attitude's error rotation (t0 body axes, rad): delta - eps_end - G_end theta
    lin = np.zeros((3, 6 + p))
    lin[:, 3:6] = -e_scale * np.eye(3)
    lin[:, 6:6 + nf] = -g_att[-1] * sc[:nf]
    lin[:, 6 + nf:9 + nf] = ATT_SCALE * np.eye(3)
    end_cov = lin @ cov_x @ lin.T
    cov = np.zeros((nc + 3 + nu, nc + 3 + nu))
    idx = np.concatenate([free, nc + np.arange(3 + nu)])
    cov[np.ix_(idx, idx)] = cov_x[6:, 6:] * np.outer(sc, sc)
    return SmoothResult(theta, sm.walk, mat, cov, sm.reading_noise, sm.rms,
                        sm.iterations, done, u, eps_end, 0.5 * (end_cov + end_cov.T),
                        passes)



class Smoothed(Method):
    """The ``smoothed`` estimation method: :func:`smooth` from the whole-record fit.

    Starts from the ``whole_record`` result (its unknowns, C* and branch) and matches the
    whole tensor at every sample, weighted by its noise covariance (newtonmeter 0
    enters every difference). Refuses when the fit is singular or does not converge.
    """

    name = "smoothed"
    title = "smoothed (weighted tensor fit)"
    # over seeds 0-9 of the 150 s scenario it beat whole_record on every seed, in
    # azimuth and vertical alike (tests/test_smoother.py): the primary when it estimates
    rank = 30
    requires = ("whole_record",)
    default = True

    def estimate(self, context: MethodContext) -> MethodResult:
        """The MAP estimate of Delta omega0, c, C* and the walk of omega*."""
        cx, problem = context, self.problem
        start = cx.results["whole_record"]
        ep_all = cx.epochs(np.arange(cx.n))
        dw0, c, _ = problem.split(start.match.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        psi = cx.psi(n_c, w_c)
        del n_c, w_c  # per-sample arrays are dropped once used (1 h: 26 MB per 3x3)
        f_mat = cx.earth(ep_all.t)
        f_end = f_mat[-1]
        ft = np.swapaxes(f_mat, -1, -2)
        basis, u_sd = self.anomaly_unknowns()
        t_j_ref = ft @ self.cfg.t_j @ f_mat
        u_basis = (ft[:, None] @ basis @ f_mat[:, None]) if len(basis) else None
        del f_mat, ft
        try:
            sm = smooth(problem, ep_all, start.match.theta, start.mat_je_ref, psi, t_j_ref,
                        self.cfg.quadrature_order, fixed_theta=cx.fixed_theta is not None,
                        present=cx.present, step_var=bridge_step_var(cx.bridges, cx.n),
                        u_basis=u_basis, u_sd=u_sd, prior=cx.priors.get(self.name))
        except np.linalg.LinAlgError as exc:  # a singular block: refuse this method only
            raise IllConditionedError(f"smoothed fit: singular system ({exc})") from None
        del psi, t_j_ref, u_basis
        if not sm.converged:
            raise ConvergenceError(f"smoothed fit did not converge in {sm.iterations} "
                                   "Gauss-Newton steps")
        dw0, c, _ = problem.split(sm.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        # Psi_end from the rates corrected for theta, turned back by the walk's
        # integral (~0.7" over 1 h: issue 19; 0.003" over 150 s)
        psi_end = (Rotation.from_rotvec(-sm.walk_attitude).as_matrix()
                   @ cx.psi(n_c, w_c)[-1])
        del n_c, w_c
        ep_w = Epochs(ep_all.t, ep_all.n_star, ep_all.omega_star - sm.walk, ep_all.q, ep_all.r)
        nc = 3 + problem.model.n_params
        sd = np.sqrt(np.diag(sm.cov)[:nc])
        cond = float("nan")  # of the constants' normal matrix (their unit-diagonal cov)
        if np.all(sd > 0):
            ev = np.linalg.eigvalsh(sm.cov[:nc, :nc] / np.outer(sd, sd))
            cond = float(np.sqrt(ev[-1] / ev[0]))
        if not np.all(cx.present):  # (a copy only if needed)
            ep_w = ep_w.select(cx.present)
        rms = np.sqrt(np.mean(problem.residuals(ep_w, sm.theta) ** 2, axis=0))
        e1_rms, e1_white = fit_quality(problem, ep_w, sm.theta)
        match = MatchResult(sm.theta, problem.labels, cond, rms, 6 * len(ep_w), "smoothed",
                            [start.match.theta, sm.theta], noise_ratio=e1_rms / e1_white)
        p = problem.n_unknowns
        cov_th = np.zeros((p, p))
        cov_th[:nc, :nc] = sm.cov[:nc, :nc]
        # The end attitude's sigma: C*'s with the walk's and the constants' share of
        # Psi_end and their correlations (smooth's end_cov), not C*'s alone.
        cov_end = sm.cov[nc:nc + 3, nc:nc + 3] if sm.end_cov is None else sm.end_cov
        sig = cx.sigma(sm.theta, cov_th, sm.mat_ref, cov_end, float(ep_all.t[0]),
                       hidden_u=len(basis) < 5)
        if len(basis):
            sig["anomaly"] = sm.u.tolist()
            sig["anomaly_sigma"] = np.sqrt(np.diag(sm.cov)[nc + 3:]).tolist()
        return MethodResult(self.name, match, problem.model.report(c),
                            f_end @ sm.mat_ref @ psi_end, float(ep_all.t[0]), sm.mat_ref,
                            start.branch, sigma=sig, cov_theta=cov_th)

    def anomaly_unknowns(self) -> tuple[NDArray, NDArray]:
        """The anomaly coordinates this fit estimates: basis (u, 3, 3) and prior sigma (u,).

        With ``extra_unknowns`` the two invariant ones (:func:`anomaly_basis`), free; with
        ``[field] anomaly_sigma`` all five, the other three (and the invariant ones
        without extra unknowns) under a prior of ``sqrt 2 anomaly_sigma`` (a unit
        tensor's coordinate of an isotropic U whose off-diagonal entries have that sigma).
        """
        basis = anomaly_basis(self.cfg.t_j)
        sd = np.full(5, np.sqrt(2.0) * self.cfg.anomaly_sigma)
        if self.cfg.extra_unknowns:
            sd[:2] = np.inf
        keep = np.isfinite(sd) & (sd > 0) | np.isinf(sd)
        return basis[keep], sd[keep]
