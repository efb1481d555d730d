"""Attitude angles from mat_je and the errors between two attitudes."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

ARCSEC = np.pi / 180 / 3600
ARCMIN = np.pi / 180 / 60


def check_rotation(m: ArrayLike, what: str = "mat_je") -> NDArray[np.float64]:
    """Return ``m`` (..., 3, 3) after checking it is a rotation to 1e-6."""
    m = np.asarray(m, dtype=float)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"{what} must have shape (..., 3, 3), got {m.shape}")
    eye = np.einsum("...ji,...jk->...ik", m, m)
    if not np.all(np.isfinite(m)) or np.abs(eye - np.eye(3)).max() > 1e-6:
        raise ValueError(f"{what} is not orthonormal")
    if np.any(np.linalg.det(m) < 0):
        raise ValueError(f"{what} has determinant -1 (a reflection)")
    return m


def euler_from_mat_je(mat_je: ArrayLike) -> NDArray[np.float64]:
    """Azimuth, pitch and roll of the body, degrees.

    Parameters
    ----------
    mat_je : array_like, shape (..., 3, 3)
        Body to ENU rotation C.

    Returns
    -------
    ndarray, shape (..., 3)
        ``azimuth`` heading of body x from north toward east in [0, 360);
        ``pitch`` elevation of body x above the horizon, [-90, 90];
        ``roll`` right-handed rotation about body x, (-180, 180]. With
        ``C = Rz(a) Ry(b) Rx(c)`` (scipy's intrinsic ``"ZYX"`` in ENU) these are
        ``90 - a``, ``-b`` and ``c``.
    """
    c = check_rotation(mat_je)
    az = np.degrees(np.arctan2(c[..., 0, 0], c[..., 1, 0])) % 360.0
    pitch = np.degrees(np.arcsin(np.clip(c[..., 2, 0], -1.0, 1.0)))
    roll = np.degrees(np.arctan2(c[..., 2, 1], c[..., 2, 2]))
    return np.stack([az, pitch, roll], axis=-1)


def vertical_error_arcsec(mat_est: ArrayLike, mat_true: ArrayLike) -> NDArray[np.float64]:
    """Angle between the estimated and true vertical seen from the body, arcsec.

    It is the tilt part of the error rotation ``dC = C_est C_true'``:
    the angle between ``dC e_up`` and ``e_up``. Shape (...).
    """
    d = check_rotation(mat_est) @ np.swapaxes(check_rotation(mat_true), -1, -2)
    return np.arctan2(np.hypot(d[..., 0, 2], d[..., 1, 2]), d[..., 2, 2]) / ARCSEC


def azimuth_error_arcmin(mat_est: ArrayLike, mat_true: ArrayLike) -> NDArray[np.float64]:
    """Signed azimuth error: estimated minus true heading, arcmin, in (-10800, 10800].

    The heading is the ``azimuth`` of :func:`euler_from_mat_je` (the direction of body x
    projected on the horizontal, from north toward east), the quantity the navigator
    frames carry; the difference is wrapped. Shape (...).

    Notes
    -----
    It is not the rotation about up of the error rotation ``dC = C_est C_true'``
    (:func:`up_rotation_arcmin`). For a small error rotation e (ENU, ``dC = I + Phi(e)``)
    the heading difference is ``-e_up + tan(pitch) (e_h . x_h)``, x_h the horizontal
    unit vector of body x: a tilt error about the heading direction (a roll error of
    a pitched body, for one) moves the rotation about up by ``sin(pitch)`` of it and
    the heading not at all. The two agree for a pure turn about up and at zero pitch;
    the heading is undefined where body x is vertical.
    """
    est, true = euler_from_mat_je(mat_est)[..., 0], euler_from_mat_je(mat_true)[..., 0]
    d = (est - true) * 60.0
    return d - 21600.0 * np.ceil((d - 10800.0) / 21600.0)


def up_rotation_arcmin(mat_est: ArrayLike, mat_true: ArrayLike) -> NDArray[np.float64]:
    """Minus the rotation about the up axis of ``dC = C_est C_true'``, arcmin.

    The up component of the error rotation (a rotation counterclockwise about up turns
    a heading from north toward west, hence the sign): what the navigators' azimuth
    sigma is the sigma of (:mod:`gradnav.estimation.sigma`). It differs from the
    heading difference :func:`azimuth_error_arcmin` by ``tan(pitch)`` times the tilt
    error about the heading direction. Shape (...).
    """
    d = check_rotation(mat_est) @ np.swapaxes(check_rotation(mat_true), -1, -2)
    psi = np.arctan2(d[..., 1, 0] - d[..., 0, 1], d[..., 0, 0] + d[..., 1, 1])
    return -psi / ARCMIN
