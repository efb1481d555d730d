"""The sample stream: what a receiver hands out and a navigator takes.

A receiver (:class:`gradnav.bus.receiver.Receiver`) rebuilds, strictly in sample order,
complete samples (:class:`Sample`, sample index k from the SYNC frame, ``t = k h``)
and runs of samples that will never be complete (:class:`Gap`); the navigators
(:mod:`gradnav.estimation.navigator`, :mod:`gradnav.live.online`) take them. Neither
side needs the other to speak this vocabulary.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["Gap", "Sample", "Status"]


class Status(enum.IntFlag):
    """Per-reading status bits of a :class:`Sample`."""

    SATURATED = 1
    INVALID = 2


@dataclass(frozen=True, slots=True)
class Sample:
    """One complete sample.

    Attributes
    ----------
    index : int
        Sample index k (from the SYNC frame).
    t : float
        ``k * h``, s.
    specific_force : ndarray, shape (4, 3)
        Newtonmeter 0..3, axis x, y, z, m/s^2, as decoded (bit-exact).
    status : ndarray, shape (4, 3), uint8
        :class:`Status` bits per reading. Read-only, like ``specific_force`` (samples
        without status bits share one array of zeros).
    """

    index: int
    t: float
    specific_force: np.ndarray
    status: np.ndarray

    @property
    def saturated(self) -> np.ndarray:
        """Saturated flags, shape (4, 3), bool."""
        return (self.status & Status.SATURATED) != 0

    @property
    def invalid(self) -> np.ndarray:
        """Invalid flags, shape (4, 3), bool."""
        return (self.status & Status.INVALID) != 0


@dataclass(frozen=True, slots=True)
class Gap:
    """Samples ``first_index .. first_index + count - 1`` are missing.

    Attributes
    ----------
    first_index : int
    count : int
    t : float
        ``first_index * h``, s.
    """

    first_index: int
    count: int
    t: float
