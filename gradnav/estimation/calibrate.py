"""Calibrating the newtonmeters: the error model's coefficients, with their covariance.

A floating hull cannot separate the bias differences from the differential scale factors
and misalignments acting on g (models/hull_waves.xml: the navigator refuses, naming the
calibration it needs). A calibration separates them by turning the instrument through
orientations, as IEEE Std 1293's multi-position tests do: on a table (a laboratory's
rate table or tumble fixture, models/calibration_tumble.xml) the instrument is held at
rest, on the Earth, in positions k = 1..K whose attitudes C_k the table's encoders give
to ~10" (:data:`REFERENCE_SIGMA`, their prior), and between them turned. At rest
nothing is integrated: omega is the Earth's rate ``C_k' u_J`` and omega_dot zero, so
each position's mean of N* is, exactly ((3.1) and the error model),

    mean N*_k = Phi(C_k' u_J)^2 - C_k' (T_J + U) C_k + sum_j Q_j(mean f_k) c_j,

with ``C_k = C_ref,k exp(Phi(delta_k))``. The unknowns are the coefficients c, the
site's anomaly U (five coordinates, :func:`gradnav.estimation.smoother.anomaly_basis`:
a laboratory's gradient anomaly is tens of E, and the navigator's normal field, (7.1),
is ~0.1 E off the exact one: both would alias into the biases, which need 1e-13 s^-2)
and each position's attitude correction delta_k. The model is linear in c and U and
nearly so in delta (three Gauss–Newton steps); each position weighs its mean by the
readings' noise covariance over its samples (newtonmeter 0 enters every column of N).
The error model's budget is the prior on c (it matters only for what the positions
leave unexcited: H, the coefficients acting on the small differences D), the ``[field]
anomaly_sigma`` on U.

Only differences of readings enter N: a bias common to the four newtonmeters, and each
newtonmeter's own scale factor acting on g, are not in the model (as in flight).

:func:`calibrate` fits a record; its :class:`gradnav.model.calibfile.CalibrationFile` is
what ``gradnav calibrate`` writes and ``nav.toml``'s ``[estimate] calibration`` reads
(:meth:`gradnav.estimation.navconfig.NavConfig.build_error_model`: the readings
corrected by the mean, the covariance the prior,
:class:`gradnav.model.errormodels.Calibrated`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gradnav.earth import ELLIPSOID_ACCURACY
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.smoother import anomaly_basis
from gradnav.exceptions import EstimationRefused
from gradnav.model.calibfile import CalibrationFile
from gradnav.model.errormodels import error_model
from gradnav.model.tensor import differences, skew

#: A position: the reference turns by less than this, rad/s, relative to the Earth.
REST_RATE = 1e-6
#: Samples left out at each end of a position (the table settling), s.
REST_MARGIN_S = 0.5
#: Shortest position used, s (its mean must average the noise down).
MIN_REST_S = 2.0
#: Refuse a fit whose positions' whitened residuals are this many times their noise.
MAX_CHI2 = 3.0
#: The reference attitude's 1 sigma per axis, rad (10", a rate table's encoders). The
#: tensor fixes each position's tilt far better, but its turn about the vertical only
#: through the horizontal eigenvalues' gap (2.3 E of 3000: ~3 degrees where nothing
#: else holds it), where a fit from the reference would leave first order.
REFERENCE_SIGMA = 10.0 * np.pi / 180 / 3600


@dataclass
class CalibrationResult:
    """:func:`calibrate`'s fit.

    Attributes
    ----------
    file : CalibrationFile
        The coefficients and their covariance (marginal over U and the attitudes).
    anomaly : ndarray, shape (3, 3)
        The site's anomaly U as fitted (ENU, s^-2).
    positions : ndarray of int, shape (K, 2)
        Each position's first and last sample used.
    chi2 : float
        The whitened residuals' sum of squares over their degrees of freedom (~1).
    """

    file: CalibrationFile
    anomaly: NDArray[np.float64]
    positions: NDArray[np.int_]
    chi2: float


def rest_positions(t: NDArray, mat_je: NDArray, present: NDArray | None = None,
                   h: float | None = None) -> NDArray[np.int_]:
    """The positions a reference attitude holds: ``(K, 2)`` first and last sample.

    A sample is at rest where the reference turns by less than :data:`REST_RATE`
    relative to the Earth (J); :data:`REST_MARGIN_S` is left out at each end, and a
    position shorter than :data:`MIN_REST_S` (or with a missing sample) is dropped.
    """
    mat = np.asarray(mat_je, dtype=float)
    h = float(t[1] - t[0]) if h is None else h
    turn = Rotation.from_matrix(np.swapaxes(mat[:-1], 1, 2) @ mat[1:]).magnitude() / h
    rest = np.concatenate([turn < REST_RATE, [False]]) & np.concatenate([[False],
                                                                        turn < REST_RATE])
    if present is not None:
        rest &= np.asarray(present, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], rest.view(np.int8), [0]])))
    margin = int(round(REST_MARGIN_S / h))
    out = [(a + margin, b - 1 - margin) for a, b in zip(edges[::2], edges[1::2], strict=True)
           if (b - a - 2 * margin) * h >= MIN_REST_S]
    return np.array(out, dtype=int).reshape(-1, 2)


def calibrate(cfg: NavConfig, t: ArrayLike, f: ArrayLike, reference: ArrayLike,
              present: ArrayLike | None = None, iterations: int = 3,
              reference_sigma: float | None = None) -> CalibrationResult:
    """Fit the error model's coefficients to a multi-position record (module docstring).

    Parameters
    ----------
    cfg : NavConfig
        What the navigator is told (the site, the told arms, the error model, its
        budget as the prior, ``anomaly_sigma`` as the anomaly's).
    t : array_like, shape (n,)
        Sample times, s.
    f : array_like, shape (n, 4, 3)
        Raw readings, m/s^2 (NaN where missing).
    reference : array_like, shape (n, 3, 3)
        The table's attitude C (body to ENU) at every sample, to about a degree.
    present : array_like of bool, shape (n,), optional
        Samples measured.
    iterations : int
        Gauss–Newton steps (the attitudes' corrections are the only nonlinear part).
    reference_sigma : float, optional
        1 sigma of the reference's attitude per axis, rad (default
        :data:`REFERENCE_SIGMA`).

    Raises
    ------
    EstimationRefused
        With too few positions to determine the coefficients, or a fit whose residuals
        are far above the noise (the instrument moved, or drifts, within a position).
    """
    reference_sigma = REFERENCE_SIGMA if reference_sigma is None else float(reference_sigma)
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)
    ref = np.asarray(reference, dtype=float)
    ok = np.all(np.isfinite(f), axis=(1, 2)) if present is None else np.asarray(present)
    pos = rest_positions(t, ref, ok, cfg.sample_step_s)
    model = error_model(cfg.error_model, cfg.arms_m, cfg.budget_scale)
    m, k_pos = model.n_params, len(pos)
    n_unk = m + 5 + 3 * k_pos
    if 9 * k_pos < m + 5 + 3 * k_pos:
        raise EstimationRefused(f"calibration: {k_pos} positions at rest in the record; "
                                f"{int(np.ceil((m + 5) / 6))} at least are needed for "
                                f"{m} coefficients")
    means = np.array([f[a:b + 1].mean(axis=0) for a, b in pos])  # (K, 4, 3)
    counts = pos[:, 1] - pos[:, 0] + 1
    # the readings' noise from each position's sample-to-sample differences
    dif = np.concatenate([np.diff(f[a:b + 1], axis=0).reshape(-1, 12) for a, b in pos])
    sigma = float(np.sqrt(np.mean(dif**2) / 2.0))
    arms = np.asarray(cfg.arms_m, dtype=float)
    n_star = differences(means) / arms  # (K, 3, 3)
    q = model.q_from_readings(means)  # (K, m, 3, 3)
    # cov of one sample's N (row a, column i), flattened a-major: sigma^2 (d_ij + 1)
    # / (rho_i rho_j) on equal rows (newtonmeter 0 in every column)
    cov_n = np.kron(np.eye(3), sigma**2 * (np.eye(3) + 1.0) / np.outer(arms, arms))
    white = np.linalg.cholesky(np.linalg.inv(cov_n))  # rows white' r
    t_j = cfg.t_j
    basis = anomaly_basis(t_j)
    u_j = cfg.earth_rate
    gens = skew(np.eye(3))
    tol = np.asarray(model.tolerance, dtype=float)
    # the site's anomaly: under its prior; held where nav.toml gives it (a surveyed
    # site: the tensor's own accuracy, ELLIPSOID_ACCURACY); else free
    if cfg.anomaly_sigma > 0:
        usd = np.full(5, np.sqrt(2.0) * cfg.anomaly_sigma)
    else:
        usd = np.full(5, ELLIPSOID_ACCURACY if cfg.U is not None else np.inf)
    prior = np.concatenate([1.0 / tol**2, 1.0 / usd**2,
                            np.full(3 * k_pos, 1.0 / reference_sigma**2)])
    c_ref = ref[pos[:, 0]]  # C_k at each position (held)
    x = np.zeros(n_unk)
    chi2 = np.inf
    for it in range(iterations + 1):  # the last pass only evaluates
        c_k = c_ref @ Rotation.from_rotvec(x[m + 5:].reshape(k_pos, 3)).as_matrix()
        t_e = np.swapaxes(c_k, 1, 2) @ (t_j + np.einsum("j,jab->ab", x[m:m + 5], basis)) @ c_k
        w = np.einsum("kji,j->ki", c_k, u_j)  # C_k' u_J
        model_n = skew(w) @ skew(w) - t_e + np.einsum("kjab,j->kab", q, x[:m])
        r = (n_star - model_n).reshape(k_pos, 9)
        jac = np.zeros((k_pos, 9, n_unk))
        jac[:, :, :m] = q.reshape(k_pos, m, 9).transpose(0, 2, 1)
        jac[:, :, m:m + 5] = -(np.swapaxes(c_k, 1, 2)[:, None] @ basis[None] @ c_k[:, None]
                               ).reshape(k_pos, 5, 9).transpose(0, 2, 1)
        # T_E(delta) = exp(-Phi d) T exp(Phi d): d(-T_E)/d delta_l = Phi(e_l) T - T Phi(e_l)
        d_att = gens[None] @ t_e[:, None] - t_e[:, None] @ gens[None]  # (K, 3, 3, 3)
        for k in range(k_pos):
            jac[k, :, m + 5 + 3 * k:m + 8 + 3 * k] = d_att[k].reshape(3, 9).T
        wk = np.sqrt(counts)[:, None, None] * white.T[None]  # whitening of each mean
        jw = (wk @ jac).reshape(-1, n_unk)
        rw = np.einsum("kab,kb->ka", wk, r).ravel()
        chi2 = float(rw @ rw) / max(len(rw) - n_unk, 1)
        # The whitened rows and the prior's, by QR (normal equations would square a
        # condition of ~1e7: a uniform scale of the three arms is seen only as the
        # site's anomaly U ~ T_J is, their priors apart), in units of each column's norm.
        sp = np.sqrt(prior)
        a = np.vstack([jw, np.diag(sp)])
        b = np.concatenate([rw, -sp * x])
        d = np.linalg.norm(a, axis=0)
        qm, rm = np.linalg.qr(a / d)
        rinv = np.linalg.inv(rm)
        if it < iterations:
            x = x + (rinv @ (qm.T @ b)) / d
    cov = (rinv @ rinv.T) / np.outer(d, d)
    if chi2 > MAX_CHI2:
        raise EstimationRefused(
            f"calibration: the positions' means sit {np.sqrt(chi2):.3g} times their noise "
            "from the model: the instrument moved or drifted within a position, or the "
            "reference attitude is not the table's")
    u = np.einsum("j,jab->ab", x[m:m + 5], basis)
    info = {"samples": int(len(t)), "positions": k_pos, "samples_at_rest": int(counts.sum()),
            "duration_s": float(t[-1] - t[0]), "reading_noise": sigma, "chi2": chi2,
            "anomaly_enu": u.tolist(), "site_latitude_deg": cfg.latitude_deg,
            "field_model": cfg.field_model}
    file = CalibrationFile(cfg.error_model, arms.copy(), model.labels, x[:m].copy(),
                           0.5 * (cov[:m, :m] + cov[:m, :m].T), info)
    return CalibrationResult(file, u, pos, chi2)
