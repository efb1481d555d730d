"""The navigator's answer at one instant: what an online navigator publishes on the bus.

One value shape for every producer and consumer of a live answer: the built-in online
navigator (:mod:`gradnav.live.online`) makes them, the navigator frames of the DBC carry them
(:mod:`gradnav.bus.navframes`), and the testbed scores them against its truth whoever the
device under test is.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.attitude import check_rotation, euler_from_mat_je

__all__ = ["NavSolution", "NavStatus"]


class NavStatus(enum.IntEnum):
    """What a navigator's answer is worth (the ``Status`` signal's values in the DBC)."""

    INITIALISING = 0
    """Collecting its first samples: no attitude yet (the angles are not meaningful)."""
    ALIGNING = 1
    """An attitude, but its azimuth sigma is still above the navigating threshold."""
    NAVIGATING = 2
    """An attitude within its stated sigma."""
    DEGRADED = 3
    """An attitude, but samples or newtonmeters are missing: the sigma says how much."""
    FAULT = 4
    """The navigator cannot estimate (refused, diverged): the angles are not meaningful."""


@dataclass(frozen=True)
class NavSolution:
    """One live answer of a navigator.

    Attributes
    ----------
    sample : int
        The sample index k it refers to (time ``t0 + k h`` of the readings' SYNC).
    status : NavStatus
    azimuth_deg, pitch_deg, roll_deg : float
        The attitude ``mat_je`` at that sample as :func:`gradnav.attitude.euler_from_mat_je`
        reports it: heading of body x from north toward east [0, 360), elevation of body x
        [-90, 90], roll about body x (-180, 180], degrees.
    sigma_vertical_arcsec : float
        1 sigma of the vertical (the tilt), arcsec; inf when unknown.
    sigma_azimuth_arcmin : float
        1 sigma of the azimuth, arcmin; inf when unknown.
    rate : ndarray, shape (3,)
        Absolute angular velocity omega in body axes, s^-1.
    """

    sample: int
    status: NavStatus
    azimuth_deg: float
    pitch_deg: float
    roll_deg: float
    sigma_vertical_arcsec: float = float("inf")
    sigma_azimuth_arcmin: float = float("inf")
    rate: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_mat_je(cls, sample: int, status: NavStatus, mat_je: NDArray,
                    **kw: Any) -> NavSolution:
        """The answer for attitude ``mat_je`` (3, 3) at ``sample``; ``kw`` the other fields."""
        az, pitch, roll = (float(v) for v in euler_from_mat_je(check_rotation(mat_je)))
        return cls(sample, NavStatus(status), az, pitch, roll, **kw)

    @property
    def has_attitude(self) -> bool:
        """Whether the angles mean anything (not initialising, not in fault)."""
        return self.status not in (NavStatus.INITIALISING, NavStatus.FAULT)

    @property
    def mat_je(self) -> NDArray[np.float64]:
        """The attitude as ``mat_je`` (3, 3), from the three angles."""
        # euler_from_mat_je: C = Rz(a) Ry(b) Rx(c) with azimuth 90 - a, pitch -b, roll c
        return Rotation.from_euler("ZYX", [90.0 - self.azimuth_deg, -self.pitch_deg,
                                           self.roll_deg], degrees=True).as_matrix()
