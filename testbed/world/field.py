"""The world's gravity field at the swing point O: normal tensor, anomaly, gravity.

Two models of the normal gravitational gradient tensor T_J° (ENU, s^-2):

``paper``
    Formula (7.1), first order in the flattening (:func:`gradnav.earth.normal_tensor_71`).
``ellipsoid``
    The exact normal gravitational potential of the ellipsoid (boule's
    ``normal_gravitational_potential``, Somigliana–Pizzetti), differentiated twice by a
    fourth-order central-difference stencil in geocentric Cartesian coordinates and
    rotated into ENU.

Plus the anomaly U (symmetric, trace 0), given or drawn uniformly in ±U_max, and
normal gravity g_O with an optional deflection of the vertical and gravity disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gradnav.earth import earth_rate_j, ellipsoid, normal_gravity, normal_tensor_71
from gradnav.exceptions import InputError

# Step of the difference stencil. boule's potential carries ~1e-5 m^2/s^2 of rounding
# noise (its Cartesian to ellipsoidal-harmonic conversion), so small steps amplify it
# (0.1 E at 400 m); the closed form is harmonic well below the surface and varies on the
# scale of the Earth's radius, so truncation stays ~1e-5 E even at 12.8 km, where the
# noise is ~1e-4 E (tests/test_field.py shows the convergence).
_STEP = 12800.0

#: Accuracy of :func:`ellipsoid_tensor`, s^-2 (1 mE): at ``_STEP`` its rounding noise is
#: ~2e-4 E (a 1e-12 rad move of the point changes it by that much) and its truncation
#: ~1e-5 E; two computations of the same tensor (another numpy, another boule) agree to
#: this, not to the last bit. tests/test_field.py measures both against it.
ELLIPSOID_ACCURACY = 1e-12


def mat_ecef_enu(latitude: float, longitude: float = 0.0) -> NDArray[np.float64]:
    """Rotation taking ENU coordinates to geocentric Cartesian (ECEF), shape (3, 3)."""
    sp, cp = np.sin(latitude), np.cos(latitude)
    sl, cl = np.sin(longitude), np.cos(longitude)
    return np.array(
        [[-sl, -sp * cl, cp * cl], [cl, -sp * sl, cp * sl], [0.0, cp, sp]]
    )


def ellipsoid_tensor(
    latitude: float, height: float, ellipsoid_name: str = "GRS80"
) -> NDArray[np.float64]:
    """Exact normal gravitational gradient tensor of the ellipsoid, ENU, s^-2.

    Parameters
    ----------
    latitude : float
        Geodetic latitude, rad.
    height : float
        Height above the ellipsoid, m (the potential is valid on or above it).
    ellipsoid_name : str
        ``"GRS80"`` or ``"WGS84"``.

    Returns
    -------
    ndarray, shape (3, 3)
        Symmetric Hessian of boule's normal gravitational potential, s^-2.
    """
    ell = ellipsoid(ellipsoid_name)
    x0 = np.array(
        ell.geodetic_to_cartesian((0.0, np.degrees(latitude), height)), dtype=float
    ).ravel()
    r = mat_ecef_enu(latitude)
    # Fourth-order central differences along the ENU axes (5 points, 5x5 for mixed).
    h = _STEP
    coeff = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / (12 * h * h)

    def potential(points: NDArray) -> NDArray:
        return np.asarray(
            ell.normal_gravitational_potential(
                (points[:, 0], points[:, 1], points[:, 2]), coordinate_system="cartesian"
            ),
            dtype=float,
        )

    steps = np.array([-2, -1, 0, 1, 2])
    tensor = np.empty((3, 3))
    for i in range(3):
        pts = x0 + np.outer(steps * h, r[:, i])
        tensor[i, i] = coeff @ potential(pts)
    d1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / (12 * h)
    for i in range(3):
        for j in range(i + 1, 3):
            grid = (
                x0
                + steps[:, None, None] * h * r[:, i]
                + steps[None, :, None] * h * r[:, j]
            )
            v = potential(grid.reshape(-1, 3)).reshape(5, 5)
            tensor[i, j] = tensor[j, i] = d1 @ v @ d1
    return tensor


#: The normal field models, by name: ``f(latitude, height, ellipsoid_name) -> T_J°``.
MODELS = {"paper": normal_tensor_71, "ellipsoid": ellipsoid_tensor}


def normal_tensor(
    latitude: float, height: float, model: str = "paper", ellipsoid_name: str = "GRS80"
) -> NDArray[np.float64]:
    """Normal gravitational gradient tensor T_J° in ENU, s^-2, from ``model``.

    Raises
    ------
    InputError
        If ``model`` is not one of :data:`MODELS`.
    """
    if model not in MODELS:
        raise InputError(f"field model must be one of {', '.join(MODELS)}, got {model!r}")
    return MODELS[model](latitude, height, ellipsoid_name)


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
