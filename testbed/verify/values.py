"""The values a suite file holds: its error, and times with units."""

from __future__ import annotations

import re
from typing import Any

from gradnav.exceptions import InputError

__all__ = ["SuiteError", "seconds"]

_TIME = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(s|ms)\s*$")


class SuiteError(InputError):
    """A suite file that cannot run as written (one line: file, case, field, reason)."""


def seconds(value: Any, where: str) -> float:
    """A time: a number of seconds, or a string with a unit (``"15s"``, ``"250ms"``)."""
    if isinstance(value, bool):
        raise SuiteError(f"{where}: expected a time (15, \"15s\", \"250ms\"), got {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str) and (m := _TIME.match(value)):
        v = float(m.group(1)) / (1000.0 if m.group(2) == "ms" else 1.0)
    else:
        raise SuiteError(f"{where}: expected a time (15, \"15s\", \"250ms\"), got {value!r}")
    if not v >= 0 or v == float("inf"):
        raise SuiteError(f"{where}: a time must be finite and >= 0, got {value!r}")
    return v
