"""The navigator's model of the Earth: normal gravity-gradient tensor and Earth rate.

Two models of the normal gravitational gradient tensor T_J° (ENU, s^-2), by name in
:data:`MODELS` (``nav.toml`` ``[field] model``, the scenario's ``field_model``):

``paper``
    Formula (7.1) of Lebedev & Tkachenko (1993), first order in the flattening, with the
    OCR's mislabelled components corrected (SPEC §4): :func:`normal_tensor_71`. It is
    ~0.1 E off the exact field (at most 0.09 E wherever it was tried).
``ellipsoid``
    The exact normal gravitational potential of the ellipsoid (boule's
    ``normal_gravitational_potential``, Somigliana–Pizzetti), differentiated twice:
    :func:`ellipsoid_tensor`, to :data:`ELLIPSOID_ACCURACY`.

Ellipsoid constants come from boule (GRS80 by default). The world
(:mod:`testbed.world.field`) uses the same models, so a navigator told the world's model
matches its normal field exactly; one told (7.1) in an exact world meets (7.1)'s error.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from gradnav.exceptions import InputError

EOTVOS = 1e-9
"""One eotvos in s^-2."""

ELLIPSOIDS = ("GRS80", "WGS84")


def ellipsoid(name: str = "GRS80"):
    """Return the boule ellipsoid called ``name`` (``"GRS80"`` or ``"WGS84"``).

    Raises
    ------
    ValueError
        For any other name.
    """
    # start-up: boule is heavy, imported only where it is used
    import boule

    if name not in ELLIPSOIDS:
        raise ValueError(f"ellipsoid must be one of {', '.join(ELLIPSOIDS)}, got {name!r}")
    return getattr(boule, name)


def earth_rate_j(latitude: float, ellipsoid_name: str = "GRS80") -> NDArray[np.float64]:
    """Earth rate in ENU coordinates, ``u * [0, cos(lat), sin(lat)]``.

    Parameters
    ----------
    latitude : float
        Geodetic latitude, rad.
    ellipsoid_name : str
        Ellipsoid whose angular velocity is used.

    Returns
    -------
    ndarray, shape (3,)
        rad/s.
    """
    u = ellipsoid(ellipsoid_name).angular_velocity
    return u * np.array([0.0, np.cos(latitude), np.sin(latitude)])


def normal_gravity(latitude: float, height: float, ellipsoid_name: str = "GRS80") -> float:
    """Magnitude of normal gravity (gravitation + centrifugal), m/s^2, from boule."""
    ell = ellipsoid(ellipsoid_name)
    return float(ell.normal_gravity((None, np.degrees(latitude), height), si_units=True))


def normal_tensor_71(
    latitude: float, height: float, ellipsoid_name: str = "GRS80"
) -> NDArray[np.float64]:
    """Normal gravitational gradient tensor T_J° of formula (7.1), ENU axes.

    Parameters
    ----------
    latitude : float
        Geodetic latitude phi, rad.
    height : float
        Height above the ellipsoid h°, m.
    ellipsoid_name : str
        ``"GRS80"`` or ``"WGS84"``.

    Returns
    -------
    ndarray, shape (3, 3)
        Symmetric, trace exactly 0 up to rounding, s^-2. Rows/columns: east, north, up.
    """
    ell = ellipsoid(ellipsoid_name)
    a = ell.semimajor_axis
    g_e = ell.gravity_equator
    e2 = ell.first_eccentricity**2
    q = ell.angular_velocity**2 * a / g_e
    s2 = np.sin(latitude) ** 2
    k = g_e / a
    t_ee = -k * (1 - e2 * s2 + q * (1 + 2.5 * s2) - 3 * height / a)
    t_nn = -k * (1 + e2 - 2 * e2 * s2 + 3.5 * q * s2 - 3 * height / a)
    t_uu = k * (2 + e2 * (1 - 3 * s2) + q * (1 + 6 * s2) - 6 * height / a)
    t_nu = k * (0.5 * e2 - 2 * q) * np.sin(2 * latitude)
    return np.array([[t_ee, 0.0, 0.0], [0.0, t_nn, t_nu], [0.0, t_nu, t_uu]])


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
    return _normal_tensor(float(latitude), float(height), model, ellipsoid_name).copy()


@lru_cache(maxsize=64)
def _normal_tensor(latitude: float, height: float, model: str, ellipsoid_name: str
                   ) -> NDArray[np.float64]:
    # the ellipsoid's takes 40 potential evaluations: a navigator asks for it often
    return MODELS[model](latitude, height, ellipsoid_name)


