"""Orientation from the tensor's eigenvectors (paper §5): C = V'W, branches, averaging.

(5.1)–(5.2): ``V T_J V' = W T_E W' = diag(l1, l2, l3)`` (l ascending), ``det V = det W
= 1``; the rows of V and W are the ordered eigenvectors in J and E. Then
``T_J = C T_E C'`` gives ``C = V' S W`` with S one of the four sign matrices of
determinant 1: the branches are the 180 degree turns about each principal axis. The
rule that picks S is never silent (:func:`resolve_branch`).

(5.3)–(5.4): ``C(t) = F(t, t*) C* Psi(t, t*)`` with ``dC/dt = C Phi(omega) - Phi(u_J) C``;
so ``F' = -Phi(u_J) F`` (the OCR's ``F' = F Phi(u_J)`` has the wrong sign) and, u_J
being constant, ``F = exp(-Phi(u_J)(t - t*))``, a rotation by ``-u (t - t*)`` about u_J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gradnav.attitude import check_rotation
from gradnav.exceptions import BranchError, IllConditionedError

BRANCH_SIGNS = np.array([np.diag(d) for d in ([1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1])],
                        dtype=float)
"""S for the four branches: identity, then 180 degrees about principal axis 1, 2, 3."""

BRANCH_RULES = ("hint", "up+fixed-point")


def eigenframe(t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ordered eigen-decomposition ``V T V' = diag(l)``, ``det V = +1``.

    Parameters
    ----------
    t : array_like, shape (..., 3, 3)
        Symmetric tensor.

    Returns
    -------
    (ndarray (..., 3), ndarray (..., 3, 3))
        Eigenvalues ascending; V whose rows are the eigenvectors.

    Raises
    ------
    IllConditionedError
        If two eigenvalues coincide to 1e-12 of the tensor's scale (no ordering): an
        estimate the data cannot orient (a refusal, one line).
    """
    t = np.asarray(t, dtype=float)
    lam, vec = np.linalg.eigh(t)
    gap = np.min(np.diff(lam, axis=-1), axis=-1)
    if np.any(gap <= 1e-12 * np.max(np.abs(lam), axis=-1)):
        raise IllConditionedError("the tensor has a repeated eigenvalue: its principal "
                                  "axes are undefined")
    v = np.swapaxes(vec, -1, -2).copy()
    flip = np.linalg.det(v) < 0
    v[flip, 2] *= -1  # the third eigenvector's sign is free: make V proper
    return lam, v


def branches(t_j: ArrayLike, t_e: ArrayLike) -> NDArray[np.float64]:
    """The four candidate C = V' S W for every tensor pair.

    Parameters
    ----------
    t_j : array_like, shape (..., 3, 3)
        Tensor in J (ENU), s^-2.
    t_e : array_like, shape (..., 3, 3)
        Same tensor in E (body), s^-2.

    Returns
    -------
    ndarray, shape (..., 4, 3, 3)
        mat_je candidates in the order of :data:`BRANCH_SIGNS`.
    """
    _, v = eigenframe(t_j)
    _, w = eigenframe(t_e)
    vt = np.swapaxes(v, -1, -2)[..., None, :, :]
    return vt @ BRANCH_SIGNS @ w[..., None, :, :]


def earth_increment(t: ArrayLike, t_star: float, u_j: ArrayLike) -> NDArray[np.float64]:
    """F(t, t*) = exp(-Phi(u_J)(t - t*)), shape (n, 3, 3)."""
    dt = np.atleast_1d(np.asarray(t, dtype=float)) - t_star
    return Rotation.from_rotvec(-np.outer(dt, np.asarray(u_j, float))).as_matrix()


def orthonormalize(m: ArrayLike) -> NDArray[np.float64]:
    """Nearest rotation (polar factor, Frobenius norm) of a 3x3 matrix, shape (3, 3)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=float))
    if np.linalg.det(u @ vt) < 0:
        u[:, -1] *= -1
    return u @ vt


def average_rotations(c: ArrayLike) -> NDArray[np.float64]:
    """Least-squares mean of rotations: the element mean re-orthonormalized (paper §5).

    Parameters
    ----------
    c : array_like, shape (n, 3, 3)
        Rotations close to each other.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    c = np.asarray(c, dtype=float)
    if c.ndim != 3 or c.shape[0] == 0:
        raise ValueError(f"need a non-empty stack (n, 3, 3) of rotations, got {c.shape}")
    return orthonormalize(c.mean(axis=0))


@dataclass(frozen=True)
class BranchDecision:
    """Which branch was chosen, and why.

    Attributes
    ----------
    index : int
        Index into :data:`BRANCH_SIGNS`.
    rule : str
        ``"hint"`` or ``"up+fixed-point"``.
    detail : str
        One line for the report (the evidence).
    up_components : ndarray, shape (4,)
        Mean specific force along ENU up under each branch, m/s^2.
    fixed_point_rms : ndarray, shape (4,)
        RMS residual of the fixed-point model of a_0 per branch, m/s^2 (inf if not
        fitted).
    """

    index: int
    rule: str
    detail: str
    up_components: NDArray[np.float64]
    fixed_point_rms: NDArray[np.float64]


def resolve_branch(
    candidates: ArrayLike,
    propagate: NDArray,
    f0: NDArray,
    n_c: NDArray,
    hint: ArrayLike | None = None,
    min_ratio: float = 10.0,
) -> BranchDecision:
    """Choose among the four C* candidates.

    The rules, in order:

    ``hint``
        a user's approximate mat_je (3, 3) at the reference time: the nearest branch.
    ``up+fixed-point``
        (1) the mean specific force at M0 points up (+zeta), which rejects the two
        branches turning the vertical over; (2) of the two left, which differ by 180
        degrees about the (nearly vertical) principal axis, keep the one for which a_0
        fits the fixed-point model ``f0 - N r = gamma C' zeta`` (unknown lever arm r
        to the swing point and gravity gamma) better: the plumb line is tilted from
        the principal axis by ~T_nu/(T_uu - T_nn) (about 4 arcmin), so the wrong branch
        misplaces it by twice that. Refused if the better residual is above half
        of that separation (gravity times the angle between the two plumb lines: a_0
        then carries a linear acceleration, the pivot moves) or if the two residuals
        differ by less than ``min_ratio``. Rule (1) holds under any linear
        acceleration well below g: the mean up component is +-g plus the pivot's mean
        vertical acceleration.

    Parameters
    ----------
    candidates : array_like, shape (4, 3, 3)
        C* candidates at the reference time.
    propagate : ndarray, shape (n, 2, 3, 3)
        ``(F_i, Psi_i)`` so that ``C(t_i) = F_i C* Psi_i``.
    f0 : ndarray, shape (n, 3)
        Specific force at M0 at the same epochs, body axes, m/s^2.
    n_c : ndarray, shape (n, 3, 3)
        Corrected N at the epochs, s^-2.
    hint : array_like, shape (3, 3), optional
        Approximate mat_je at the reference time.
    min_ratio : float
        Required ratio between the fixed-point residuals of the two upright branches.

    Raises
    ------
    ValueError
        If the data cannot decide (no branch upright, or the fixed-point residuals too
        close) and no hint is given.
    """
    cand = np.asarray(candidates, dtype=float)
    f_mat, psi = propagate[:, 0], propagate[:, 1]
    c_t = f_mat[:, None] @ cand[None] @ psi[:, None]  # (n, 4, 3, 3)
    up = np.einsum("nbj,nj->nb", c_t[:, :, 2, :], f0).mean(axis=0)
    rms = np.full(4, np.inf)
    if hint is not None:
        h = check_rotation(hint, "branch hint")
        err = [Rotation.from_matrix(c @ h.T).magnitude() for c in cand]
        i = int(np.argmin(err))
        return BranchDecision(i, "hint", f"nearest to the hint ({np.degrees(err[i]):.2f} deg)",
                              up, rms)
    upright = np.flatnonzero(up > 0)
    if len(upright) != 2:
        raise BranchError(
            f"cannot resolve the attitude branch: {len(upright)} of 4 branches have the mean "
            "specific force pointing up (expected 2); give a hint"
        )
    for b in upright:
        # f0 = N r + gamma u_b, u_b = C_b(t)' zeta: linear in (r, gamma)
        ub = c_t[:, b, 2, :]
        a = np.concatenate([n_c, ub[:, :, None]], axis=2).reshape(-1, 4)
        sol, *_ = np.linalg.lstsq(a, f0.reshape(-1), rcond=None)
        rms[b] = np.sqrt(np.mean((a @ sol - f0.reshape(-1)) ** 2))
    b0, b1 = sorted(upright, key=lambda b: rms[b])
    # What tells the two apart: their plumb lines C_b' zeta, 2x the principal axes' tilt
    # apart, times gravity (~0.02 m/s^2). A best residual above half of it means a_0 is
    # not a fixed point's: a linear acceleration of the pivot (a carriage, a vehicle).
    split = np.linalg.norm(c_t[:, b0, 2, :] - c_t[:, b1, 2, :], axis=1).mean() * up[b0]
    if rms[b0] > 0.5 * split:
        raise BranchError(
            "cannot resolve the attitude branch: the fixed-point model of a0 does not hold "
            f"(best residual {rms[b0]:.3g} m/s^2, above half the {split:.3g} m/s^2 that "
            "separates the branches): the pivot moves; give a hint"
        )
    ratio = rms[b1] / max(rms[b0], 1e-300)
    if ratio < min_ratio:
        raise BranchError(
            f"cannot resolve the attitude branch: fixed-point residuals {rms[b0]:.3g} and "
            f"{rms[b1]:.3g} m/s^2 differ by only {ratio:.3g}x (< {min_ratio}); give a hint"
        )
    return BranchDecision(int(b0), "up+fixed-point",
                          f"up: {up[b0]:.4g} m/s^2; a0 fixed-point rms {rms[b0]:.3g} vs "
                          f"{rms[b1]:.3g} m/s^2 ({ratio:.3g}x)", up, rms)
