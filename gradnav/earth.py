"""The navigator's model of the Earth: normal gravity-gradient tensor and Earth rate.

Formula (7.1) of Lebedev & Tkachenko (1993), first order in the flattening, with the
OCR's mislabelled components corrected (SPEC §4). Ellipsoid constants come from
boule (GRS80 by default). The exact normal field of the ellipsoid, a second and more
exact model, lives in :mod:`testbed.world.field` (the world), which uses this one as well.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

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
