"""gradnav: a gyro-free gravi-inertial navigator by gravity-gradient tensor matching.

After D. V. Lebedev and A. I. Tkachenko, *On "tensor matching" in a gravi-inertial
navigation system* (1993). This package is the estimator: numpy/scipy math with no
MuJoCo import, fed by samples decoded from CAN frames (:mod:`gradnav.bus.frames`,
:mod:`gradnav.bus.receiver`) or read from a ``readings.npz`` file.

Conventions (written once, used by both ``gradnav`` and ``testbed``)
--------------------------------------------------------------------
Frames
    ``E``  body frame: axes x, y, z at the newtonmeter M0; newtonmeter M_i sits at
           ``M0 + rho_i * e_i`` (i = 1..3) on the body axes.
    ``J``  geographic frame at M0, ENU: xi (east), eta (north), zeta (up, along the
           geodetic normal). J turns in inertial space with the Earth.
    ``I``  inertial frame (MuJoCo's world frame). It coincides with J at t = 0 and
           the Earth rate is ``u_I = u_J = u * [0, cos(lat), sin(lat)]``.
Matrices
    ``mat_ab`` maps b-coordinates to a-coordinates: ``v_a = mat_ab @ v_b``. The
    paper's C is ``mat_je`` (body to ENU). ``dC/dt = C Phi(omega) - Phi(u_J) C``.
    ``Phi(r)`` is the skew matrix with ``Phi(r) @ p == cross(r, p)``.
Angular rates
    ``omega`` is the *absolute* (inertial) angular velocity, in body axes, s^-1; it
    includes the Earth rate. ``omega_dot`` is its time derivative, s^-2.
Tensors
    ``T_J``, ``T_E``: second derivatives of the *gravitational* potential (no
    centrifugal part, trace 0), s^-2, in J and E axes; ``T_E = C' T_J C``.
    1 eotvos (E) = 1e-9 s^-2.
Readings
    Specific force (inertial acceleration minus gravitation), m/s^2, in the
    newtonmeter's own axes. Arrays of readings are ``(n, 4, 3)``: sample, newtonmeter
    k = 0..3, axis x, y, z. Time ``t`` (n,) s, ``t[k] = t0 + k * h``.
Quaternions
    Scalar first, ``(w, x, y, z)``, as MuJoCo stores them. With scipy use
    ``Rotation.from_quat(q, scalar_first=True)``.
Units
    SI throughout (m, s, rad); angles in file names, reports and command lines say
    their unit (``latitude_deg``, ``azimuth_arcmin``).
Attitude angles
    Reported from ``mat_je`` as azimuth (heading of body x from north toward east),
    pitch and roll, in degrees; see :func:`gradnav.attitude.euler_from_mat_je`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gradnav")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
