"""A DBC message's attributes, read once: its E2E description (:class:`E2EHeader`).

Both codecs, the readings' (:mod:`gradnav.bus.frames`) and the navigator's
(:mod:`gradnav.bus.navframes`), describe a message's protection by one
:func:`e2e_header`: the AUTOSAR E2E profile (``E2E_Profile``), the Data ID
(``E2E_DataID``), the largest counter step still OK (``E2E_MaxDeltaCounter``), the
counter range (the ``Counter`` signal's maximum + 1), where the CRC sits (the ``CRC``
signal) and the bit-rate switch of an FD frame (``CANFD_BRS``). What a profile demands of
them (which profile a classic or FD frame uses, the CRC's width, how it is stored) is
:mod:`gradnav.bus.e2e`'s to say; a message that breaks a rule is one
:class:`~gradnav.exceptions.InputError` naming the file and the message.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cantools

from gradnav.bus.e2e import (
    CRC_BYTES,
    E2EProfile,
    body_crc_function,
    crc_function,
    crc_signal_error,
    profile_error,
    read_crc,
    write_crc,
)
from gradnav.exceptions import InputError

__all__ = ["E2EHeader", "attribute", "e2e_header"]


def attribute(db: cantools.database.Database, msg: cantools.database.Message, name: str,
              source: str) -> object:
    """A message attribute of a DBC, or its definition's default.

    Raises
    ------
    InputError
        If the DBC does not define the attribute (``source`` named).
    """
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    if name in attrs:
        return attrs[name].value
    definition = db.dbc.attribute_definitions.get(name) if db.dbc else None
    if definition is None:
        raise InputError(f"{source}: attribute {name!r} is not defined")
    return definition.default_value


@dataclass(frozen=True)
class E2EHeader:
    """The E2E protection of one DBC message, as read from the DBC.

    Attributes
    ----------
    profile : {"P01", "P05"}
        AUTOSAR E2E profile (``E2E_Profile``).
    data_id : int
        16-bit Data ID (``E2E_DataID``).
    max_delta : int
        ``E2E_MaxDeltaCounter``.
    modulus : int
        Counter range M (DBC maximum of ``Counter`` + 1).
    crc_byte : int
        Byte offset of the CRC in the payload.
    brs : bool
        Bit-rate switch of an FD frame (``CANFD_BRS``; False for classic frames).
    """

    profile: E2EProfile
    data_id: int
    max_delta: int
    modulus: int
    crc_byte: int
    brs: bool

    @property
    def crc_bytes(self) -> int:
        """Bytes of the CRC in the payload."""
        return CRC_BYTES[self.profile]

    def crc_function(self, fresh: bool) -> Callable[..., int]:
        """The E2E CRC of a whole payload (:func:`gradnav.bus.e2e.crc_function`)."""
        return crc_function(self.profile, self.data_id, self.crc_byte, fresh=fresh)

    def body_crc_function(self, fresh: bool) -> Callable[..., int]:
        """The E2E CRC of a payload without its CRC bytes."""
        return body_crc_function(self.profile, self.data_id, fresh=fresh)

    def stored_crc(self, data: bytes | bytearray) -> int:
        """The CRC a payload carries."""
        return read_crc(data, self.crc_byte, self.profile)

    def put_crc(self, data: bytearray, crc: int) -> None:
        """Store ``crc`` in ``data`` in place."""
        write_crc(data, crc, self.crc_byte, self.profile)


def e2e_header(db: cantools.database.Database, msg: cantools.database.Message,
               source: str) -> E2EHeader:
    """Read and check the E2E description of a message.

    Parameters
    ----------
    db : cantools.database.Database
        The DBC the message is of.
    msg : cantools.database.Message
        One of its messages (with ``Counter`` and ``CRC`` signals).
    source : str
        The DBC's path, for messages.

    Returns
    -------
    E2EHeader

    Raises
    ------
    InputError
        Naming the file and the message: no ``Counter`` or ``CRC`` signal, an attribute
        the DBC does not define, or a rule of :mod:`gradnav.bus.e2e` broken (profile of
        the frame format, CRC width and placement).
    """
    where = f"{source}: message {msg.name}"
    sigs = {s.name: s for s in msg.signals}
    for need in ("CRC", "Counter"):
        if need not in sigs:
            raise InputError(f"{where}: signal {need!r} missing")
    definition = db.dbc.attribute_definitions.get("E2E_Profile") if db.dbc else None
    if definition is None:
        raise InputError(f"{source}: attribute 'E2E_Profile' is not defined")
    choice = int(attribute(db, msg, "E2E_Profile", source))  # type: ignore[call-overload]
    profile = definition.choices[choice] if 0 <= choice < len(definition.choices) else choice
    why = profile_error(profile, bool(msg.is_fd))
    if why is not None:
        raise InputError(f"{where}: {why}")
    crc = sigs["CRC"]
    why = crc_signal_error(profile, crc.length, crc.start, crc.byte_order == "little_endian")
    if why is not None:
        raise InputError(f"{where}: {why}")
    return E2EHeader(
        profile=profile,
        data_id=int(attribute(db, msg, "E2E_DataID", source)),  # type: ignore[call-overload]
        max_delta=int(attribute(db, msg, "E2E_MaxDeltaCounter", source)),  # type: ignore[call-overload]
        modulus=int(sigs["Counter"].maximum) + 1,
        crc_byte=crc.start // 8,
        brs=bool(int(attribute(db, msg, "CANFD_BRS", source))) if msg.is_fd  # type: ignore[call-overload]
        else False,
    )
