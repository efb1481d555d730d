"""A test suite: cases that drive the world, with the requirements each must meet.

A suite is one TOML file (``models/acceptance.toml`` is gradnav's own; the README
documents the format)::

    [suite]
    name = "acceptance"
    batch = false          # also run the batch estimate of every run (the report's table)
    profile = "classic"    # frame profile
    nav_rate = 10.0        # Hz: the answers due from the device
    wall_limit = 120       # s of wall clock a run may take on the in-process bus (none: no limit)

    [defaults]             # every case's, unless it says otherwise
    seeds = [0]
    duration = 40          # s (a number) or "40s", "250ms"

    [defaults.requirements]
    first_attitude = { max = 15 }          # s
    hmi = { max = 0 }

    [[case]]
    name = "burst_1s"
    scenario = "paper1993.xml"             # relative to the suite file
    faults = ["burst:at=20s,for=1s"]       # testbed.bus.faults specs
    overrides = { noise_std = 2e-10 }      # scenario parameters (as testbed campaign --vary)
    dut_start = 0                          # s: the built-in device joins the bus then
    dut_restart = []                       # s: the built-in device restarted then
    [case.requirements]
    recovery = { max = 15 }
    first_attitude = false                 # drop a default requirement

A case's ``requirements`` replace the defaults' key by key. Every requirement name,
key and unit is in :data:`testbed.verify.requirements.KINDS`. Everything is checked when
the suite loads, before a world steps: a bad suite is one line naming the file, the case
and the field (:class:`SuiteError`, exit status 2).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gradnav.exceptions import InputError
from testbed.bus.faults import parse_faults
from testbed.verify.requirements import KINDS, Requirement
from testbed.verify.values import SuiteError, seconds

__all__ = ["Case", "Suite", "SuiteError", "load_suite", "seconds"]

_CASE_KEYS = {"name", "scenario", "description", "seeds", "duration", "faults", "overrides",
              "dut_start", "dut_restart", "requirements"}
_SUITE_KEYS = {"name", "description", "batch", "profile", "nav_rate", "wall_limit"}
_DEFAULT_KEYS = {"seeds", "duration", "faults", "requirements"}
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class Case:
    """One test case of a suite.

    Attributes
    ----------
    name : str
    scenario : Path
        The MJCF scenario.
    seeds : tuple of int
        One run per seed; a requirement passes only if it passes on every run.
    duration : float or None
        s; the scenario's own if None.
    faults : tuple of str
        Fault specs (:mod:`testbed.bus.faults`), after the scenario's own.
    overrides : dict
        Scenario parameters replacing the file's.
    dut_start : float
        s: the built-in device joins the bus this late.
    dut_restart : tuple of float
        s: the built-in device is restarted at these times.
    requirements : tuple of Requirement
    description : str
    """

    name: str
    scenario: Path
    seeds: tuple[int, ...]
    duration: float | None
    faults: tuple[str, ...] = ()
    overrides: dict[str, Any] = field(default_factory=dict)
    dut_start: float = 0.0
    dut_restart: tuple[float, ...] = ()
    requirements: tuple[Requirement, ...] = ()
    description: str = ""

    @property
    def controls_device(self) -> bool:
        """Whether the case starts or restarts the device (only the built-in one can be)."""
        return bool(self.dut_start or self.dut_restart)


@dataclass(frozen=True)
class Suite:
    """A parsed suite file (module docstring)."""

    path: Path
    name: str
    cases: tuple[Case, ...]
    description: str = ""
    batch: bool = False
    profile: str = "classic"
    nav_rate: float = 10.0
    wall_limit: float | None = None

    def select(self, names: str | None) -> tuple[Case, ...]:
        """The cases named in a comma list (all if None); an unknown name is refused."""
        if not names:
            return self.cases
        by_name = {c.name: c for c in self.cases}
        wanted = [n.strip() for n in names.split(",") if n.strip()]
        unknown = [n for n in wanted if n not in by_name]
        if unknown:
            raise SuiteError(f"--cases: {', '.join(unknown)}: not in {self.path} (its cases: "
                             f"{', '.join(by_name)})")
        return tuple(by_name[n] for n in wanted)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise SuiteError(f"{where}: unknown field {extra[0]!r} (fields: "
                         f"{', '.join(sorted(allowed))})")


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if (not isinstance(value, list) or not value
            or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0
                       for v in value)):
        raise SuiteError(f"{where}: expected a list of whole numbers >= 0, got {value!r}")
    return tuple(value)


def _faults(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SuiteError(f"{where}: expected a list of fault specs, got {value!r}")
    try:
        parse_faults(value)
    except InputError as exc:
        raise SuiteError(f"{where}: {exc}") from None
    return tuple(value)


def _requirements(table: Any, where: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise SuiteError(f"{where}: expected a table of requirements")
    for name in table:
        if name not in KINDS:
            raise SuiteError(f"{where}.{name}: unknown requirement (requirements: "
                             f"{', '.join(KINDS)})")
    return dict(table)


def load_suite(path: str | Path) -> Suite:
    """Read and check a suite file.

    Raises
    ------
    SuiteError
        One line naming the file, the case and the field: a file that is not TOML, an
        unknown field or requirement, a bad value, a scenario that does not exist, a
        fault spec that does not parse, two cases of one name.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SuiteError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SuiteError(f"{path}: not TOML: {exc}") from None
    _check_keys(doc, {"suite", "defaults", "case"}, str(path))
    head = doc.get("suite", {})
    _check_keys(head, _SUITE_KEYS, f"{path}: [suite]")
    defaults = doc.get("defaults", {})
    _check_keys(defaults, _DEFAULT_KEYS, f"{path}: [defaults]")
    d_req = _requirements(defaults.get("requirements", {}), f"{path}: [defaults.requirements]")
    cases_doc = doc.get("case", [])
    if not isinstance(cases_doc, list) or not cases_doc:
        raise SuiteError(f"{path}: no [[case]]: a suite needs at least one")
    batch = head.get("batch", False)
    if not isinstance(batch, bool):
        raise SuiteError(f"{path}: [suite] batch: expected true or false, got {batch!r}")
    rate = head.get("nav_rate", 10.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not rate > 0:
        raise SuiteError(f"{path}: [suite] nav_rate: expected a positive number, got {rate!r}")
    wall_limit = head.get("wall_limit")
    if wall_limit is not None:
        wall_limit = seconds(wall_limit, f"{path}: [suite] wall_limit")
        if wall_limit <= 0:
            raise SuiteError(f"{path}: [suite] wall_limit: must be positive")
    profile = head.get("profile", "classic")
    if not isinstance(profile, str):
        raise SuiteError(f"{path}: [suite] profile: expected a frame profile's name")
    cases = []
    seen: set[str] = set()
    for i, c in enumerate(cases_doc):
        name = c.get("name")
        where = f"{path}: case {name!r}" if isinstance(name, str) else f"{path}: case {i + 1}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise SuiteError(f"{where}: name: expected letters, digits, '_', '-' or '.'")
        if name in seen:
            raise SuiteError(f"{where}: a second case of that name")
        seen.add(name)
        _check_keys(c, _CASE_KEYS, where)
        cases.append(_case(c, defaults, d_req, path, where))
    return Suite(path=path, name=str(head.get("name", path.stem)), cases=tuple(cases),
                 description=str(head.get("description", "")), batch=batch,
                 profile=profile, nav_rate=float(rate), wall_limit=wall_limit)


def _case(c: dict, defaults: dict, d_req: dict, path: Path, where: str) -> Case:
    scen = c.get("scenario")
    if not isinstance(scen, str):
        raise SuiteError(f"{where}: scenario: expected the path of an MJCF scenario")
    scenario = (path.parent / scen) if not Path(scen).is_absolute() else Path(scen)
    if not scenario.is_file():
        raise SuiteError(f"{where}: scenario: {scenario}: no such file")
    dur = c.get("duration", defaults.get("duration"))
    duration = seconds(dur, f"{where}: duration") if dur is not None else None
    if duration is not None and duration <= 0:
        raise SuiteError(f"{where}: duration: must be positive")
    overrides = c.get("overrides", {})
    if not isinstance(overrides, dict):
        raise SuiteError(f"{where}: overrides: expected a table of scenario parameters")
    restart = c.get("dut_restart", [])
    if not isinstance(restart, list):
        restart = [restart]
    merged = {**d_req, **_requirements(c.get("requirements", {}), f"{where}: requirements")}
    reqs = []
    for name, params in merged.items():
        if params is False:
            continue
        reqs.append(Requirement.parse(name, params, f"{where}: requirements.{name}"))
    return Case(
        name=c["name"], scenario=scenario,
        seeds=_seeds(c.get("seeds", defaults.get("seeds", [0])), f"{where}: seeds"),
        duration=duration,
        faults=tuple(defaults.get("faults", ())) + _faults(c.get("faults", []),
                                                           f"{where}: faults"),
        overrides=dict(overrides),
        dut_start=seconds(c.get("dut_start", 0), f"{where}: dut_start"),
        dut_restart=tuple(seconds(r, f"{where}: dut_restart") for r in restart),
        requirements=tuple(reqs), description=str(c.get("description", "")))
