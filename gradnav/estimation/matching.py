"""Invariant matching (paper §4): estimate Delta omega0 and the error coefficients.

Unknowns ``theta = (Delta omega0 (3), c (m)[, k2, k3])``. For given theta the readings
and omega* are corrected exactly (:func:`gradnav.model.errormodels.corrected`), T_E is
re-formed by (3.4), and its invariants must equal those of T_J (4.1). Residuals per
epoch, scaled so the three equations weigh alike (SPEC §2)::

    e1 = tr T_c,   e2 = (I2(T_c) - I2_J) / |T_J| - k2,   e3 = (I3(T_c) - I3_J) / |T_J|^2 - k3

k2, k3 are the optional extra unknowns that absorb a constant anomaly.

Two solvers of the same problem:

:func:`solve_lsq`
    one-shot nonlinear least squares over all epochs (scipy ``least_squares``,
    Levenberg–Marquardt, analytic Jacobian, from theta = 0).
:class:`PiecewiseSolver`
    the paper's scheme: at each epoch (every 0.12 s) the linear equations (4.2) with
    (3.5) substituted are added to the normal equations; at the end of a segment they
    are solved, the corrections applied, and the next segment's equations are formed
    from the corrected data.

Linearization of the invariants about T (derived, checked against finite differences):
``dI1 = -tr dT``, ``dI2 = tr(T) tr(dT) - tr(T dT)``, ``dI3 = -tr(A dT)`` with A the
cofactors; (4.2) drops the ``tr(T) tr(dT)`` term (second order, as tr T* -> 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from gradnav.exceptions import ConvergenceError, IllConditionedError
from gradnav.model.errormodels import ErrorModel, corrected, p_matrices
from gradnav.model.tensor import cofactors, invariants, skew, sym, tensor_estimate

DW0_SCALE = 1e-7
K_SCALE = 1e-10
DEFAULT_MAX_CONDITION = 1e6
STAGE_RETRIES = (1.0, 2.0, 0.5, 4.0)
"""Factors on the continuation's stage times, tried in turn (:func:`solve_lsq`)."""


CHUNK = 4096
"""Samples per block where per-sample terms are formed: the Jacobians of a whole record
(360 000 samples in 1 h at 100 Hz) never exist at once, only their products do."""


def chunks(n: int, size: int | None = None) -> list[slice]:
    """Consecutive slices covering ``range(n)``, each of ~``size`` and none of 1 (n >= 2).

    ``size`` is :data:`CHUNK` if omitted (read at the call: a test may change it).

    Near-equal parts: a part of one sample would make numpy drop an axis of length 1
    and reorder its loops, so that a block's per-sample values could differ in rounding
    from the same samples' values in a larger block.
    """
    parts = max(1, min(-(-n // (CHUNK if size is None else size)), n // 2))
    edges = (np.arange(parts + 1) * n) // parts
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


MAX_NOISE_RATIO = 10.0
"""Refuse a fit whose trace residual is this many times its own white-noise level..."""

MIN_REL_RESIDUAL = 1e-4
"""...and larger than this fraction of |T_J| (~0.4 E): smaller residuals are accepted
whatever their ratio (noise-free data, where a slightly wrong model dominates the white
floor). The local minima met in the §7 scenario sit at ~3e-2 |T_J|."""


def white_noise_rms(x: NDArray) -> float:
    """RMS of the white part of an evenly spaced series, from its 6th differences.

    For white noise of variance s^2 the 6th difference has variance C(12, 6) s^2 = 924 s^2;
    a smooth part (period P >> the spacing dt) is damped by (2 pi dt / P)^6, so even at
    the paper's 0.12 s epochs a 1 rad/s swing leaves ~3e-6 of its amplitude.

    Parameters
    ----------
    x : ndarray, shape (k,)
        k > 6.

    Returns
    -------
    float
    """
    d = np.diff(np.asarray(x, dtype=float), 6)
    return float(np.sqrt(np.mean(d * d) / 924.0))


@dataclass
class Epochs:
    """The data of the matching equations at a set of epochs.

    Attributes
    ----------
    t : ndarray, shape (k,)
        s.
    n_star : ndarray, shape (k, 3, 3)
        Measured N*, s^-2.
    omega_star : ndarray, shape (k, 3)
        omega* from the prior, s^-1.
    q : ndarray, shape (k, m, 3, 3)
        Q_j of the error model.
    r : ndarray, shape (k, m, 3)
        r_j = int vee(Q_j) dt.
    """

    t: NDArray[np.float64]
    n_star: NDArray[np.float64]
    omega_star: NDArray[np.float64]
    q: NDArray[np.float64]
    r: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)

    def select(self, idx) -> Epochs:
        """Subset of the epochs."""
        return Epochs(self.t[idx], self.n_star[idx], self.omega_star[idx], self.q[idx],
                      self.r[idx])


@dataclass(frozen=True)
class Problem:
    """The matching problem's fixed parts.

    Attributes
    ----------
    model : ErrorModel
    t_j : ndarray, shape (3, 3)
        The navigator's T_J (ENU), s^-2, whose invariants are matched.
    extra_unknowns : bool
        Add k2, k3.
    """

    model: ErrorModel
    t_j: NDArray[np.float64]
    extra_unknowns: bool = False

    @property
    def n_unknowns(self) -> int:
        """3 + m (+ 2)."""
        return 3 + self.model.n_params + (2 if self.extra_unknowns else 0)

    @property
    def scale(self) -> NDArray[np.float64]:
        """Typical size of every unknown; the solvers work in units of these."""
        s = [DW0_SCALE] * 3 + [self.model.scale] * self.model.n_params
        return np.array(s + ([K_SCALE] * 2 if self.extra_unknowns else []))

    @property
    def tolerance(self) -> NDArray[np.float64]:
        """A priori 1 sigma of every unknown (inf: none): the error model's budget."""
        return np.concatenate([np.full(3, np.inf), self.model.tolerance,
                               np.full(2 if self.extra_unknowns else 0, np.inf)])

    @property
    def prior_precision(self) -> NDArray[np.float64]:
        """1 / :attr:`tolerance` ^2 (0: no prior), theta^-2."""
        return 1.0 / self.tolerance**2

    @property
    def labels(self) -> list[str]:
        """Names of the unknowns."""
        return ["dw0x", "dw0y", "dw0z"] + self.model.labels + (
            ["k2", "k3"] if self.extra_unknowns else [])

    @property
    def norm(self) -> float:
        """|T_J| (Frobenius), s^-2."""
        return float(np.linalg.norm(self.t_j))

    @property
    def target(self) -> NDArray[np.float64]:
        """(I1, I2, I3) of T_J."""
        return invariants(self.t_j)

    def split(self, theta: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """(Delta omega0, c, k) from theta."""
        m = self.model.n_params
        k = theta[3 + m:] if self.extra_unknowns else np.zeros(2)
        return theta[:3], theta[3:3 + m], k

    def tensor(self, ep: Epochs, theta: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Corrected (T_c, N_c, omega_c) at the epochs."""
        dw0, c, _ = self.split(theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        return tensor_estimate(n_c, w_c), n_c, w_c

    def residuals(self, ep: Epochs, theta: NDArray) -> NDArray[np.float64]:
        """Scaled residuals (e1, e2, e3) per epoch, shape (k, 3), s^-2."""
        out = np.empty((len(ep), 3))
        for sl in chunks(len(ep)):  # the corrected tensors of a block at a time
            out[sl] = self._residuals(ep.select(sl), theta)
        return out

    def _residuals(self, ep: Epochs, theta: NDArray) -> NDArray[np.float64]:
        t_c, _, _ = self.tensor(ep, theta)
        _, _, k = self.split(theta)
        inv = invariants(t_c)
        tgt, nrm = self.target, self.norm
        return np.stack([-inv[:, 0], (inv[:, 1] - tgt[1]) / nrm - k[0],
                         (inv[:, 2] - tgt[2]) / nrm**2 - k[1]], axis=-1)

    def tensor_jacobian(self, ep: Epochs, w_c: NDArray) -> NDArray[np.float64]:
        """dT_c/dtheta for Delta omega0 and c, shape (k, 3 + m, 3, 3)."""
        w = skew(w_c)[:, None]
        dw = -np.concatenate([np.broadcast_to(np.eye(3), (len(ep), 3, 3)), ep.r], axis=1)
        sd = skew(dw)
        dt = w @ sd + sd @ w
        dt[:, 3:] += sym(ep.q)
        return dt

    def jacobian(self, ep: Epochs, theta: NDArray) -> NDArray[np.float64]:
        """D residuals / d theta, shape (k, 3, n_unknowns)."""
        out = np.empty((len(ep), 3, self.n_unknowns))
        for sl in chunks(len(ep)):  # dT_c/dtheta (k, 3 + m, 3, 3) of a block at a time
            out[sl] = self._jacobian(ep.select(sl), theta)
        return out

    def _jacobian(self, ep: Epochs, theta: NDArray) -> NDArray[np.float64]:
        t_c, _, w_c = self.tensor(ep, theta)
        dt = self.tensor_jacobian(ep, w_c)
        tr_dt = np.trace(dt, axis1=-2, axis2=-1)
        tr_t = np.trace(t_c, axis1=-2, axis2=-1)[:, None]
        d2 = tr_t * tr_dt - np.einsum("kij,kpji->kp", t_c, dt)
        d3 = -np.einsum("kij,kpji->kp", cofactors(t_c), dt)
        nrm = self.norm
        jac = np.zeros((len(ep), 3, self.n_unknowns))
        jac[:, 0, : dt.shape[1]] = tr_dt
        jac[:, 1, : dt.shape[1]] = d2 / nrm
        jac[:, 2, : dt.shape[1]] = d3 / nrm**2
        if self.extra_unknowns:
            jac[:, 1, -2] = -1.0
            jac[:, 2, -1] = -1.0
        return jac

    def paper_rows(self, ep: Epochs, theta: NDArray) -> tuple[NDArray, NDArray]:
        """The linear equations (4.2) with (3.5), at the data corrected by ``theta``.

        Unknowns: the errors still left in the corrected data, ``(Delta omega0, c)``
        (and increments of k2, k3). Returns ``A`` (k, 3, n) and ``b`` (k, 3), scaled like
        :meth:`residuals`: ``A z = b``.
        """
        t_c, _, w_c = self.tensor(ep, theta)
        dw0, c, k = self.split(theta)
        del dw0, c
        # G_p: first-order dT per unit error, (3.5): Phi(w*)Phi(e_m) + Phi(e_m)Phi(w*), P_j
        w = skew(w_c)[:, None]
        e = skew(np.eye(3))[None]
        g = np.concatenate([w @ e + e @ w, p_matrices(ep.q, ep.r, w_c)], axis=1)
        inv = invariants(t_c)
        tgt, nrm = self.target, self.norm
        a = np.zeros((len(ep), 3, self.n_unknowns))
        a[:, 0, : g.shape[1]] = np.trace(g, axis1=-2, axis2=-1)
        a[:, 1, : g.shape[1]] = np.einsum("kij,kpji->kp", t_c, g) / nrm
        a[:, 2, : g.shape[1]] = np.einsum("kij,kpji->kp", cofactors(t_c), g) / nrm**2
        if self.extra_unknowns:
            a[:, 1, -2] = -1.0
            a[:, 2, -1] = -1.0
        b = np.stack([-inv[:, 0], (tgt[1] + k[0] * nrm - inv[:, 1]) / nrm,
                      (tgt[2] + k[1] * nrm**2 - inv[:, 2]) / nrm**2], axis=-1)
        return a, b


def condition_number(jac: NDArray) -> float:
    """Condition number of a Jacobian (rows, n) with its columns scaled to unit norm."""
    j = jac.reshape(-1, jac.shape[-1])
    norms = np.linalg.norm(j, axis=0)
    if np.any(norms == 0):
        return float("inf")
    sv = np.linalg.svd(j / norms, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


@dataclass
class MatchResult:
    """Estimated unknowns.

    Attributes
    ----------
    theta : ndarray, shape (n,)
        Delta omega0 (s^-1), c, [k2, k3].
    labels : list of str
    condition_number : float
        Of the column-scaled Jacobian (LSQ) or equation matrix (piecewise, last segment).
    rms : ndarray, shape (3,)
        RMS of the three scaled residuals at the solution, s^-2.
    n_equations : int
    method : str
        ``"lsq"`` or ``"paper"``.
    history : list of ndarray
        theta after each segment (piecewise) or the single solution.
    steps : list of (float, ndarray)
        (segment end time s, theta) after every refinement (piecewise only).
    noise_ratio : float
        RMS of the trace residual e1 over its white-noise level
        (:func:`fit_quality`): ~1 at the solution, hundreds in a local minimum.
    """

    theta: NDArray[np.float64]
    labels: list[str]
    condition_number: float
    rms: NDArray[np.float64]
    n_equations: int
    method: str
    history: list[NDArray[np.float64]] = field(default_factory=list)
    steps: list[tuple[float, NDArray[np.float64]]] = field(default_factory=list)
    noise_ratio: float = float("nan")


@dataclass(frozen=True)
class Prior:
    """A Gaussian prior on theta: what earlier data (a part before a split) told.

    Attributes
    ----------
    mean : ndarray, shape (p,)
        theta's prior mean (theta units).
    info : ndarray, shape (p, p)
        Its information (inverse covariance), theta^-2; zero rows and columns where
        nothing is known (Delta omega0 of a new part).
    """

    mean: NDArray[np.float64]
    info: NDArray[np.float64]

    @classmethod
    def from_posterior(cls, theta: NDArray, cov: NDArray, known: NDArray) -> Prior:
        """The prior a posterior (theta, cov (p, p)) gives on the unknowns ``known`` (bool)."""
        p = len(theta)
        idx = np.flatnonzero(np.asarray(known) & (np.diag(cov) > 0))
        info = np.zeros((p, p))
        if len(idx):
            sub = cov[np.ix_(idx, idx)]
            d = np.sqrt(np.diag(sub))
            info[np.ix_(idx, idx)] = np.linalg.pinv(sub / np.outer(d, d),
                                                    hermitian=True) / np.outer(d, d)
        return cls(np.asarray(theta, dtype=float).copy(), 0.5 * (info + info.T))

    @property
    def sd(self) -> NDArray[np.float64]:
        """Marginal 1 sigma per unknown (inf where nothing is known)."""
        p = len(self.mean)
        out = np.full(p, np.inf)
        idx = np.flatnonzero(np.diag(self.info) > 0)
        if len(idx):
            cov = np.linalg.pinv(self.info[np.ix_(idx, idx)], hermitian=True)
            out[idx] = np.sqrt(np.maximum(np.diag(cov), 0.0))
        return out

    def rows(self, scale: NDArray) -> tuple[NDArray, NDArray]:
        """``A x - b``: the prior's whitened rows in scaled unknowns ``x = theta / scale``."""
        ev, vec = np.linalg.eigh(self.info)
        keep = ev > 1e-14 * max(ev.max(initial=0.0), 1e-300)
        lt = (vec[:, keep] * np.sqrt(ev[keep])).T  # L' with L L' = info
        return lt * scale, lt @ self.mean


def _refuse_if_ill(cond: float, max_condition: float, n_eq: int, n_unk: int) -> None:
    if n_eq < n_unk:
        raise IllConditionedError(
            f"only {n_eq} equations for {n_unk} unknowns: the record is too short")
    if not np.isfinite(cond) or cond > max_condition:
        raise IllConditionedError(
            f"matching system is ill-conditioned (condition number {cond:.3g} > "
            f"{max_condition:.3g}): the motion does not excite all unknowns; use a longer "
            "record, more motion, or fewer unknowns")


def _lm(problem: Problem, ep: Epochs, x0: NDArray,
        prior_rows: tuple[NDArray, NDArray] | None = None) -> tuple[NDArray, NDArray]:
    """Levenberg–Marquardt in scaled unknowns from ``x0``: (x, scaled Jacobian at x).

    ``prior_rows`` ``(A, b)`` adds the rows ``A x - b`` (a Gaussian prior).
    """
    sc = problem.scale
    n_unk = problem.n_unknowns
    pa, pb = (np.zeros((0, n_unk)), np.zeros(0)) if prior_rows is None else prior_rows

    def fun(x):
        return np.concatenate([problem.residuals(ep, x * sc).ravel(), pa @ x - pb])

    def jac(x):
        j = problem.jacobian(ep, x * sc).reshape(-1, n_unk) * sc
        return np.concatenate([j, pa])

    if not len(pa):
        sol = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15, max_nfev=200 * n_unk)
        return sol.x, jac(sol.x)
    # With a prior the cost has flat valleys (the poorly observed combinations) along
    # which LM creeps for thousands of evaluations without meeting its tolerances: a
    # short LM into the basin, then Gauss–Newton steps, which solve the nearly linear
    # problem there exactly (kept while the cost falls).
    # From a previous stage's solution the LM is skipped: Gauss–Newton with halving.
    x = np.asarray(x0, dtype=float)
    if not np.any(x):
        x = least_squares(fun, x, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                          max_nfev=10 * n_unk).x
    r = fun(x)
    cost = float(r @ r)
    for _ in range(20):
        j = jac(x)
        step = np.linalg.lstsq(j, -r, rcond=None)[0]
        for _ in range(10):
            trial = x + step
            r_t = fun(trial)
            if float(r_t @ r_t) <= cost:
                break
            step = step / 2
        else:
            break
        x, r, cost = trial, r_t, float(r_t @ r_t)
        if np.max(np.abs(step)) < 1e-6:
            break
    return x, jac(x)


def fit_quality(problem: Problem, ep: Epochs, theta: NDArray) -> tuple[float, float]:
    """How well theta fits: (RMS of the trace residual e1, its white-noise level), s^-2.

    e1 = tr T_c is Laplace's equation: no anomaly or extra unknown enters it, and at the
    solution it is the readings' white noise (plus the slow random walk that omega*
    integrates, which the 6th differences remove). A local minimum of the matching cost
    leaves a residual that is smooth in time and hundreds of times that level (the §7
    scenario with biases: 1e-7 s^-2 against 2.5e-10 s^-2).

    Parameters
    ----------
    problem : Problem
        The matching problem.
    ep : Epochs
        Evenly spaced.
    theta : ndarray
        The unknowns.

    Returns
    -------
    (float, float)
        ``rms(e1)`` and :func:`white_noise_rms` of e1 (NaN with fewer than 8 epochs).
    """
    e1 = problem.residuals(ep, theta)[:, 0]
    rms = float(np.sqrt(np.mean(e1 * e1)))
    return rms, (white_noise_rms(e1) if len(e1) > 7 else float("nan"))


def _converged(problem: Problem, ep: Epochs, theta: NDArray) -> tuple[bool, float, str]:
    rms, white = fit_quality(problem, ep, theta)
    ratio = rms / white if white > 0 else float("inf")
    bad = bool(np.isfinite(white) and ratio > MAX_NOISE_RATIO
               and rms > MIN_REL_RESIDUAL * problem.norm)
    why = (f"the matching stopped in a local minimum: the trace residual (rms {rms:.3g} s^-2) "
           f"is {ratio:.3g}x its white-noise level {white:.3g} s^-2; the initial errors are "
           "too large for this record's first segment (try other segments_s)")
    return not bad, ratio, why


def solve_lsq(
    problem: Problem, ep: Epochs, max_condition: float = DEFAULT_MAX_CONDITION,
    theta0: NDArray | None = None, stages: Sequence[float] | None = None,
    stage_step: int = 1, prior: Prior | None = None,
) -> MatchResult:
    """Nonlinear least squares (Levenberg–Marquardt) over all epochs.

    Parameters
    ----------
    problem : Problem
        The matching problem.
    ep : Epochs
        In time order.
    max_condition : float
        Refuse the estimate above this condition number of the scaled Jacobian.
    theta0 : ndarray, optional
        Initial guess (zero if omitted).
    stages : sequence of float, optional
        Continuation in time: before the fit over all epochs, fit the epochs up to
        ``ep.t[0] + stages[k]`` for each k in turn, each from the previous solution
        (stages past the record's end are skipped; a stage's own conditioning is not
        checked, only the final fit's). The residuals grow with the error of omega*,
        which grows with time (linearly for constant biases: after 150 s a bias
        difference of 1e-6 m/s^2 has turned into a rate error of 1.5e-4 s^-1, whose
        ``2 omega d_omega`` term is ~30 |T|), so over the whole record the cost has
        local minima that a start from zero can fall into; over a short first stage
        it has not, and each later stage starts inside the basin.
    stage_step : int
        Use every ``stage_step``-th epoch in the stages (the final fit uses all).
    prior : Prior, optional
        What earlier data told (a part before a split): replaces the error budget's
        prior, and theta starts at its mean.

    Raises
    ------
    IllConditionedError
        If the scaled Jacobian's condition number exceeds ``max_condition``.
    ConvergenceError
        If every schedule ends in a local minimum (:func:`fit_quality`).
    """
    sc = problem.scale
    n_unk = problem.n_unknowns
    _refuse_if_ill(1.0, max_condition, 3 * len(ep), n_unk)
    x_start = np.zeros(n_unk) if theta0 is None else np.asarray(theta0) / sc
    if stage_step < 1:
        raise ValueError(f"stage_step must be a positive integer, got {stage_step}")
    # The continuation's basin is not monotonic in the stage lengths: should the fit
    # stop in a local minimum (fit_quality), the schedule is retried stretched/shrunk.
    schedules = [()] if not stages else [np.asarray(stages, float) * k for k in STAGE_RETRIES]
    pw = None
    if prior is not None:
        known = np.diag(prior.info) > 0
        x_start = np.where(known, prior.mean / sc, x_start)
    if prior is not None or np.any(problem.prior_precision > 0):
        # the prior (the error budget, or what earlier data told), weighed like the noise
        level = white_noise_rms(problem.residuals(ep, x_start * sc)[:, 0])
        if prior is not None:
            pa, pb = prior.rows(sc)
        else:
            keep = problem.prior_precision > 0
            pa = np.diag(sc * np.sqrt(problem.prior_precision))[keep]
            pb = np.zeros(len(pa))
        pw = (level * pa, level * pb)
    for sched in schedules:
        x0 = x_start
        for end in sched:
            if len(ep) == 0 or ep.t[0] + end >= ep.t[-1]:
                break
            idx = np.flatnonzero(ep.t <= ep.t[0] + end + 1e-9)[::stage_step]
            if 3 * len(idx) > 2 * n_unk:
                x0, _ = _lm(problem, ep.select(idx), x0, pw)
        x, j = _lm(problem, ep, x0, pw)
        theta = x * sc
        ok, ratio, why = _converged(problem, ep, theta)
        if ok:
            break
    cond = condition_number(j)
    # A model with an error budget (a prior) is determined whatever the conditioning:
    # its poorly observed combinations are named instead (gradnav.estimation.sigma.poorly_observed).
    _refuse_if_ill(cond if pw is None else 1.0, max_condition, 3 * len(ep), n_unk)
    if not ok:
        raise ConvergenceError(why)
    rms = np.sqrt(np.mean(problem.residuals(ep, theta) ** 2, axis=0))
    return MatchResult(theta, problem.labels, cond, rms, 3 * len(ep), "lsq", [theta],
                       noise_ratio=ratio)


class PiecewiseSolver:
    """The paper's linearize-and-refine scheme, fed epoch by epoch.

    Each segment's epochs are kept; at the segment's end its equations (4.2) are formed
    at the current estimate, their normal equations solved, the corrections applied to
    omega* and the readings, and the equations re-formed from the corrected data, until
    the correction is negligible (Gauss–Newton, with step halving should the residual
    grow). The first segment needs ~10–20 such refinements, because the nonlinear terms
    dominate at first (dT ~ 60 |T|: a Newton step on the cubic invariant I3 then only
    removes a fraction of the error); the later ones, starting from the previous
    segment's estimate, one or two. The estimate of the last segment is the result.

    Parameters
    ----------
    problem : Problem
    boundaries : sequence of float
        Segment end times relative to t0, s, increasing.
    t0 : float
        Start of the record, s.
    max_condition : float
        Refuse the final estimate above this condition number.
    complete : bool
        Linearize with the complete first-order term (the Jacobian of the exact
        residuals, which keeps the ``tr(T*) tr(dT)`` term of dI2 that (4.2) drops).
        With ``False`` the rows are the paper's (4.2) literally; far from the solution,
        where tr T* is large, the dropped term is as large as the kept ones and the
        refinement stalls or diverges (tests/test_matching.py shows both).
    max_refinements : int
        Per segment.
    accumulate : bool
        Keep the earlier segments' normal equations: each solved segment's normal
        matrix, linearized at its solution, is carried into the later ones as the
        information of a Gaussian prior (recursive least squares), so the last
        segment's estimate is ~ the least-squares fit of every epoch so far. With
        ``False`` (the paper read literally: each segment's equations are formed "from
        the corrected data" and solved alone) the result is the least-squares minimum
        of the last segment's epochs only (tests/test_matching.py): on the §7
        scenario, seed 11, rho errs 6.9e-9 m against 8e-10 m for a fit of 0-125 s,
        because 40-125 s alone determine rho less well.
    """

    def __init__(self, problem: Problem, boundaries, t0: float = 0.0,
                 max_condition: float = DEFAULT_MAX_CONDITION, complete: bool = True,
                 max_refinements: int = 60, accumulate: bool = False) -> None:
        b = np.asarray(boundaries, dtype=float)
        if b.ndim != 1 or len(b) == 0 or np.any(np.diff(b) <= 0) or b[0] <= 0:
            raise ValueError(f"segment boundaries must be increasing positive times, got {b}")
        self.problem = problem
        self.boundaries = t0 + b
        self.max_condition = max_condition
        self.complete = complete
        self.max_refinements = max_refinements
        self.accumulate = accumulate
        n = problem.n_unknowns
        self._info = np.zeros((n, n))  # earlier segments' normal matrix (scaled units)
        self._info_at = np.zeros(n)  # ... linearized at this theta
        self.theta = np.zeros(problem.n_unknowns)
        self.history: list[NDArray] = []
        self.refinements: list[int] = []
        #: (segment end time, theta) after every refinement: the convergence record.
        self.steps: list[tuple[float, NDArray]] = []
        self._segment = 0
        self._pending: list[Epochs] = []
        self.condition = float("nan")
        self.n_equations = 0
        self.n_tried = 0  # equations of every segment tried, solved or singular

    @property
    def done(self) -> bool:
        """True once every segment has been solved."""
        return self._segment >= len(self.boundaries)

    def add(self, ep: Epochs) -> None:
        """Add epochs (in time order); a segment is solved when the next one begins."""
        seg = np.searchsorted(self.boundaries, ep.t - 1e-9, side="left")
        for j in np.unique(seg):
            if j > self._segment:
                self._solve()
                self._segment = int(j)
            if self.done:
                break
            self._pending.append(ep.select(seg == j))

    def rows(self, ep: Epochs, theta: NDArray) -> tuple[NDArray, NDArray]:
        """Linear equations ``A z = b`` (scaled unknowns) at ``theta``, (k*3, n), (k*3,)."""
        if self.complete:  # Newton step on the exact residuals: A = -J, b = e
            a = -self.problem.jacobian(ep, theta)
            b = self.problem.residuals(ep, theta)
        else:
            a, b = self.problem.paper_rows(ep, theta)
        return a.reshape(-1, a.shape[-1]) * self.problem.scale, b.ravel()

    def _normal(self, ep: Epochs, theta: NDArray) -> tuple[NDArray, NDArray, float]:
        # normal equations, accumulated epoch by epoch (= summed over the rows), plus
        # the earlier segments' (zero unless accumulating)
        a, b = self.rows(ep, theta)
        dx = (self._info_at - theta) / self.problem.scale
        return (a.T @ a + self._info, a.T @ b + self._info @ dx,
                float(b @ b + dx @ self._info @ dx))

    def _solve(self) -> None:
        if not self._pending:
            return
        ep = Epochs(*(np.concatenate([getattr(e, f) for e in self._pending])
                      for f in ("t", "n_star", "omega_star", "q", "r")))
        self._pending = []
        self.n_tried += 3 * len(ep)
        sc = self.problem.scale
        theta = self.theta
        ata, atb, cost = self._normal(ep, theta)
        k = 0
        while k < self.max_refinements:
            k += 1
            d = np.sqrt(np.diag(ata))
            if np.any(d == 0) or not np.all(np.isfinite(ata)):  # overflowed: no solution
                self.condition = float("inf")
                return
            ev = np.linalg.eigvalsh(ata / np.outer(d, d))
            self.condition = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
            if not np.isfinite(self.condition):
                return
            z = np.linalg.solve(ata, atb)
            for _ in range(30):  # halve the step while the residual grows
                trial = theta + z * sc
                ata_t, atb_t, cost_t = self._normal(ep, trial)
                if cost_t <= cost or np.max(np.abs(z)) < 1e-9:
                    break
                z = z / 2
            theta, ata, atb, cost = trial, ata_t, atb_t, cost_t
            self.steps.append((float(ep.t[-1]), theta.copy()))
            if np.max(np.abs(z)) < 1e-7:
                break
        self.theta = theta
        if self.accumulate:
            a, _ = self.rows(ep, theta)
            self._info = self._info + a.T @ a
            self._info_at = theta.copy()
        self.n_equations += 3 * len(ep)
        self.history.append(theta.copy())
        self.refinements.append(k)

    def finish(self, ep_last: Epochs | None = None) -> MatchResult:
        """Solve what is pending and return the estimate.

        Parameters
        ----------
        ep_last : Epochs, optional
            Evenly spaced epochs to report the residuals on and to check the fit with
            (:func:`fit_quality`).

        Raises
        ------
        IllConditionedError
            If no segment could be solved or the last one was ill-conditioned.
        ConvergenceError
            If the fit on ``ep_last`` is a local minimum, not the solution.
        """
        self._solve()
        n_unk = self.problem.n_unknowns
        if not self.history:  # every segment singular: ill-conditioned, unless too few rows
            _refuse_if_ill(float("inf"), self.max_condition, self.n_tried, n_unk)
        _refuse_if_ill(self.condition, self.max_condition, self.n_equations, n_unk)
        rms, ratio = np.full(3, np.nan), float("nan")
        if ep_last is not None:
            rms = np.sqrt(np.mean(self.problem.residuals(ep_last, self.theta) ** 2, axis=0))
            ok, ratio, why = _converged(self.problem, ep_last, self.theta)
            if not ok:
                raise ConvergenceError(why)
        return MatchResult(self.theta.copy(), self.problem.labels, self.condition, rms,
                           self.n_equations, "paper", list(self.history), list(self.steps),
                           noise_ratio=ratio)
