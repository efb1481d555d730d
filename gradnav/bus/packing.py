"""The per-message packers of the frame codec, written out as straight-line code.

A payload is one Python integer (read little-endian, and big-endian for Motorola
fields); a signal is ``(payload >> shift) & mask``, sign-extended. For each DBC message
:func:`compile_codec` writes ``pack``, ``unpack``, ``encode`` and ``read`` and
:func:`compile_checked_read` the receiver's accept-case read, with the message's
constants in the source, as ``collections.namedtuple`` writes out its class: the
per-frame path has no loop over fields and no attribute lookups. The E2E CRC (its
function from :mod:`gradnav.bus.dbc`) is stored at the ``CRC`` signal's bits, which the
E2E rules (:func:`gradnav.bus.e2e.crc_signal_error`) make whole little-endian bytes: the
place :func:`gradnav.bus.e2e.write_crc` writes it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import cantools

__all__ = ["Field", "compile_checked_read", "compile_codec", "signal_field"]


class Field(NamedTuple):
    """Where one signal sits in a payload read as one integer."""

    big: bool  # Motorola: the payload read big-endian
    shift: int  # bit index of the signal's LSB in that integer
    mask: int  # 2^length - 1
    sign: int  # 2^(length - 1) for a signed signal, else 0


def signal_field(sig: cantools.database.Signal, length: int) -> Field:
    """Bit position of a cantools signal in the payload integer of ``length`` bytes."""
    if sig.byte_order == "little_endian":
        big, shift = False, sig.start  # start is the LSB; the payload read little-endian
    else:
        # start is the MSB in DBC sawtooth numbering (byte * 8 + bit, bit 7 the MSB of
        # a byte); read big-endian, byte b's bit j is bit (length - 1 - b) * 8 + j.
        big = True
        shift = (length - 1 - sig.start // 8) * 8 + sig.start % 8 - sig.length + 1
    return Field(big, shift, (1 << sig.length) - 1, (1 << (sig.length - 1)) if sig.is_signed
                  else 0)


def compile_codec(fields: tuple[Field, ...], crc: Field, length: int, slots: tuple[int, ...],
             scales: tuple[tuple[float, float], ...],
             body_crc: Callable[[bytes], int]) -> dict[str, Callable]:
    """Straight-line ``pack``, ``unpack``, ``encode`` and ``read`` for one message.

    ``encode`` is the whole payload, E2E CRC included (``body_crc`` of the payload
    without its CRC bytes, cut from the payload integer): ``encode(counter, index)`` of
    a SYNC, ``encode(counter, raw, sat, inv)`` of a reading message, its values taken
    from a sample's flat (``k * 3 + a``) lists at its ``slots``; ``read(data)`` is
    ``(stored CRC, Counter, SampleIndex)`` of a SYNC and ``(stored CRC, Counter,
    readings, values, saturated, invalid)`` of a reading message, tuples per carried
    axis: raw readings, ``raw * scale + offset`` (the operation of cantools'
    ``raw_to_scaled``; ``repr`` of a float reads back exactly), status bits as bools,
    from the same expressions as ``unpack``.

    A payload is one integer (read little-endian, and big-endian for Motorola fields);
    a field is ``(payload >> shift) & mask``, sign-extended as ``(v ^ sign) - sign``.
    The arithmetic is written out once per message, with its constants, as
    ``collections.namedtuple`` writes out its class: the per-frame path then has no
    loop over fields, no tuple unpacking and no attribute lookups.
    """

    def get(f: Field) -> str:
        v = "be" if f.big else "le"
        v = f"(({v} >> {f.shift}) & {f.mask:#x})" if f.shift else f"({v} & {f.mask:#x})"
        return f"(({v} ^ {f.sign:#x}) - {f.sign:#x})" if f.sign else v

    def put(v: str, f: Field) -> str:
        v = f"({v} & {f.mask:#x})"
        return f"{v} << {f.shift}" if f.shift else v

    # the CRC's bits: the payload without them is (p & low) | (p >> high) << lo_bits
    lo_bits, hi_bits = crc.shift, crc.shift + crc.mask.bit_length()
    body = f"(p >> {hi_bits})" if lo_bits == 0 else \
        f"((p & {(1 << lo_bits) - 1:#x}) | (p >> {hi_bits}) << {lo_bits})"
    fresh = ", f" if slots else ""  # a reading's CRC covers its freshness value f
    with_crc = f"    p |= _crc({body}.to_bytes({length - hi_bits // 8 + lo_bits // 8}, " \
        f"'little'){fresh}) << {lo_bits}"

    def packer(head: str, values: list[str], add_crc: bool) -> list[str]:
        le = " | ".join(put(v, f) for v, f in zip(values, fields, strict=True) if not f.big)
        be = " | ".join(put(v, f) for v, f in zip(values, fields, strict=True) if f.big)
        out = [head, f"    p = {le or '0'}"]
        if be:
            out.append(f"    p |= _from(({be}).to_bytes({length}, 'big'), 'little')")
        if add_crc:
            out.append(with_crc)
        return [*out, f"    return _bytearray(p.to_bytes({length}, 'little'))"]

    src = packer("def pack(v):", [f"v[{i}]" for i in range(len(fields))], False)
    if slots:  # Counter, then Reading, Saturated, Invalid per slot
        values = ["c", *(f"{a}[{j}]" for j in slots for a in ("raw", "sat", "inv"))]
        src += packer("def encode(c, raw, sat, inv, f):", values, True)
    else:
        src += packer("def encode(c, index):", ["c", "index"], True)
    values = [get(f) for f in fields]
    if slots:
        n = len(slots)

        def tup(items: list[str]) -> str:
            return f"({', '.join(items)}{',' if len(items) == 1 else ''})"

        raws = [f"(r{i} := {v})" for i, v in enumerate(values[1::3])]
        scaled = [f"r{i} * {scale!r} + {offset!r}" for i, (scale, offset) in enumerate(scales)]
        assert len(values) == 1 + 3 * n == 1 + 3 * len(scales)
        result = ", ".join([get(crc), values[0], tup(raws), tup(scaled),
                            tup([f"{v} != 0" for v in values[2::3]]),
                            tup([f"{v} != 0" for v in values[3::3]])])
    else:
        result = ", ".join([get(crc), *values])
    for name, ret in (("unpack", f"[{', '.join(values)}]"), ("read", f"({result})")):
        src += [f"def {name}(data):", "    le = _from(data, 'little')"]
        if any(f.big for f in fields):
            src.append("    be = _from(data, 'big')")
        src.append(f"    return {ret}")
    space: dict[str, object] = {"_from": int.from_bytes, "_bytearray": bytearray,
                                "_crc": body_crc}
    exec("\n".join(src), space)  # noqa: S102 - source built above from ints only
    return {k: v for k, v in space.items() if k in ("pack", "unpack", "encode", "read")}


def compile_checked_read(fields: tuple[Field, ...], crc: Field, crc_bytes: int,
                          crc_byte: int, slots: tuple[int, ...],
                          scales: tuple[tuple[float, float], ...], modulus: int, top: int,
                          body_crc: Callable[..., int]) -> Callable:
    """Straight-line ``checked`` for one message: decode's accept case only.

    A SYNC's ``checked(data)`` gives ``(Counter, SampleIndex)``; a reading message's
    ``checked(data, index_of)`` gives ``(Counter, k, values)`` with ``k =
    index_of[Counter]`` the sample the frame is taken to be of. Either only when
    :meth:`FrameCodec.decode` (given ``index=k`` for a reading) would accept the
    payload (of the right length) with no status bit set: stored CRC equal to
    ``body_crc`` of the other bytes (and, for a reading, of k's freshness value
    ``k // modulus``), counter below ``modulus``, a SYNC's counter its index mod
    ``modulus``, raw readings within +-``top``; None otherwise, or when ``index_of``
    has no entry for the counter (the caller then asks ``decode``, which says why).
    Values are the same expressions as ``read``'s.
    """

    def get(f: Field) -> str:
        v = "be" if f.big else "le"
        v = f"(({v} >> {f.shift}) & {f.mask:#x})" if f.shift else f"({v} & {f.mask:#x})"
        return f"(({v} ^ {f.sign:#x}) - {f.sign:#x})" if f.sign else v

    after = crc_byte + crc_bytes
    body = f"data[{after}:]" if crc_byte == 0 else f"data[:{crc_byte}] + data[{after}:]"
    src = ["def checked(data):" if not slots else "def checked(data, index_of):",
           "    le = _from(data, 'little')"]
    if any(f.big for f in fields):
        src.append("    be = _from(data, 'big')")
    if not slots:
        src += [f"    if {get(crc)} != _crc({body}):", "        return None",
                f"    c = {get(fields[0])}", f"    if c >= {modulus}:", "        return None",
                f"    i = {get(fields[1])}", f"    if i % {modulus} != c:", "        return None",
                "    return c, i"]
    else:
        # the counter first: it names the sample whose freshness value the CRC covers
        src += [f"    c = {get(fields[0])}", f"    if c >= {modulus}:", "        return None",
                "    k = index_of.get(c)", "    if k is None:", "        return None",
                f"    if {get(crc)} != _crc({body}, k // {modulus}):", "        return None"]
        for endian in ("le", "be"):  # every Saturated / Invalid bit of one byte order
            mask = sum(f.mask << f.shift for i, f in enumerate(fields)
                       if i % 3 != 1 and i > 0 and f.big == (endian == "be"))
            if mask:
                src += [f"    if {endian} & {mask:#x}:", "        return None"]
        for j in range(len(slots)):
            src += [f"    r{j} = {get(fields[1 + 3 * j])}", f"    if not -{top} <= r{j} <= {top}:",
                    "        return None"]
        vals = ", ".join(f"r{j} * {sc!r} + {off!r}" for j, (sc, off) in enumerate(scales))
        src.append(f"    return c, k, ({vals}{',' if len(slots) == 1 else ''})")
    space: dict[str, object] = {"_from": int.from_bytes, "_crc": body_crc}
    exec("\n".join(src), space)  # noqa: S102 - source built above from ints only
    return space["checked"]  # type: ignore[return-value]
