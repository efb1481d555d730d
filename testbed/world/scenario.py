"""Scenarios: an MJCF file with the gradfield plugin and a ``gradnav/*`` custom block.

Every parameter of a run lives in the scenario's MJCF file, so a new scenario is a
copied file. The body, its ball joint at the swing point O and the newtonmeter sites
``nm0``..``nm3`` are ordinary MJCF; the rest sits in ``<custom>`` under names prefixed
``gradnav/`` (numbers in ``<numeric>``, words in ``<text>``):

================================  =====  ==============================================
name                              kind   meaning (default)
================================  =====  ==============================================
``latitude_deg``, ``height_m``    num    geodetic position of O (required)
``field_model``                   text   ``paper`` (7.1) or ``ellipsoid`` (exact)
``ellipsoid``                     text   ``GRS80`` or ``WGS84``
``anomaly``                       num    U, 6 values ee nn uu en eu nu, s^-2 (zero)
``anomaly_max``                   num    draw U uniformly in ±this with the seed (0)
``anomaly_known``                 text   ``yes``: nav.toml carries U (a map); ``no``
``deflection_arcsec``             num    deflection of the vertical xi, eta (0 0)
``gravity_disturbance``           num    added to normal gravity, m/s^2 (0)
``motion``                        text   a motion law of :data:`testbed.world.motions.MOTIONS`
``carriage``                      text   a carriage law of :data:`testbed.world.motions.CARRIAGES`
                                         that translates the pivot (``none``)
``controller``                    text   a controller of
                                         :data:`testbed.world.controllers.CONTROLLERS` acting
                                         on the navigator's answers (``none``)
``hint_heading_error_deg``        num    the navigator is told a branch hint: C(0) turned
                                         by this about the vertical, as a compass would
                                         give it (none: no hint)
``initial_euler_seq``             text   scipy sequence of the initial C, e.g. ``ZY``
``initial_euler_deg``             num    its angles, degrees
``sample_step``                   num    s (0.01)
``duration``                      num    s
``arm_error_m``                   num    the navigator is told rho* = rho + this (0)
``bias_max``                      num    biases uniform in ±this, m/s^2 (0)
``scale_factor_std``              num    per-axis scale errors, N(0, std^2) (0)
``misalignment_std_rad``          num    per-sensor small rotations, rad (0)
``noise_std``                     num    white noise per component, m/s^2 (0)
``bias_instability``              num    bias instability B (flicker), m/s^2 (0)
``bias_random_walk``              num    bias random walk K, m/s^2/sqrt(s) (0)
``quantization``                  num    reading LSB, m/s^2 (0: none)
``saturation``                    num    reading range ±this, m/s^2 (0: none)
``instrument``                    text   an instrument file (:mod:`testbed.world.instrument`),
                                         relative to this file: its newtonmeter set
                                         replaces the sensor errors above and
                                         ``arm_error_m`` (none: drawn from the seed)
``omega0_error_range``            num    |delta omega0_i| uniform in [lo, hi], random sign
``error_model``                   text   what the navigator estimates: a registered
                                         error model (``arm_lengths``, ``biases``, ...)
``faults``                        text   faults ``testbed run``/``hil`` inject, specs
                                         joined by ``;`` (:mod:`testbed.bus.faults`) (none)
================================  =====  ==============================================

Each motion law and each carriage law adds the parameters it reads
(:attr:`testbed.world.motions.MotionLaw.PARAMS`, :attr:`testbed.world.motions.Carriage.PARAMS`; the
built-in laws and theirs are listed in :mod:`testbed.world.motions`). A parameter of another
registered law is ignored, so that a scenario can switch laws by an override.

The MJCF holds one ball joint (the pivot O). With a carriage law other than ``none``, the
ball-jointed body hangs from a carriage body with exactly three slide joints, along the
world x, y and z axes in that order (the pivot's translation); without one, the model
may have no other joint.

The plugin's own numeric configuration (``tensor``, ``gravity``, ``earth_rate``,
``origin``) is derived from this block whenever the testbed loads a scenario. The values
written in the files are the normal field at the position, what ``testbed field --mjcf``
prints, so a bare ``mujoco.MjModel.from_xml_path`` sees the same normal world; the
anomalies (U, deflection, gravity disturbance) are added by the testbed per run (tests
check the files agree with their ``<custom>`` block).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gradnav.earth import ELLIPSOIDS
from gradnav.exceptions import InputError, ScenarioError
from gradnav.model.errormodels import ERROR_MODELS
from testbed import plugin
from testbed.bus.faults import parse_faults
from testbed.world.controllers import CONTROLLERS
from testbed.world.field import MODELS as FIELD_MODELS
from testbed.world.instrument import Instrument
from testbed.world.instrument import resolve as instrument_file
from testbed.world.motions import CARRIAGES, MOTIONS

if TYPE_CHECKING:
    from gradnav.registry import Registry
    from testbed.world.motions import Carriage, MotionLaw

PREFIX = "gradnav/"
SITES = ("nm0", "nm1", "nm2", "nm3")


# name: (kind, number of values or None for "any", default)
_SCHEMA: dict[str, tuple[str, int | None, Any]] = {
    "latitude_deg": ("num", 1, None),
    "height_m": ("num", 1, None),
    "field_model": ("text", None, "paper"),
    "ellipsoid": ("text", None, "GRS80"),
    "anomaly": ("num", 6, [0.0] * 6),
    "anomaly_max": ("num", 1, 0.0),
    "anomaly_known": ("text", None, "no"),
    "deflection_arcsec": ("num", 2, [0.0, 0.0]),
    "gravity_disturbance": ("num", 1, 0.0),
    "motion": ("text", None, None),
    "carriage": ("text", None, "none"),
    "controller": ("text", None, "none"),
    "hint_heading_error_deg": ("num", None, []),
    "initial_euler_seq": ("text", None, ""),
    "initial_euler_deg": ("num", None, []),
    "sample_step": ("num", 1, 0.01),
    "duration": ("num", 1, None),
    "arm_error_m": ("num", 3, [0.0] * 3),
    "bias_max": ("num", 1, 0.0),
    "scale_factor_std": ("num", 1, 0.0),
    "misalignment_std_rad": ("num", 1, 0.0),
    "noise_std": ("num", 1, 0.0),
    "bias_instability": ("num", 1, 0.0),
    "bias_random_walk": ("num", 1, 0.0),
    "instrument": ("text", None, ""),
    "quantization": ("num", 1, 0.0),
    "saturation": ("num", 1, 0.0),
    "omega0_error_range": ("num", 2, [0.0, 0.0]),
    "error_model": ("text", None, "arm_lengths"),
    "faults": ("text", None, ""),
}
_CHOICES = {
    "field_model": tuple(FIELD_MODELS),
    "ellipsoid": ELLIPSOIDS,
    "anomaly_known": ("yes", "no"),
}
_NONNEGATIVE = (
    "anomaly_max", "bias_max", "scale_factor_std", "misalignment_std_rad", "noise_std",
    "quantization", "saturation", "omega0_error_range", "bias_instability", "bias_random_walk",
)


@dataclass
class Scenario:
    """A parsed scenario: the MJCF spec plus its ``gradnav/*`` parameters.

    Attributes
    ----------
    path : Path
        The MJCF file.
    params : dict
        Every name of the schema, with defaults filled in; numbers as floats or
        float arrays.
    spec : mujoco.MjSpec
        The loaded spec (the plugin configuration is filled by :meth:`compile`).
    instrument : Instrument or None
        The instrument file's newtonmeter set, when the scenario names one (its arms
        already placed in ``spec``).
    """

    path: Path
    params: dict[str, Any]
    spec: Any = field(repr=False)
    instrument: Instrument | None = None

    def __getitem__(self, name: str) -> Any:
        return self.params[name]

    @property
    def name(self) -> str:
        """The file's stem."""
        return self.path.stem


def _fail(path: Path, what: str, why: str) -> ScenarioError:
    return ScenarioError(f"{path}: {what}: {why}")


def _registries() -> dict[str, Registry]:
    """The scenario parameters that name a law, and the registry of each."""
    return {"motion": MOTIONS, "carriage": CARRIAGES, "controller": CONTROLLERS}


def _law(path: Path, raw: dict[str, Any], overrides: dict[str, Any], key: str,
         registry: Registry) -> type[MotionLaw] | type[Carriage]:
    """The law a scenario names in ``key`` (its default if the file has none)."""
    default = _SCHEMA[key][2]
    if key in overrides:
        elem, name = f"override {key!r}", overrides[key]
    else:
        elem = f'<text name="{PREFIX}{key}">'
        if key not in raw:
            if default is None:
                raise _fail(path, elem, "required but missing")
            raw[key] = ("text", default)
        kind, name = raw[key]
        if kind != "text":
            raise _fail(path, elem, "must be a <text>")
    try:
        law = registry.get(name)
    except InputError as exc:  # unknown (lists the registered laws) or unloadable
        raise _fail(path, elem, str(exc)) from None
    clash = sorted(set(law.PARAMS) & set(_SCHEMA))
    if clash:
        raise _fail(path, elem, f"{registry.kind} {name!r} redeclares the scenario "
                    f"parameter(s) {', '.join(clash)}")
    return law


def _law_schema(path: Path, raw: dict[str, Any], overrides: dict[str, Any]
                ) -> tuple[list[type], dict[str, tuple[str, int | None, Any]]]:
    """The scenario's laws and the schema they read: the table above plus theirs."""
    laws = [_law(path, raw, overrides, key, reg) for key, reg in _registries().items()]
    schema = dict(_SCHEMA)
    for law in laws:
        clash = sorted(set(law.PARAMS) & set(schema))
        if clash:
            raise _fail(path, "<custom>", f"laws {', '.join(x.__name__ for x in laws)} both "
                        f"declare {', '.join(clash)}")
        schema.update(law.PARAMS)
    return laws, schema


def _declared_by_another_law(key: str, laws: list[type]) -> bool:
    """Whether a registered law other than ``laws`` reads parameter ``key``."""
    for registry in _registries().values():
        for name in registry.names():
            try:
                other = registry.get(name)
            except InputError:  # a broken third-party law: it declares nothing here
                continue
            if other not in laws and key in other.PARAMS:
                return True
    return False


def value_count(name: str) -> int | None:
    """How many numbers parameter ``name`` takes (None: any, or not a number).

    Looks in the table above and in every registered motion law's parameters.
    """
    spec = _SCHEMA.get(name)
    if spec is None:
        for law_name in MOTIONS.names():
            try:
                spec = MOTIONS.get(law_name).PARAMS.get(name)
            except InputError:
                continue
            if spec is not None:
                break
    return spec[1] if spec is not None and spec[0] == "num" else None


def load(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        MJCF file.
    overrides : dict, optional
        Values replacing the file's ``gradnav/*`` entries (names without the prefix).

    Raises
    ------
    ScenarioError
        One line naming the file, the element and the reason.
    """
    path = Path(path)
    spec = _read_spec(path)
    raw: dict[str, Any] = {}
    for n in spec.numerics:
        if n.name.startswith(PREFIX):
            raw[n.name[len(PREFIX):]] = ("num", list(n.data))
    for t in spec.texts:
        if t.name.startswith(PREFIX):
            raw[t.name[len(PREFIX):]] = ("text", t.data.strip())
    laws, schema = _law_schema(path, raw, overrides or {})
    for key, value in (overrides or {}).items():
        if key not in schema:
            raise _fail(path, f"override {key!r}", "unknown parameter")
        kind = schema[key][0]
        if kind == "num":
            try:
                value = [float(v) for v in np.ravel(value)]
            except (TypeError, ValueError):
                raise _fail(path, f"override {key!r}", f"must be a number, got {value!r}") from None
        raw[key] = (kind, value)
    for key in list(raw):
        if key not in schema:
            if not _declared_by_another_law(key, laws):
                raise _fail(path, f"<custom> {PREFIX}{key}", "unknown parameter")
            del raw[key]
    params = {key: _value(path, raw, key, spec_) for key, spec_ in schema.items()}
    _check_params(path, params)
    _check_model(path, spec, params)
    return Scenario(path=path, params=params, spec=spec,
                    instrument=_instrument(path, spec, params,
                                           "instrument" in (overrides or {})))


def _read_spec(path: Path):
    """The MJCF spec of ``path`` (the plugin loaded first)."""
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    plugin.load()
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:  # MuJoCo's parser says what and where: keep it on one line
        why = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        raise ScenarioError(f"{path}: {why}") from None


def _value(path: Path, raw: dict[str, Any], key: str,
           spec: tuple[str, int | None, Any]) -> Any:
    """Parameter ``key``'s value: the file's (or an override's) checked, or its default."""
    kind, count, default = spec
    elem = f"<{'numeric' if kind == 'num' else 'text'} name=\"{PREFIX}{key}\">"
    if key not in raw:
        if default is None and key != "duration":
            raise _fail(path, elem, "required but missing")
        value = default
    else:
        got_kind, value = raw[key]
        if got_kind != kind:
            raise _fail(path, elem, f"must be a <{'numeric' if kind == 'num' else 'text'}>")
        if kind == "num":
            if count is not None and len(value) != count:
                raise _fail(path, elem, f"expected {count} values, got {len(value)}")
            if not np.all(np.isfinite(value)):
                raise _fail(path, elem, "values must be finite")
    if key in _CHOICES and value is not None and value not in _CHOICES[key]:
        raise _fail(path, elem, f"must be one of {', '.join(_CHOICES[key])}, got {value!r}")
    if key == "faults" and value:
        try:
            parse_faults(value)
        except InputError as exc:
            raise _fail(path, elem, str(exc)) from None
    if key == "error_model" and value not in ERROR_MODELS:
        raise _fail(path, elem, f"unknown error model {value!r}: registered are "
                    f"{', '.join(ERROR_MODELS.names())}")
    if kind == "num" and value is not None:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if key in _NONNEGATIVE and np.any(arr < 0):
            raise _fail(path, elem, "must not be negative")
        value = float(arr[0]) if count == 1 else arr
    return value


def _check_params(path: Path, params: dict[str, Any]) -> None:
    """The checks that involve more than one parameter, or a range."""
    if not -90.0 < params["latitude_deg"] < 90.0:
        raise _fail(path, f'<numeric name="{PREFIX}latitude_deg">',
                    f"must be in (-90, 90) degrees, got {params['latitude_deg']:g}")
    lo, hi = params["omega0_error_range"]
    if lo > hi:
        raise _fail(path, f'<numeric name="{PREFIX}omega0_error_range">', "lo must not exceed hi")
    if params["sample_step"] <= 0:
        raise _fail(path, f'<numeric name="{PREFIX}sample_step">', "must be positive")
    if params["initial_euler_seq"] and len(params["initial_euler_seq"]) != len(
        params["initial_euler_deg"]
    ):
        raise _fail(
            path, f'<numeric name="{PREFIX}initial_euler_deg">',
            f"needs one angle per axis of initial_euler_seq {params['initial_euler_seq']!r}",
        )
    if len(params["hint_heading_error_deg"]) > 1:
        raise _fail(path, f'<numeric name="{PREFIX}hint_heading_error_deg">',
                    "expected at most 1 value")


def _check_model(path: Path, spec, params: dict[str, Any]) -> None:
    """The MJCF's sites, sensors, plugin instance and joints."""
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    names = [s.name for s in spec.sites]
    for site in SITES:
        if site not in names:
            raise _fail(path, f'<site name="{site}">', "required newtonmeter site is missing")
    plugged = {
        s.objname for s in spec.sensors
        if s.type == mujoco.mjtSensor.mjSENS_PLUGIN
    }
    for site in SITES:
        if site not in plugged:
            raise _fail(path, f'<sensor><plugin objname="{site}">', "missing gradfield sensor")
    if len([p for p in spec.plugins if p.plugin_name == plugin.PLUGIN_NAME]) != 1:
        raise _fail(path, "<extension><plugin>", f"needs exactly one {plugin.PLUGIN_NAME} instance")
    kinds = [j.type for j in spec.joints]
    balls = kinds.count(mujoco.mjtJoint.mjJNT_BALL)
    slides = kinds.count(mujoco.mjtJoint.mjJNT_SLIDE)
    if balls != 1 or balls + slides != len(kinds):
        raise _fail(path, "<joint>", "the model must have exactly one ball joint (the pivot) "
                    "and no other joints than a carriage's three slides")
    moving = CARRIAGES.get(params["carriage"]).moves
    if slides != (3 if moving else 0):
        raise _fail(path, "<joint>", f"carriage {params['carriage']!r} needs "
                    f"{'three slide joints (the carriage)' if moving else 'no slide joint'}, "
                    f"the model has {slides}")


def _instrument(path: Path, spec, params: dict[str, Any],
                overridden: bool = False) -> Instrument | None:
    """The instrument file the scenario names (None: none), its arms placed in ``spec``.

    A name in the file is relative to the file's folder; one given as an override (the
    command line's ``--instrument``, a campaign's ``--vary``) to the working directory.
    """
    name = params["instrument"]
    if not name:
        return None
    elem = ("override 'instrument'" if overridden
            else f'<text name="{PREFIX}instrument">')
    file = Path(name).expanduser().resolve() if overridden else instrument_file(path, name)
    try:
        inst = Instrument.load(file)
    except ScenarioError as exc:
        raise _fail(path, elem, str(exc)) from None
    if inst.arms is not None:
        sites = {s.name: s for s in spec.sites}
        base = np.asarray(sites[SITES[0]].pos, dtype=float)
        for i, site in enumerate(SITES[1:]):
            sites[site].pos = base + inst.arms[i] * np.eye(3)[i]
    return inst
