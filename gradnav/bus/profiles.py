"""Frame profiles: which DBC messages carry one sample, as values in a registry.

A :class:`FrameProfile` names a DBC file (None: the packaged ``gradnav.dbc``), the SYNC
message and the reading messages of one sample period, and the bit rates it runs at by
default. Everything else (frame IDs, lengths, CAN FD or classic, bit-rate switch, E2E
profile, Data IDs, counter range, scale) is read from the DBC: the DBC stays the single
source of every frame fact, and a profile only selects messages by name.

The built-in profiles are registered in the entry-point group ``gradnav.frame_profiles``
(gradnav's ``pyproject.toml``): ``classic`` (``SYNC`` + twelve 8-byte ``NM<k>_<A>``
frames, E2E P01) and ``fd`` (``SYNC_FD`` + four 24-byte ``NM<k>_FD`` frames, E2E P05).
A package of your own adds one without editing gradnav::

    # my_profiles/__init__.py
    from pathlib import Path
    from gradnav.bus.profiles import FrameProfile

    FAST = FrameProfile(
        "fast", sync="SYNC", readings=tuple(f"NM{k}_{a}" for k in range(4) for a in "XYZ"),
        dbc=str(Path(__file__).with_name("fast.dbc")), bitrate=500_000)

    # pyproject.toml
    [project.entry-points."gradnav.frame_profiles"]
    fast = "my_profiles:FAST"

after which ``testbed run ... --profile fast`` streams it and ``gradnav listen --profile
fast`` decodes it. The profile may reuse the packaged DBC with another selection of its
messages, or bring its own DBC (other IDs, other Data IDs); the selection is checked
(:meth:`gradnav.bus.frames.FrameCodec.select`) when the profile is first used.

A profile also names its navigator messages (``nav_messages``: the frames of one
navigator answer, read and checked by :func:`gradnav.bus.navframes.nav_frames_of`):
``classic`` the eight 8-byte ``NAV_*`` frames, ``fd`` the one 48-byte ``NAV_FD``. A
profile without them (the default) carries readings only; asking it for navigator
frames is an :class:`InputError`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from os import PathLike, fspath
from typing import TYPE_CHECKING

from gradnav.bus.bustiming import BITRATE, DATA_BITRATE
from gradnav.bus.frames import FrameCodec, FrameSet, Layout, Reading, Sync, codec_for
from gradnav.exceptions import InputError
from gradnav.registry import Registry

if TYPE_CHECKING:
    import can
    from numpy.typing import ArrayLike

__all__ = [
    "CLASSIC",
    "FD",
    "PROFILES",
    "FrameProfile",
    "add_profile_argument",
    "get_profile",
    "profile_from_args",
]


@dataclass(frozen=True)
class FrameProfile:
    """A frame profile: the DBC messages of one sample period and default bit rates.

    Parameters
    ----------
    name : str
        The name it is registered under (``--profile NAME``).
    sync : str
        DBC name of the SYNC message (it opens sample k and carries k).
    readings : sequence of str
        DBC names of the reading messages, in sending order; together they carry
        newtonmeters 0..3 x axes X, Y, Z exactly once.
    dbc : str or path-like, optional
        The DBC file; None: the packaged ``gradnav/data/gradnav.dbc``.
    bitrate : int
        Default nominal (arbitration) bit rate, bit/s.
    data_bitrate : int
        Default CAN FD data-phase bit rate, bit/s (used where the DBC sets BRS).
    description : str
        One line for listings.
    nav_messages : sequence of str, optional
        DBC names of the navigator messages of one epoch (:mod:`gradnav.bus.navframes`),
        the one carrying ``NavSampleIndex`` first; empty: the profile cannot carry a
        navigator's answers.

    Notes
    -----
    The DBC is read when the profile is first used (:attr:`frames`), not when it is
    made, so a registry entry costs nothing until chosen.
    """

    name: str
    sync: str
    readings: tuple[str, ...]
    dbc: str | PathLike[str] | None = None
    bitrate: int = BITRATE
    data_bitrate: int = DATA_BITRATE
    description: str = field(default="", compare=False)
    nav_messages: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for what in ("readings", "nav_messages"):
            names = getattr(self, what)
            if isinstance(names, str) or not isinstance(names, Sequence):
                raise InputError(f"frame profile {self.name!r}: {what} must be a sequence "
                                 "of DBC message names")
            object.__setattr__(self, what, tuple(names))
        if self.dbc is not None:
            object.__setattr__(self, "dbc", fspath(self.dbc))
        if not self.bitrate > 0 or not self.data_bitrate > 0:
            raise InputError(f"frame profile {self.name!r}: bit rates must be positive")

    @cached_property
    def codec(self) -> FrameCodec:
        """The codec of this profile's DBC (shared by every profile of that file)."""
        return codec_for(self.dbc)

    @cached_property
    def frames(self) -> FrameSet:
        """The selected messages, checked (see :meth:`FrameCodec.select`)."""
        try:
            return self.codec.select(self.sync, self.readings)
        except InputError as exc:
            raise InputError(f"frame profile {self.name!r}: {exc}") from None

    @property
    def fd(self) -> bool:
        """True if the profile's messages are CAN FD frames (from the DBC)."""
        return self.frames.fd

    @property
    def frames_per_sample(self) -> int:
        """Frames per sample period, SYNC included."""
        return self.frames.frames_per_sample

    @property
    def modulus(self) -> int:
        """Counter range M of the profile's messages."""
        return self.frames.modulus

    @property
    def sync_layout(self) -> Layout:
        """The SYNC message."""
        return self.frames.sync

    @property
    def reading_layouts(self) -> tuple[Layout, ...]:
        """The reading messages, in sending order."""
        return self.frames.readings

    @property
    def layouts(self) -> tuple[Layout, ...]:
        """SYNC first, then the readings."""
        return self.frames.layouts

    def encode_sample(self, index: int, specific_force: ArrayLike, **kwargs: object
                      ) -> list[can.Message]:
        """Frames of one sample, SYNC first (:meth:`FrameCodec.encode_sample`)."""
        return self.codec.encode_sample(index, specific_force, self.frames,
                                        **kwargs)  # type: ignore[arg-type]

    def decode(self, msg: can.Message, index: int | None = None) -> Sync | Reading:
        """Decode a frame; frames of the DBC outside this profile are ``WRONG_PROFILE``.

        ``index``: the sample a reading is checked for (its CRC covers the sample's
        freshness value; None: not checked, see :meth:`FrameCodec.decode`).
        """
        return self.codec.decode(msg, self.frames, index)


_CLASSIC_READINGS = tuple(f"NM{k}_{a}" for k in range(4) for a in "XYZ")

#: Classic CAN: ``SYNC`` + ``NM0_X`` .. ``NM3_Z`` (8 bytes each, E2E P01), 13 frames.
#: The navigator's answer: ``NAV_STATUS`` (sample index, status) + 7 frames, 8 bytes each.
CLASSIC = FrameProfile("classic", "SYNC", _CLASSIC_READINGS,
                       description="classic CAN, one 8-byte frame per axis (E2E P01)",
                       nav_messages=("NAV_STATUS", "NAV_AZIMUTH", "NAV_PITCH", "NAV_ROLL",
                                     "NAV_SIGMA", *(f"NAV_RATE_{a}" for a in "XYZ")))
#: CAN FD: ``SYNC_FD`` + ``NM0_FD`` .. ``NM3_FD`` (24 bytes each, E2E P05), 5 frames;
#: the navigator's answer in one 48-byte ``NAV_FD``.
FD = FrameProfile("fd", "SYNC_FD", tuple(f"NM{k}_FD" for k in range(4)),
                  description="CAN FD, one 24-byte frame per newtonmeter (E2E P05)",
                  nav_messages=("NAV_FD",))

#: The frame profiles, from the entry-point group ``gradnav.frame_profiles``.
PROFILES: Registry[FrameProfile] = Registry("gradnav.frame_profiles", "frame profile")

#: The profile used when none is named.
DEFAULT = "classic"


def get_profile(name: str | FrameProfile) -> FrameProfile:
    """The registered profile ``name`` (a profile is returned as it is).

    Raises
    ------
    UnknownNameError
        If no profile has that name (the message lists the registered ones).
    InputError
        If the entry point does not name a :class:`FrameProfile` of that name.
    """
    if isinstance(name, FrameProfile):
        return name
    profile = PROFILES.get(name)
    if not isinstance(profile, FrameProfile):
        raise InputError(f"frame profile {name!r}: the entry point names a "
                         f"{type(profile).__name__}, not a gradnav.bus.profiles.FrameProfile")
    if profile.name != name:
        raise InputError(f"frame profile {name!r}: the entry point names the profile "
                         f"{profile.name!r}; register it under its own name")
    return profile


def add_profile_argument(parser: argparse.ArgumentParser, fd_shorthand: bool = True) -> None:
    """Add ``--profile NAME`` (python-can's bus arguments add ``--fd``, its shorthand)."""
    parser.add_argument("--profile", metavar="NAME", default=None,
                        help=f"frame profile: {DEFAULT} (default), fd, or one a package "
                        "registers (entry-point group gradnav.frame_profiles)"
                        + ("; --fd alone is short for --profile fd" if fd_shorthand else ""))


def profile_from_args(args: argparse.Namespace) -> FrameProfile:
    """The profile a command line names: ``--profile NAME``, else ``fd`` with ``--fd``.

    ``--fd`` is python-can's "open the bus CAN FD-capable" flag: alone it means the
    ``fd`` profile; with ``--profile`` it only opens the bus FD-capable. A bus is opened
    FD-capable anyway when the profile's frames are CAN FD.
    """
    name = getattr(args, "profile", None)
    if name is None:
        name = "fd" if getattr(args, "fd", False) else DEFAULT
    return get_profile(name)
