"""CAN log files in: any format ``can.LogReader`` reads, a bad file as one line.

:func:`log_frames` yields a log's frames; a candump ``-L`` file (``.log``) is checked
line by line first (python-can's reader takes a line cut in the data for a shorter
frame), and any reader failure becomes one :class:`~gradnav.exceptions.LogError`
naming the file and the line or frame. :func:`gradnav.bus.receiver.read_log` turns a
log into samples.
"""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Iterator
from os import PathLike
from pathlib import Path

import can
from can.io.blf import BLFParseError

from gradnav.exceptions import LogError

_CANDUMP = re.compile(
    r"^\((?P<t>[0-9]+(?:\.[0-9]*)?)\)\s+(?P<chan>\S+)\s+(?P<id>[0-9A-Fa-f]+)#"
    r"(?P<fd>#[0-9A-Fa-f])?(?P<data>[0-9A-Fa-f]*|[Rr][0-9]*)(?:\s+[RTrt])?$")


def _candump_line_error(line: str) -> str | None:
    """What is wrong with one candump ``-L`` line (python-can's ``.log``), or None."""
    m = _CANDUMP.match(line)
    if m is not None:
        if len(m["id"]) not in (3, 8):
            return f"ID {m['id']!r} is not 3 (standard) or 8 (extended) hex digits"
        if not m["data"][:1].lower() == "r" and len(m["data"]) % 2:
            return "the data has an odd number of hex digits (cut off?)"
        return None
    fields = line.split()
    if not fields or not re.fullmatch(r"\([0-9]+(?:\.[0-9]*)?\)", fields[0]):
        head = fields[0] if fields else ""
        return f"timestamp {head!r} is not '(seconds)'"
    if len(fields) < 3:
        return f"expected '(timestamp) channel id#data', got {len(fields)} field(s)"
    if "#" not in fields[2]:
        return f"frame {fields[2]!r} is not id#data"
    return f"frame {fields[2]!r} is not id#data with hex digits"


def _check_log(path: Path) -> None:
    """Refuse a text log whose format does not match its name, or a bad candump line.

    A candump ``-L`` file (``.log``) is checked line by line before python-can reads
    it (its reader accepts a line cut in the middle of the data as a shorter frame,
    and fails with Python's unpack error on others). candump and python-can end every
    line with a newline: a last line without one was cut off, and is refused too.
    """
    suffix = path.suffix.lower()
    if suffix not in (".log", ".asc"):
        return
    try:
        text = path.read_text(encoding="ascii", errors="strict")
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not a text log (byte {exc.start} is not ASCII)") from None
    lines = text.splitlines()
    first = next((ln.strip() for ln in lines if ln.strip()), "")
    looks_candump = _CANDUMP.match(first) is not None
    if suffix == ".asc":
        if looks_candump:
            raise LogError(f"{path}: not an ASC file: its first line looks like candump "
                           "-L ('(time) channel id#data'): name it .log")
        return
    for n, line in enumerate(lines, 1):
        s = line.strip()
        if not s:
            continue
        why = _candump_line_error(s)
        if why is None and n == len(lines) and not text.endswith(("\n", "\r")):
            why = "the file ends inside this line (cut off?): no newline after it"
        if why is not None:
            if n == 1 and s.lower().startswith(("date ", "base ")):
                why += "; the file looks like ASC: name it .asc"
            raise LogError(f"{path}:{n}: {why}: {s[:60]!r}")


def log_frames(path: str | PathLike[str]) -> Iterator[can.Message]:
    """Yield the frames of a log file, turning reader failures into :class:`LogError`.

    python-can's readers raise whatever their parser meets (``ValueError`` on a short
    candump line, ``struct.error`` in a truncated BLF, ...); a user gets one line that
    names the file and the frame after which it failed, and the frames before it. A
    candump log (``.log``) is checked first, line by line: a bad or cut-off line is one
    :class:`LogError` naming the file, the line and what is wrong; a candump file
    named ``.asc`` is refused as such.
    """
    p = Path(path)
    if not p.is_file():
        raise LogError(f"{path}: no such file")
    _check_log(p)
    count = 0
    try:
        with can.LogReader(path) as reader:
            for msg in reader:
                count += 1
                yield msg
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except (ValueError, IndexError, EOFError, OSError, struct.error, zlib.error,
            BLFParseError) as exc:  # what python-can's readers raise on a bad file
        why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LogError(f"{path}: unreadable after {count} frames: {why}") from None
