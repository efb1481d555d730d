"""The world's gravity field at the swing point O: normal tensor, anomaly, gravity.

The normal gravitational gradient tensor T_J° (ENU, s^-2) is one of the models of
:data:`gradnav.earth.MODELS` (``paper``: formula (7.1); ``ellipsoid``: the exact normal
field of the ellipsoid), the same ones a navigator may be told. Plus the anomaly U
(symmetric, trace 0), given or drawn uniformly in ±U_max, and normal gravity g_O with an
optional deflection of the vertical and gravity disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gradnav.earth import (  # noqa: F401 (re-exported: the world's field models)
    ELLIPSOID_ACCURACY,
    MODELS,
    earth_rate_j,
    ellipsoid_tensor,
    mat_ecef_enu,
    normal_gravity,
    normal_tensor,
)
from gradnav.exceptions import InputError


def random_anomaly(u_max: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Draw an anomaly U: symmetric, trace 0, entries uniform in [-u_max, u_max].

    The five free entries (three off-diagonal, two diagonal) are drawn uniformly; the
    third diagonal entry closes the trace and is redrawn until it too lies in range.
    """
    while True:
        d = rng.uniform(-u_max, u_max, 2)
        if abs(d.sum()) <= u_max:
            break
    off = rng.uniform(-u_max, u_max, 3)
    return np.array(
        [[d[0], off[0], off[1]], [off[0], d[1], off[2]], [off[1], off[2], -d.sum()]]
    )


def check_anomaly(u: NDArray, where: str = "U") -> NDArray[np.float64]:
    """Return ``u`` as a (3, 3) array after checking it is symmetric with trace 0."""
    u = np.asarray(u, dtype=float)
    if u.shape == (6,):  # e e, n n, u u, e n, e u, n u
        u = np.array([[u[0], u[3], u[4]], [u[3], u[1], u[5]], [u[4], u[5], u[2]]])
    if u.shape != (3, 3):
        raise InputError(f"{where}: expected 6 or 3x3 values, got shape {u.shape}")
    scale = max(np.abs(u).max(), 1e-300)
    if np.abs(u - u.T).max() > 1e-12 * scale or abs(np.trace(u)) > 1e-12 * scale:
        raise InputError(f"{where}: the anomaly must be symmetric with trace 0")
    return u


@dataclass(frozen=True)
class Field:
    """Everything the world needs of the field at O.

    Attributes
    ----------
    latitude, height : float
        Geodetic latitude (rad) and height (m) of O.
    model, ellipsoid : str
        Normal-field model and ellipsoid name.
    T_normal : ndarray, shape (3, 3)
        Normal part T_J°, ENU, s^-2.
    U : ndarray, shape (3, 3)
        Anomaly, ENU, s^-2.
    gravity : ndarray, shape (3,)
        Gravity g_O in ENU (about ``[0, 0, -9.81]``), m/s^2, including the deflection
        of the vertical and the gravity disturbance.
    earth_rate : ndarray, shape (3,)
        u_J, rad/s.
    """

    latitude: float
    height: float
    model: str
    ellipsoid: str
    T_normal: NDArray[np.float64]
    U: NDArray[np.float64]
    gravity: NDArray[np.float64]
    earth_rate: NDArray[np.float64]

    @property
    def T_J(self) -> NDArray[np.float64]:
        """Full tensor T_J = T_J° + U, s^-2."""
        return self.T_normal + self.U


def make_field(
    latitude: float,
    height: float,
    model: str = "paper",
    ellipsoid_name: str = "GRS80",
    anomaly: NDArray | None = None,
    deflection: tuple[float, float] = (0.0, 0.0),
    gravity_disturbance: float = 0.0,
) -> Field:
    """Build the :class:`Field` at O.

    Parameters
    ----------
    latitude, height : float
        rad, m.
    model, ellipsoid_name : str
        See :func:`normal_tensor`.
    anomaly : array_like, shape (3, 3) or (6,), optional
        U, s^-2; zero if omitted.
    deflection : (float, float)
        Deflection of the vertical (xi: north–south, eta: east–west component), rad,
        astronomic minus geodetic: the astronomic zenith is ``(eta, xi, 1)``
        normalized in ENU, and gravity points opposite to it.
    gravity_disturbance : float
        Added to the magnitude of normal gravity, m/s^2.
    """
    U = np.zeros((3, 3)) if anomaly is None else check_anomaly(anomaly)
    xi, eta = deflection
    up = np.array([eta, xi, 1.0])
    up /= np.linalg.norm(up)
    gamma = normal_gravity(latitude, height, ellipsoid_name) + gravity_disturbance
    return Field(
        latitude=latitude,
        height=height,
        model=model,
        ellipsoid=ellipsoid_name,
        T_normal=normal_tensor(latitude, height, model, ellipsoid_name),
        U=U,
        gravity=-gamma * up,
        earth_rate=earth_rate_j(latitude, ellipsoid_name),
    )
