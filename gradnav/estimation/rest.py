"""Levelling at rest: newtonmeter 0 as a gravity measurement, fused with the tensor.

Where the pivot O is at rest on the Earth (a rig, a vehicle standing), newtonmeter 0 at
the unknown offset r from O reads

    f0 - N r = gamma C' zeta                                     (SPEC §5)

(N the measured (3.1) tensor, gamma the gravity magnitude, zeta the up direction of J),
which fixes the vertical far better than the tensor does: one sample of 1e-10 m/s^2
noise against g levels to ~1e-11 rad. The method ``smoothed_rest``
(:class:`SmoothedRest`, registered in ``gradnav.methods``, not computed unless named:
``gradnav estimate --methods ...,smoothed_rest``) starts from the ``smoothed``
estimate and

1. **detects rest** by fitting the model in consecutive windows of
   :data:`REST_WINDOW_S` over the whole record, each with its own (r, gamma) and
   attitude correction, and comparing the whitened residual to the noise: the RMS of
   ``f0 - N r - gamma C' zeta`` over its expected white-noise level
   ``sigma sqrt((1 + sum k_i)^2 + sum k_i^2)``, k_i = r_i / rho_i (f0 - N r is that
   linear combination of the four readings). At rest the ratio is ~1; a linear
   acceleration of the pivot, or an error of newtonmeter 0 the model lacks (a scale
   factor against g), raises it. Above :data:`REST_MAX_RATIO` in any window the fusion
   is refused (:class:`~gradnav.exceptions.EstimationRefused`), naming the worst window
   and its ratio;
2. **fuses**: in the first and the last window, a Gauss–Newton fit of (r, gamma, delta,
   Delta) with delta the rotation of the smoothed attitude (body axes) and Delta a rate
   error constant over the window (:func:`gravity_fit`), weighted by the
   readings' noise, plus the tensor's information on delta as a prior (the smoothed
   fit's conditional information: the tensor's Jacobian with respect to the attitude,
   whitened by its noise covariance, over every sample). Gravity fixes the tilt; the
   tensor keeps the azimuth (about the vertical gravity says nothing) and, through its
   tilt–azimuth correlation, the azimuth improves too. The first window gives C*, the
   last the final attitude; in short windows the rate errors the smoothed fit leaves
   (its Delta omega0 and walk, ~1e-11 s^-1) are a constant Delta.

What it cannot know: the deflection of the vertical (gravity's direction is the
astronomic one, the navigator's zeta the geodetic one), so the vertical it reaches is
off by the deflection: the realistic limit SPEC §5 describes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.estimation.matching import white_noise_rms
from gradnav.estimation.methods import Method, MethodContext, MethodResult
from gradnav.estimation.noise import effective_arms, tensor_noise_covariance
from gradnav.exceptions import EstimationRefused
from gradnav.model.errormodels import corrected
from gradnav.model.tensor import TRIU, skew

#: Length of the detector's and the fusion's windows, s.
REST_WINDOW_S = 2.0
#: Rest when every window's whitened residual RMS is at most this many times the noise.
REST_MAX_RATIO = 3.0

_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class GravityFit:
    """One window's fit of ``f0 - N r = gamma Psi' exp(-Phi(delta)) v``.

    Attributes
    ----------
    delta : ndarray, shape (3,)
        Rotation of the reference attitude, body axes at the window's reference, rad:
        the fitted attitude is ``C_ref exp(Phi(delta))``.
    lever_arm : ndarray, shape (3,)
        r, the offset of M0 from O, body axes, m.
    gamma : float
        Gravity, m/s^2.
    rms : float
        RMS residual, m/s^2.
    ratio : float
        ``rms`` over its white-noise level (~1 at rest).
    """

    delta: NDArray[np.float64]
    lever_arm: NDArray[np.float64]
    gamma: float
    rms: float
    ratio: float


def fixed_point_noise(sigma: float, arms: NDArray, lever_arm: NDArray) -> float:
    """White-noise level of each component of ``f0 - N r``, m/s^2.

    ``N r = sum_i r_i (f_i - f_0) / rho_i``: f0 enters with ``1 + sum k_i`` and f_i with
    ``-k_i``, k_i = r_i / rho_i, each reading component of noise ``sigma``.
    """
    k = np.asarray(lever_arm, float) / np.asarray(arms, float)
    return float(sigma * np.sqrt((1 + k.sum()) ** 2 + np.sum(k**2)))


def gravity_fit(f0: NDArray, n_c: NDArray, psi: NDArray, v: NDArray, sigma: float,
                arms: NDArray, prior: NDArray, h: float, ref: int = 0,
                iterations: int = 4) -> GravityFit:
    """Fit one window: Gauss–Newton in (r, gamma, delta, Delta), linear but for delta.

    Delta is a constant rate error over the window (body axes, s^-1: what the smoothed
    fit's rate leaves, its walk among it): Psi(t) then turns by
    ``eps(t) = Psi(t)' int_ref^t Psi(s) ds Delta`` (first order), so ``C' zeta`` moves by
    ``Phi(C' zeta) eps``; without it the windows late in a record drift by ~1e-10 m/s^2.

    Parameters
    ----------
    f0 : ndarray, shape (k, 3)
        Newtonmeter 0, body axes, m/s^2.
    n_c : ndarray, shape (k, 3, 3)
        Corrected N, s^-2.
    psi : ndarray, shape (k, 3, 3)
        Body increments from the window's reference, ``C(t_k) = F_k C_ref Psi_k``.
    v : ndarray, shape (k, 3)
        ``C_ref' F_k' zeta``: the up direction in body axes at the reference.
    sigma : float
        Reading noise, m/s^2.
    arms : ndarray, shape (3,)
        Corrected arms rho_i, m.
    prior : ndarray, shape (3, 3)
        Information on delta from the tensor, rad^-2 (zero: none).
    h : float
        Sample step, s.
    ref : int
        Index of the reference sample in the window (Psi there is the identity).
    iterations : int
        Gauss–Newton steps (delta is arcseconds: two suffice).
    """
    k = len(f0)
    pt = np.swapaxes(psi, -1, -2)
    # int_ref^t Psi ds by the trapezoid rule, then Psi' of it: (k, 3, 3).
    acc = np.concatenate([np.zeros((1, 3, 3)),
                          np.cumsum(0.5 * h * (psi[1:] + psi[:-1]), axis=0)])
    drift = pt @ (acc - acc[ref])
    prior_l = np.linalg.cholesky(prior).T if np.any(prior) else None
    v = np.array(v, dtype=float)

    def model(x: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        # x = (r, gamma, delta, Delta); returns the residual (k, 3), w = R' v and u.
        w = Rotation.from_rotvec(x[4:7]).inv().apply(v)
        u = np.einsum("kij,kj->ki", pt, w)  # Psi' R' v
        u = u + np.einsum("kij,kjl,l->ki", skew(u), drift, x[7:])
        return f0 - np.einsum("kij,j->ki", n_c, x[:3]) - x[3] * u, w, u

    x = np.zeros(10)
    x[3] = float(np.mean(np.linalg.norm(f0, axis=1)))
    best = (np.inf, x)
    for _ in range(iterations + 1):
        e, w, u = model(x)
        s = fixed_point_noise(sigma, arms, x[:3])
        ratio = float(np.sqrt(np.mean(e**2))) / s
        if ratio < best[0]:
            best = (ratio, x)
        elif ratio > 2 * best[0]:
            break  # diverging: a0 is not this model's (a moving pivot); keep the best
        if _ == iterations:
            break
        j_delta = x[3] * pt @ skew(w)  # d(gamma u)/d(delta), (k, 3, 3)
        j_rate = x[3] * skew(u) @ drift  # d(gamma u)/d(Delta)
        jac = np.concatenate([n_c, u[:, :, None], j_delta, j_rate], axis=2).reshape(3 * k, 10)
        rows, rhs = jac / s, e.reshape(-1) / s
        if prior_l is not None:
            rows = np.vstack([rows, np.hstack([np.zeros((3, 4)), prior_l, np.zeros((3, 3))])])
            rhs = np.concatenate([rhs, -prior_l @ x[4:7]])
        step, *_ = np.linalg.lstsq(rows, rhs, rcond=None)
        nxt = x + step
        # delta composes as a rotation (the step is about the current body axes)
        nxt[4:7] = (Rotation.from_rotvec(x[4:7]) * Rotation.from_rotvec(step[4:7])).as_rotvec()
        x = nxt
    ratio, x = best
    e, _, _ = model(x)
    return GravityFit(x[4:7].copy(), x[:3].copy(), float(x[3]), float(np.sqrt(np.mean(e**2))),
                      ratio)


def tensor_attitude_information(mat_ref: NDArray, t_j_ref: NDArray, psi: NDArray,
                                arms: NDArray, sigma: float) -> NDArray[np.float64]:
    """The tensor's information on a rotation delta of C* (body axes at t0), rad^-2.

    ``sum_k J_k' R^-1 J_k`` with J_k the derivative of ``Psi_k' C*' S_k C* Psi_k`` (the
    six upper components) and R the tensor's noise covariance
    (:func:`gradnav.estimation.noise.tensor_noise_covariance`): the smoothed fit's information
    on its attitude with the other unknowns held, shape (3, 3).
    """
    gens = skew(np.eye(3))
    s_ref = mat_ref.T @ t_j_ref @ mat_ref
    pt = np.swapaxes(psi, -1, -2)
    d_att = -(pt[:, None] @ (s_ref[:, None] @ gens - gens @ s_ref[:, None]) @ psi[:, None])
    lw = np.linalg.cholesky(np.linalg.inv(tensor_noise_covariance(arms, sigma)))
    jt = np.einsum("ab,kpb->kap", lw.T, d_att[:, :, TRIU[0], TRIU[1]])
    return np.einsum("kap,kaq->pq", jt, jt)


class SmoothedRest(Method):
    """``smoothed_rest``: the smoothed estimate levelled by newtonmeter 0 at rest.

    See the module docstring. Refuses in motion (the detector's ratio above
    :data:`REST_MAX_RATIO` in some window), naming the window and the residual.
    """

    name = "smoothed_rest"
    title = "smoothed + a0 levelling at rest"
    rank = 40
    requires = ("smoothed",)
    default = False
    window_s: ClassVar[float] = REST_WINDOW_S
    max_ratio: ClassVar[float] = REST_MAX_RATIO

    def estimate(self, context: MethodContext) -> MethodResult:
        """Detect rest over the record, then level C* and the final attitude."""
        cx, problem = context, self.problem
        start = cx.results["smoothed"]
        ep = cx.epochs(np.arange(cx.n))
        theta = start.match.theta
        dw0, c, _ = problem.split(theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        psi = cx.psi(n_c, w_c)
        f_mat = cx.earth(ep.t)
        f0 = cx.f[:, 0]
        arms = effective_arms(problem, c)
        # The readings' noise, estimated as the smoothed fit does (Laplace residual).
        e1 = problem.residuals(ep, theta)[:, 0]
        sigma = white_noise_rms(e1) / np.sqrt(2.0 * np.sum((1.0 / arms) ** 2))
        t_j_ref = np.swapaxes(f_mat, -1, -2) @ self.cfg.t_j @ f_mat
        info = tensor_attitude_information(start.mat_je_ref, t_j_ref, psi, arms, sigma)
        c_t = f_mat @ start.mat_je_ref @ psi  # C(t_k), smoothed
        width = max(int(round(self.window_s / cx.h)), 4)
        if cx.n < width:
            raise EstimationRefused(f"smoothed_rest: the record ({cx.n} samples) is shorter "
                                    f"than one {self.window_s} s window")

        def window(lo: int, ref: int, prior: NDArray) -> GravityFit:
            sl = slice(lo, lo + width)
            rel_psi = psi[ref].T @ psi[sl]
            f_rel = f_mat[ref].T @ f_mat[sl]  # F(t_k, t_ref)
            v = np.einsum("ji,klj,l->ki", c_t[ref], f_rel, _UP)  # C_ref' F_k' zeta
            return gravity_fit(f0[sl], n_c[sl], rel_psi, v, sigma, arms, prior, cx.h, ref - lo)

        worst = (0.0, 0)
        for lo in range(0, cx.n - width + 1, width):
            # No prior: gravity alone (lstsq leaves the unseen azimuth at zero).
            fit = window(lo, lo, np.zeros((3, 3)))
            if fit.ratio > worst[0]:
                worst = (fit.ratio, lo)
        ratio, lo = worst
        if ratio > self.max_ratio:
            fit = window(lo, lo, np.zeros((3, 3)))
            t_lo = float(ep.t[lo])
            raise EstimationRefused(
                f"smoothed_rest: the pivot is not at rest: newtonmeter 0's fixed-point "
                f"gravity fit leaves a residual of {fit.rms:.3g} m/s^2 ({ratio:.3g}x its "
                f"noise level, above {self.max_ratio:g}) over {t_lo:g}-"
                f"{t_lo + self.window_s:g} s: a linear acceleration (or an error of "
                "newtonmeter 0 the error model lacks) corrupts a0; use smoothed")
        first = window(0, 0, info)
        end = cx.n - 1
        # The tensor's information on a rotation of the final attitude, body axes there.
        last = window(end - width + 1, end, psi[end].T @ info @ psi[end])
        c_star = start.mat_je_ref @ Rotation.from_rotvec(first.delta).as_matrix()
        c_end = c_t[end] @ Rotation.from_rotvec(last.delta).as_matrix()
        coef = dict(start.coefficients)
        coef["lever_arm_m"] = first.lever_arm
        return MethodResult(self.name, start.match, coef, c_end, start.t_ref, c_star,
                            start.branch)
