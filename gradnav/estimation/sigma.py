"""One-sigma uncertainties of the estimates (``methods.<name>.sigma`` of the JSON).

Every method reports the 1 sigma of Delta omega0, of the coefficients (in their
physical units, :meth:`gradnav.model.errormodels.ErrorModel.sigma`) and of the attitude at
the last sample: ``vertical_arcsec`` is the RMS of the tilt of the up axis
(``sqrt(var e_E + var e_N)`` of the error rotation vector in ENU, so that the
measured tilt over it has an RMS of 1), ``azimuth_arcmin`` the sigma of the rotation
about up (:mod:`gradnav.attitude` measures the errors the same way).

Least-squares methods (``whole_record``, ``paper``): the covariance of theta is the
sandwich ``(J'J)^-1 J' S J (J'J)^-1`` at the solution, with S the covariance of the
residuals from what makes them: the tensor's white noise (each sample's six
components from twelve readings, :func:`gradnav.estimation.noise.tensor_noise_covariance`,
mapped through the residuals' derivative in T) and the random walk that omega*
integrates (correlated over the whole record; its sum is formed with reverse cumulative
sums, O(n)). The averaged-tensor attitude turns by ``delta T_ij / (lambda_i -
lambda_j)`` about the third eigenaxis (:func:`eigen_rotation`) for each error of the
tensor: the same white noise and walk, the errors of theta carried through (3.5), and,
when the anomaly is not known, a prior U of ``anomaly_sigma`` on the J side.

An error model's budget (its ``tolerance``) is a prior: a combination the motion does
not excite keeps it in theta's covariance (:func:`data_information` has no information
on the Jacobian's null space, :func:`posterior_cov` keeps the prior there), and so
enters the attitude's sigma. Where the budget alone turns the attitude beyond first
order (:data:`LINEAR_LIMIT`; hull_waves: a calibration budget of ~1e-6 against a tensor
whose horizontal eigenvalues differ by 2.6e-9 s^-2) the fit, linearized at c = 0, is
not in its linear range and no first-order sigma describes its error: the method
refuses (:class:`UnexcitedError`), naming the combinations (:func:`poorly_observed`)
and the factor on the budget that would do (:func:`attitude_budget`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.attitude import ARCMIN, ARCSEC
from gradnav.exceptions import IllConditionedError
from gradnav.model.tensor import TRIU, cofactors


def triu_map(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """Coefficients of ``a' X b`` on the six TRIU components of a symmetric X.

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)
        Vectors.

    Returns
    -------
    ndarray, shape (..., 6)
    """
    outer = a[..., :, None] * b[..., None, :]
    sym = outer + np.swapaxes(outer, -1, -2)
    sym[..., np.arange(3), np.arange(3)] /= 2
    return sym[..., TRIU[0], TRIU[1]]


def eigen_rotation(rot: NDArray, lam: NDArray) -> NDArray[np.float64]:
    """First-order rotation of the eigenframe per unit tensor error, (..., 3, 6).

    With ``rot`` (..., 3, 3) taking the tensor's frame to its eigenframe (rows the
    eigenvectors, eigenvalues ``lam`` (3,) ascending), a symmetric error X turns the
    eigenframe by the rotation vector (in the eigen axes) whose component l is
    ``(R X R')_ij / (lambda_j - lambda_i)`` for the pair (i, j) beside l.
    """
    out = np.zeros(rot.shape[:-2] + (3, 6))
    for l_ax, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        out[..., l_ax, :] = (triu_map(rot[..., i, :], rot[..., j, :])
                             / (lam[j] - lam[i]))
    return out


def walk_sum_cov(a: NDArray, q_step: NDArray) -> NDArray[np.float64]:
    """Covariance of ``sum_k a_k W_k`` for a random walk W (W_0 = 0, step cov Q).

    Parameters
    ----------
    a : ndarray, shape (n, p, 3)
        Sensitivities to W at each sample.
    q_step : ndarray, shape (3, 3)
        Covariance of one step of W, s^-2.

    Returns
    -------
    ndarray, shape (p, p)
        ``sum_m S_m Q S_m'`` with ``S_m = sum_(k >= m) a_k`` (step m enters every later W).
    """
    s = np.cumsum(a[::-1], axis=0)[::-1][1:]
    return np.einsum("mpi,ij,mqj->pq", s, q_step, s)


def residual_tensor_map(t_c: NDArray, norm: float) -> NDArray[np.float64]:
    """d(e1, e2, e3)/dT on the six TRIU components, (k, 3, 6) (:mod:`.matching`)."""
    eye = np.broadcast_to(np.eye(3), t_c.shape)
    tr = np.trace(t_c, axis1=-2, axis2=-1)[:, None, None]
    # e1 = tr T; dI2 = tr T tr dT - tr(T dT); dI3 = -tr(A dT) (A the cofactors)
    g = np.stack([eye, (tr * eye - t_c) / norm,
                  -np.swapaxes(cofactors(t_c), -1, -2) / norm**2], axis=1)
    # a symmetric dT's TRIU component (a, b), a < b, enters as g_ab + g_ba
    sym = g + np.swapaxes(g, -1, -2)
    sym[..., np.arange(3), np.arange(3)] /= 2
    return sym[..., TRIU[0], TRIU[1]]


def attitude_sigma(cov_j: NDArray) -> dict[str, float]:
    """``vertical_arcsec`` and ``azimuth_arcmin`` from the error rotation's cov in ENU.

    Also ``attitude_cov_enu``, the covariance (3, 3) itself, rad^2: what
    :func:`attitude_nees` weighs the error with.
    """
    return {"vertical_arcsec": float(np.sqrt(max(cov_j[0, 0] + cov_j[1, 1], 0.0)) / ARCSEC),
            "azimuth_arcmin": float(np.sqrt(max(cov_j[2, 2], 0.0)) / ARCMIN),
            "attitude_cov_enu": np.array(cov_j, dtype=float)}


def attitude_error_enu(mat_est: NDArray, mat_true: NDArray) -> NDArray[np.float64]:
    """The error rotation ``C_est C_true'`` as a rotation vector in ENU (3,), rad.

    Its east and north components are the tilt (:func:`gradnav.attitude.vertical_error_arcsec`
    is their length, to second order), its up component minus the azimuth error.
    """
    d = np.asarray(mat_est, dtype=float) @ np.asarray(mat_true, dtype=float).T
    return Rotation.from_matrix(d).as_rotvec()


def attitude_nees(error_enu: NDArray, cov_enu: NDArray) -> dict[str, float]:
    """Normalized estimation error squared of an attitude error against its covariance.

    ``nees = e' P^-1 e`` (chi-square with 3 degrees of freedom where the covariance is
    honest), ``nees_vertical`` of the tilt alone (east, north: 2 degrees) and
    ``nees_azimuth`` of the rotation about up (1 degree). Infinite where the
    covariance is singular on the error (an attitude nothing vouches for is not
    covered by a zero sigma); NaN where it is not finite (nothing was vouched).
    """
    e = np.asarray(error_enu, dtype=float)
    p = np.asarray(cov_enu, dtype=float)
    out = {}
    for key, idx in (("nees", [0, 1, 2]), ("nees_vertical", [0, 1]), ("nees_azimuth", [2])):
        sub, ee = p[np.ix_(idx, idx)], e[idx]
        if not np.all(np.isfinite(sub)):
            out[key] = float("nan")
            continue
        ev, vec = np.linalg.eigh(0.5 * (sub + sub.T))
        proj = vec.T @ ee
        pos = ev > 1e-300
        val = float(np.sum(proj[pos] ** 2 / ev[pos]))
        if np.any(np.abs(proj[~pos]) > 0):
            val = float("inf")
        out[key] = val
    return out


def anomaly_triu_cov(sigma: float) -> NDArray[np.float64]:
    """Covariance (6, 6) of the TRIU components of an isotropic trace-0 U.

    Off-diagonal entries of variance sigma^2; the diagonal then has variance
    ``4/3 sigma^2`` and covariances ``-2/3 sigma^2`` (trace 0).
    """
    cov = np.zeros((6, 6))
    diag = [0, 3, 5]
    for a in range(6):
        cov[a, a] = sigma**2
    for a in diag:
        for b in diag:
            cov[a, b] = (4.0 if a == b else -2.0) / 3.0 * sigma**2
    return cov


def data_information(jac: NDArray, g: NDArray, sigma6: NDArray,
                     q_step: NDArray) -> NDArray[np.float64]:
    """Information (p, p) about theta in the residuals, theta^-2 (:func:`theta_cov`).

    ``H S_J^+ H`` with ``H = J'J`` and ``S_J = J' S J`` (the sandwich's inverse), S the
    residuals' covariance from the tensor's white noise and the rate walk.
    """
    sc = np.sqrt(np.einsum("kep,kep->p", jac, jac))
    sc[sc == 0] = 1.0
    js = jac / sc
    h = np.einsum("kei,kej->ij", js, js)
    jg = np.einsum("kep,kes->kps", js, g)
    white = np.einsum("kps,st,kqt->pq", jg, sigma6, jg)
    walk = walk_sum_cov(np.einsum("kep,kei->kpi", js, jac[..., :3]), q_step)
    mid = 0.5 * (white + walk + (white + walk).T)
    # On the range of H only: a combination the residuals do not depend on (H's null
    # space, e.g. a bias the motion does not excite) has no information at all, where a
    # pseudo-inverse of the middle would leave it rounding noise of either sign, ~1e-8
    # of the largest eigenvalue: enough to hide its error budget (posterior_cov).
    hv, u = np.linalg.eigh(0.5 * (h + h.T))
    r = u[:, hv > 1e-12 * hv[-1]]
    hr = r.T @ h @ r
    mv, mu = np.linalg.eigh(r.T @ mid @ r)
    keep = mv > 1e-13 * mv[-1]
    half = hr @ mu[:, keep] / np.sqrt(mv[keep])
    info = r @ (half @ half.T) @ r.T
    return info * np.outer(sc, sc)


def theta_cov(jac: NDArray, g: NDArray, sigma6: NDArray, q_step: NDArray,
              prior_precision: NDArray | None = None) -> NDArray[np.float64]:
    """Covariance of a least-squares theta from its Jacobian and the residuals' sources.

    Parameters
    ----------
    jac : ndarray, shape (k, e, p)
        d residuals / d theta at the solution (rows in time order, evenly spaced).
    g : ndarray, shape (k, e, 6)
        d residuals / d T (TRIU): the tensor's white noise (``sigma6``) enters this way.
    sigma6 : ndarray, shape (6, 6)
        Covariance of one row's tensor noise.
    q_step : ndarray, shape (3, 3)
        Covariance of the rate walk's step between rows; W enters like Delta omega0
        (the first three columns of ``jac``).
    prior_precision : ndarray, shape (p,) or (p, p), optional
        A Gaussian prior's diagonal precision (0: none), or its information matrix,
        theta^-2.

    Returns
    -------
    ndarray, shape (p, p)
        ``(I_data + P)^-1`` (:func:`data_information`): the sandwich covariance,
        combined with the prior where the data leave a combination undetermined.
    """
    info = data_information(jac, g, sigma6, q_step)
    pp = np.zeros(len(info)) if prior_precision is None else np.asarray(prior_precision,
                                                                        dtype=float)
    return posterior_cov(info, pp)


def posterior_cov(info: NDArray, prior_precision: NDArray) -> NDArray[np.float64]:
    """``(I_data + P)^-1``, positive semi-definite, (p, p).

    An unknown with a prior is scaled by its prior sigma, one without by its own data
    information: a combination the data do not see then keeps its prior variance. (A
    scaling by the diagonal alone leaves such a combination ~1e-20 of the largest
    eigenvalue wherever its coefficients are each well seen: a pseudo-inverse then
    drops it, and its prior, which is what the attitude's sigma needs, is lost.)

    Parameters
    ----------
    info : ndarray, shape (p, p)
        The data's information, theta^-2.
    prior_precision : ndarray, shape (p,) or (p, p)
        P's diagonal (0: none), or P itself, theta^-2.
    """
    pm = np.asarray(prior_precision, dtype=float)
    pm = np.diag(pm) if pm.ndim == 1 else 0.5 * (pm + pm.T)
    pp = np.diag(pm)
    data = 0.5 * (info + info.T)
    d = np.where(pp > 0, np.sqrt(np.abs(pp)), np.sqrt(np.abs(np.diag(data))))
    d[d == 0] = 1.0
    ev, vec = np.linalg.eigh(data / np.outer(d, d))
    ev = np.maximum(ev, 0.0)  # the data's information is never negative (rounding's is)
    # The prior is the identity (or 0) here; next to a data eigenvalue of 1e20 a sum
    # would lose it, so the posterior is the data's inverse on the well-seen directions
    # (the prior changes them by ~1/e) and the exact inverse on the rest.
    seen = ev > 1e8
    inv = np.zeros_like(ev)
    inv[seen] = 1.0 / ev[seen]
    cov = (vec[:, seen] * inv[seen]) @ vec[:, seen].T
    rest = vec[:, ~seen]
    small = np.diag(ev[~seen]) + rest.T @ (pm / np.outer(d, d)) @ rest
    sv, su = np.linalg.eigh(0.5 * (small + small.T))
    keep = sv > 1e-12  # the data's rank deficiency without a prior (pinv's)
    ru = rest @ su[:, keep]
    cov = cov + (ru / sv[keep]) @ ru.T
    return cov / np.outer(d, d)


LINEAR_LIMIT = 0.01
"""Largest attitude effect (rad) of an unexcited combination at its tolerance that a
first-order sigma describes: beyond it the estimate is refused (:class:`UnexcitedError`)."""


class UnexcitedError(IllConditionedError):
    """An unexcited coefficient combination turns the attitude beyond first order.

    Its error budget alone does (:data:`LINEAR_LIMIT`): the motion does not excite it.

    Attributes
    ----------
    combinations : list of dict
        :func:`poorly_observed`'s entries, the attitude effects among them.
    budget_scale_needed : float or None
        The factor on the error budget the calibration must reach for 1 arcsec / 1
        arcmin (:func:`attitude_budget`), where the refusing method could compute it.
    """

    def __init__(self, message: str, combinations: list[dict],
                 budget_scale_needed: float | None = None) -> None:
        super().__init__(message)
        self.combinations = combinations
        self.budget_scale_needed = budget_scale_needed


def poorly_observed(info: NDArray, labels: list[str], tolerance: NDArray,
                    ratio: float = 0.5, top: int = 3,
                    sensitivity: NDArray | None = None) -> list[dict]:
    """Combinations of the coefficients that the data determine worse than their budget.

    The data's information ``info`` (p, p) in units of the tolerances (the error
    budget's 1 sigma); an eigenvector whose data-only sigma exceeds ``ratio`` of its
    tolerance is named by its largest components.

    Parameters
    ----------
    info : ndarray, shape (p, p)
        :func:`data_information` of the coefficients (theta^-2).
    labels : list of str
        Their names.
    tolerance : ndarray, shape (p,)
        Budget 1 sigma; infinite entries are left out (no budget).
    ratio : float
        Data sigma over tolerance above which a combination is "poorly observed".
    top : int
        Components named per combination.
    sensitivity : ndarray, shape (3, p), optional
        The attitude's error rotation (ENU, rad) per unit theta: each combination then
        also gets its effect on the attitude at its posterior sigma (the budget where
        the data see nothing), ``vertical_arcsec`` and ``azimuth_arcmin``.

    Returns
    -------
    list of dict
        ``combination`` (text, e.g. ``"0.71 beta1z - 0.71 G1zz"``), ``data_sigma`` and
        ``tolerance`` (in tolerance units: 1 = the budget), worst first.
    """
    tol = np.asarray(tolerance, dtype=float)
    idx = np.flatnonzero(np.isfinite(tol))
    t = tol[idx]
    ev, vec = np.linalg.eigh(info[np.ix_(idx, idx)] * np.outer(t, t))
    out = []
    for k in np.argsort(ev):
        sd = 1.0 / np.sqrt(ev[k]) if ev[k] > 0 else np.inf
        if sd <= ratio:
            break
        v = vec[:, k]
        big = np.argsort(-np.abs(v))[:top]
        text = " ".join(f"{v[j]:+.2f} {labels[idx[j]]}" for j in big)
        entry = {"combination": text, "data_sigma": float(sd), "tolerance": 1.0}
        if sensitivity is not None:
            post = 1.0 / np.sqrt(1.0 + 1.0 / sd**2)  # tolerance units
            e = np.asarray(sensitivity)[:, idx] @ (t * v) * post
            vert, az = float(np.hypot(e[0], e[1])), float(abs(e[2]))
            entry.update(vertical_arcsec=vert / ARCSEC, azimuth_arcmin=az / ARCMIN)
        out.append(entry)
    return out


def attitude_budget(prior_precision: NDArray, sensitivity: NDArray,
                    target: tuple[float, float] = (1.0, 1.0)) -> dict:
    """What the error budget alone (the prior, no data) does to the attitude.

    The fits start at c = 0 and are linearized there: they are in their linear range
    only where every error the budget allows turns the attitude by little. Where the
    data see every combination that would not matter, but a combination the motion
    does not excite stays wherever the start and the budget put it.

    Parameters
    ----------
    prior_precision : ndarray, shape (p,)
        The error budget's precision (0: none), theta^-2.
    sensitivity : ndarray, shape (3, p)
        The attitude's error rotation (ENU, rad) per unit theta.
    target : (float, float)
        Vertical (arcsec) and azimuth (arcmin) sigma to reach.

    Returns
    -------
    dict
        ``vertical_arcsec``, ``azimuth_arcmin``: the attitude's sigma from the budget
        alone; ``budget_scale_needed``: the factor k <= 1 on the budget's sigma with
        which that is within ``target`` (it scales with k).
    """
    pp = np.asarray(prior_precision, dtype=float)
    sens = np.asarray(sensitivity, dtype=float)
    var = np.divide(1.0, pp, out=np.zeros_like(pp), where=pp > 0)
    c = (sens * var) @ sens.T
    v = float(np.sqrt(max(c[0, 0] + c[1, 1], 0.0))) / ARCSEC
    az = float(np.sqrt(max(c[2, 2], 0.0))) / ARCMIN
    need = min(1.0, target[0] / v if v > 0 else 1.0, target[1] / az if az > 0 else 1.0)
    return {"vertical_arcsec": v, "azimuth_arcmin": az, "budget_scale_needed": need}


def unexcited_budget(weak: list[dict], target: tuple[float, float] = (1.0, 1.0)) -> dict:
    """What the combinations the motion does not excite leave to the attitude.

    :func:`attitude_budget`'s result from :func:`poorly_observed`'s entries alone: their
    effects (each at its posterior sigma) added in quadrature. For a prior that is a
    measurement (:attr:`gradnav.model.errormodels.ErrorModel.measured_prior`): the fits
    start at its mean, so what the motion excites starts within its sigma of the truth
    and the iterations find it; what it does not excite stays at the start. In the
    unexcited directions the posterior is the prior, so ``budget_scale_needed`` scales
    with it.
    """
    named = [w for w in weak if "vertical_arcsec" in w]
    v = float(np.sqrt(sum(w["vertical_arcsec"] ** 2 for w in named)))
    az = float(np.sqrt(sum(w["azimuth_arcmin"] ** 2 for w in named)))
    need = min(1.0, target[0] / v if v > 0 else 1.0, target[1] / az if az > 0 else 1.0)
    return {"vertical_arcsec": v, "azimuth_arcmin": az, "budget_scale_needed": need}


def refuse_unexcited(weak: list[dict], budget: dict, what: str) -> None:
    """Refuse (:class:`UnexcitedError`) where the budget alone leaves no first-order attitude.

    Where the motion leaves a combination poorly observed (``weak``) and the error
    budget alone turns the attitude by more than :data:`LINEAR_LIMIT`
    (:func:`attitude_budget`): the fit's linearization at c = 0 does not hold there,
    and its sigma would not describe its error (on hull_waves: tens of degrees against
    a first-order sigma of ~0.3 deg). The message names the unexcited combination that turns the
    attitude most (:func:`poorly_observed` with a sensitivity), its effect, and the
    factor on the budget the calibration must reach for 1 arcsec / 1 arcmin.
    """
    def turn(e: dict) -> float:
        return max(e["vertical_arcsec"] * ARCSEC, e["azimuth_arcmin"] * ARCMIN)

    if not weak or turn(budget) <= LINEAR_LIMIT:
        return
    named = [w for w in weak if "vertical_arcsec" in w]
    worst = max(named, key=turn) if named else None
    which = (f"{len(weak)} coefficient combination(s), worst [{worst['combination']}] "
             f"({worst['vertical_arcsec']:.3g}\" vertical / {worst['azimuth_arcmin']:.3g}' "
             "azimuth at its budget)" if worst else "some coefficient combinations")
    raise UnexcitedError(
        f"{what}: the attitude is ill-conditioned: the motion does not excite {which}; "
        "the error budget alone turns the attitude by "
        f"{budget['vertical_arcsec']:.3g}\" / {budget['azimuth_arcmin']:.3g}', "
        "beyond first order: the calibration must be known to "
        f"{budget['budget_scale_needed']:.2g} of its budget for 1\" / 1' "
        "(nav.toml [estimate] budget_scale, once it is)", weak,
        budget["budget_scale_needed"])


def averaged_eigen_sensitivity(rot: NDArray, lam: NDArray, to_body: NDArray,
                               dt6: NDArray) -> NDArray[np.float64]:
    """The averaged attitude's error rotation per unit theta, (3, p).

    :func:`averaged_eigen_cov`'s parameters; rad per theta unit, in the averaged axes.
    """
    return (to_body @ eigen_rotation(rot, lam) / len(rot) @ dt6).sum(axis=0)


def averaged_eigen_cov(rot: NDArray, lam: NDArray, to_body: NDArray, dt6: NDArray,
                       cov_th: NDArray, sigma6: NDArray, q_step: NDArray,
                       walk_offset: NDArray | None = None) -> NDArray[np.float64]:
    """Covariance (3, 3) of an attitude averaged from eigenframes of tensors.

    The estimate is ``mean_k to_body_k omega_k``, omega_k the eigenframe rotation of
    tensor k (:func:`eigen_rotation`), each tensor in its own sample's body axes with
    white noise ``sigma6``, the error ``dt6_k theta`` of the unknowns (cov ``cov_th``)
    and the walk W (entering like Delta omega0, the first three columns of dt6).

    Parameters
    ----------
    rot : ndarray, shape (k, 3, 3)
        Tensor k's axes to its eigen axes.
    lam : ndarray, shape (3,)
        Eigenvalues, ascending, s^-2.
    to_body : ndarray, shape (k, 3, 3)
        Eigen axes of k to the axes of the averaged attitude.
    dt6 : ndarray, shape (k, 6, p)
        dT / dtheta (TRIU).
    cov_th, sigma6, q_step : ndarray
        (p, p), (6, 6), (3, 3): the unknowns', a tensor's noise and the walk's step
        between tensors.
    walk_offset : ndarray, shape (3, 3), optional
        Covariance of W at the first tensor (the walk since t0), s^-2.
    """
    a = to_body @ eigen_rotation(rot, lam) / len(rot)
    white = np.einsum("kis,st,kjt->ij", a, sigma6, a)
    ad = a @ dt6  # (k, 3, p)
    m = ad.sum(axis=0)  # averaged_eigen_sensitivity
    cov = white + m @ cov_th @ m.T + walk_sum_cov(ad[..., :3], q_step)
    if walk_offset is not None:
        s = ad[..., :3].sum(axis=0)
        cov = cov + s @ walk_offset @ s.T
    return cov


def anomaly_rotation_cov(t_j: NDArray, anomaly_sigma: float) -> NDArray[np.float64]:
    """Covariance (3, 3), J axes, of the rotation of T_J's eigenframe by a hidden U."""
    lam, v = np.linalg.eigh(t_j)
    e = v @ eigen_rotation(v.T, lam)  # rotation in J axes per unit U (TRIU)
    return e @ anomaly_triu_cov(anomaly_sigma) @ e.T
