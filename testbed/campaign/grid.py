"""What a campaign varies and runs: ``--vary`` specs, the grid of points, its jobs.

Light on purpose (numpy and the scenario loader only): the command line parses
``--vary`` with it before anything heavy is imported.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gradnav.exceptions import InputError
from testbed.world import scenario


class CampaignError(InputError):
    """A campaign that cannot run as asked (bad ``--vary``, a store of another campaign)."""


@dataclass(frozen=True)
class Vary:
    """One varied scenario parameter and its values.

    Attributes
    ----------
    name : str
        A scenario parameter (``gradnav/<name>`` of :mod:`testbed.world.scenario`).
    values : tuple
        Its values: numbers (a multi-valued parameter gets each number on every
        component) or words.
    spec : str
        The text it was parsed from.
    log : bool
        Whether the values were spaced logarithmically (plots use a log axis).
    """

    name: str
    values: tuple
    spec: str
    log: bool = False


def parse_vary(text: str) -> Vary:
    """Parse ``NAME=SPEC``.

    SPEC is a comma list (``noise_std=1e-10,3e-10``; words allowed:
    ``anomaly_known=yes,no``), ``range:LO:HI:N`` (N evenly spaced values, both ends
    included) or ``log:LO:HI:N`` (N values evenly spaced in log10).

    Raises
    ------
    CampaignError
        Naming the option and what is wrong.
    """
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name or not spec:
        raise CampaignError(f"--vary {text!r}: expected NAME=SPEC (a list a,b,c, "
                            "range:LO:HI:N or log:LO:HI:N)")
    kind, _, rest = spec.partition(":")
    if kind in ("range", "log") and rest:
        parts = rest.split(":")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if len(parts) != 3:
                raise ValueError
        except (ValueError, IndexError):
            raise CampaignError(f"--vary {text!r}: {kind}: expects {kind}:LO:HI:N with "
                                "numbers LO, HI and a whole N") from None
        if n < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
            raise CampaignError(f"--vary {text!r}: N must be >= 1 and LO, HI finite")
        if kind == "log":
            if lo <= 0 or hi <= 0:
                raise CampaignError(f"--vary {text!r}: log: LO and HI must be > 0")
            vals = np.logspace(math.log10(lo), math.log10(hi), n)
        else:
            vals = np.linspace(lo, hi, n)
        return Vary(name, tuple(float(v) for v in vals), spec, kind == "log")
    items = [s.strip() for s in spec.split(",")]
    if any(not s for s in items):
        raise CampaignError(f"--vary {text!r}: empty value in the list")
    values: list = []
    for s in items:
        try:
            values.append(float(s))
        except ValueError:
            values.append(s)
    return Vary(name, tuple(values), spec)


def check_varies(varies: Sequence[Vary], scenario_path: Path) -> None:
    """Refuse a ``--vary`` the scenario does not accept, before any run starts.

    Each grid point is loaded as the run will load it, so a value out of range or of
    the wrong kind is one line naming the option, not a campaign of failed rows.
    """
    names = [v.name for v in varies]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise CampaignError(f"--vary: {', '.join(sorted(dup))} given twice")
    for v in varies:
        for value in v.values:
            try:
                scenario.load(scenario_path, overrides_for(scenario_path, {v.name: value}))
            except InputError as exc:
                raise CampaignError(f"--vary {v.name}={v.spec}: {exc}") from None


def overrides_for(scenario_path: Path, point: dict[str, Any]) -> dict[str, Any]:
    """Scenario overrides for a grid point (a number on a k-valued parameter: k copies)."""
    out: dict[str, Any] = {}
    for name, value in point.items():
        count = scenario.value_count(name)
        if isinstance(value, float) and count is not None and count > 1:
            out[name] = [value] * count
        else:
            out[name] = value
    return out


@dataclass(frozen=True)
class Job:
    """One run of the campaign: a grid point and a seed."""

    point: int
    seed: int
    values: tuple[tuple[str, Any], ...]

    @property
    def run_id(self) -> str:
        """``p<point>-s<seed>``: the run's file name in ``runs/``."""
        return f"p{self.point:04d}-s{self.seed:05d}"


@dataclass(frozen=True)
class Campaign:
    """What a campaign runs.

    Attributes
    ----------
    scenario : Path
        MJCF scenario.
    runs : int
        Seeds per grid point (seed k for run k).
    duration : float or None
        Simulated seconds of each run (the scenario's when None).
    varies : tuple of Vary
        The varied parameters.
    case : str
        A case of the paper's table (:data:`gradnav.estimation.papertable.CASES`): its
        scenario overrides and navigator settings apply to every run, and the readings
        go to the navigator directly (the bus decodes them bit-exactly, tests/test_hil.py,
        and would triple the time of a 100-seed table). Empty: a plain HIL run.
    save : str
        With ``case``: keep each run's record in ``save/seed-<k>/`` (for
        ``gradnav paper-table --runs``); not part of the campaign's identity.
    dut : str
        The device under test of a plain HIL run (``none``, or ``builtin``: the online
        navigator on the bus, its live score in the rows, ``live.*``).
    faults : tuple of str
        Fault specs injected on the bus of every run (:mod:`testbed.bus.faults`).
    """

    scenario: Path
    runs: int
    duration: float | None = None
    varies: tuple[Vary, ...] = ()
    case: str = ""
    save: str = ""
    dut: str = "none"
    faults: tuple[str, ...] = ()

    def points(self) -> list[dict[str, Any]]:
        """The grid: one dict of varied values per point (one empty point if none)."""
        names = [v.name for v in self.varies]
        return [dict(zip(names, combo, strict=True))
                for combo in itertools.product(*(v.values for v in self.varies))]

    def jobs(self) -> list[Job]:
        """Every run, point-major."""
        return [Job(p, s, tuple(point.items()))
                for p, point in enumerate(self.points()) for s in range(self.runs)]

    def spec(self) -> dict[str, Any]:
        """The JSON identity of the campaign (``campaign.json``)."""
        return {
            "scenario": str(self.scenario),
            "scenario_sha256": hashlib.sha256(self.scenario.read_bytes()).hexdigest(),
            "runs": self.runs,
            "duration_s": self.duration,
            "vary": [{"name": v.name, "spec": v.spec, "values": list(v.values), "log": v.log}
                     for v in self.varies],
            "case": self.case,
            # only where set: the stores of campaigns before these keep their identity
            **({"dut": self.dut} if self.dut != "none" else {}),
            **({"faults": list(self.faults)} if self.faults else {}),
        }


def uuid_of(campaign: Campaign) -> str:
    """A short stable id of the campaign (Dask task keys must not collide across stores)."""
    return hashlib.sha256(json.dumps(campaign.spec(), sort_keys=True).encode()).hexdigest()[:10]
