"""The navigator's configuration: what it is told (``nav.toml``), never the truth.

Every field of :class:`NavConfig` is declared once, with its ``nav.toml`` table and key,
its default and its check (:func:`_entry`); reading (:meth:`NavConfig.from_dict`,
:meth:`NavConfig.from_toml`), writing (:meth:`NavConfig.to_dict`,
:meth:`NavConfig.to_toml`) and :meth:`NavConfig.replace` all follow that one table. An
unknown table or key is an error, as is a missing field without a default. The layout,
with the defaults (``[estimate]`` entries default to the paper's §7 choices):

"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from gradnav.earth import ELLIPSOIDS, MODELS, earth_rate_j, normal_tensor
from gradnav.exceptions import ConfigError
from gradnav.model.calibfile import CalibrationFile
from gradnav.model.errormodels import ERROR_MODELS, Calibrated, ErrorModel, error_model
from gradnav.model.kinematics import VARIANTS

FIELD_MODELS = tuple(MODELS)
DEFAULT_SEGMENTS = (10.0, 40.0, 125.0)


class _Bad(Exception):
    """A check's complaint; :meth:`NavConfig.from_dict` adds the file, table and key."""


Check = Callable[[Any], Any]


def _number(positive: bool = False, within: tuple[float, float] | None = None) -> Check:
    def check(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise _Bad(f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise _Bad(f"must be positive, got {v!r}")
        if within is not None and not within[0] < v < within[1]:
            raise _Bad(f"must be in ({within[0]:g}, {within[1]:g}), got {v}")
        return float(v)
    return check


def _array(shape: tuple[int, ...], extra: Check | None = None) -> Check:
    def check(v: Any) -> NDArray[np.float64]:
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise _Bad(f"must be numbers, got {v!r}") from None
        if a.shape != shape:
            raise _Bad(f"must be numbers of shape {shape}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise _Bad(f"must be finite numbers, got {a[tuple(bad)]} at index "
                       f"{', '.join(map(str, bad))}")
        return extra(a) if extra is not None else a
    return check


def _choice(options: tuple | Callable[[], list]) -> Check:
    def check(v: Any) -> Any:
        known = options() if callable(options) else options
        if isinstance(v, bool) or v not in known:
            raise _Bad(f"must be one of {', '.join(map(repr, known))}, got {v!r}")
        return known[list(known).index(v)]  # 6.0 -> 6
    return check


def _flag(v: Any) -> bool:
    if not isinstance(v, bool):
        raise _Bad(f"must be true or false, got {v!r}")
    return v


def _positive_arms(a: NDArray) -> NDArray:
    if np.any(a <= 0):
        raise _Bad(f"must be positive lengths, got {a.tolist()}")
    return a


def _anomaly(u: NDArray) -> NDArray:
    scale = max(np.abs(u).max(), 1e-300)
    if np.abs(u - u.T).max() > 1e-9 * scale or abs(np.trace(u)) > 1e-9 * scale:
        raise _Bad("the anomaly must be symmetric with trace 0")
    return u


def _rotation(m: NDArray) -> NDArray:
    if np.abs(m.T @ m - np.eye(3)).max() > 1e-3:
        raise _Bad("must be a rotation matrix")
    return m


def _times(v: Any) -> tuple[float, ...]:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise _Bad(f"must be a list of times, got {v!r}") from None
    if a.ndim != 1 or len(a) == 0 or np.any(np.diff(a) <= 0) or a[0] <= 0:
        raise _Bad(f"must be increasing positive times, got {v!r}")
    return tuple(float(x) for x in a)


def _path(v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise _Bad(f"must be a file name, got {v!r}")
    return v


def _registered_model(v: Any) -> str:
    if not isinstance(v, str) or v not in ERROR_MODELS:
        raise _Bad(f"unknown error model {v!r}: registered are "
                   + ", ".join(ERROR_MODELS.names()))
    return v


def _entry(section: str, check: Check, doc: str, default: Any = MISSING,
           key: str | None = None) -> Any:
    """A field of :class:`NavConfig` read from ``[section] key`` (default: its name).

    A field whose default is None is optional and written only when set.
    """
    meta = {"section": section, "key": key, "check": check, "doc": doc}
    return field(default=default, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class NavConfig:
    """Everything the navigator is told: one attribute per ``nav.toml`` entry (module doc).

    Build it with :meth:`from_toml` or :meth:`from_dict` (validated); the constructor
    takes the fields as keywords and checks nothing.
    """

    latitude_deg: float = _entry("position", _number(within=(-90.0, 90.0)), "deg")
    height_m: float = _entry("position", _number(), "m")
    ellipsoid: str = _entry("position", _choice(ELLIPSOIDS), " | ".join(ELLIPSOIDS), "GRS80")
    field_model: str = _entry(
        "field", _choice(FIELD_MODELS),
        '"paper": formula (7.1) | "ellipsoid": the exact normal field (gradnav.earth)',
        "paper", key="model")
    U: NDArray[np.float64] | None = _entry(
        "field", _array((3, 3), _anomaly), "3x3, s^-2, only when known: a map", None)
    anomaly_sigma: float = _entry(
        "field", _number(within=(-1e-30, 1e-6)),
        "s^-2, 1 sigma of an off-diagonal entry of U not known (or of the map's error)",
        0.0)
    deflection_sigma_arcsec: float = _entry(
        "field", _number(within=(-1e-30, 3600.0)),
        "arcsec, 1 sigma of each component of the deflection of the vertical not known",
        0.0)
    arms_m: NDArray[np.float64] = _entry("sensors", _array((3,), _positive_arms),
                                         "rho*, 3 values, m")
    sample_step_s: float = _entry("sensors", _number(positive=True), "s")
    t0_s: float = _entry("prior", _number(), "s", 0.0)
    omega0: NDArray[np.float64] = _entry("prior", _array((3,)),
                                         "omega*(t0), 3 values, s^-1, body axes")
    error_model: str = _entry("estimate", _registered_model,
                              "a registered error model (gradnav.error_models)",
                              "arm_lengths")
    budget_scale: float = _entry(
        "estimate", _number(positive=True),
        "the error model's a priori budget as a multiple of its own (a better-calibrated "
        "instrument: below 1)", 1.0)
    calibration: str | None = _entry(
        "estimate", _path,
        "a calibration file (gradnav calibrate), relative to this file: the error model's "
        "coefficients as measured, their covariance its prior", None)
    extra_unknowns: bool = _entry("estimate", _flag, "k2, k3 absorb an unknown anomaly",
                                  False)
    invariants_use_anomaly: bool = _entry(
        "estimate", _flag, "match against T_J° + U when U is given", True)
    quadrature_order: int = _entry("estimate", _choice((6, 8)), "6 | 8", 6)
    kinematics_order: int = _entry("estimate", _choice((6, 8)), "6 | 8", 6)
    kinematics_variant: str = _entry("estimate", _choice(VARIANTS), " | ".join(VARIANTS),
                                     "panov")
    epoch_step_s: float = _entry("estimate", _number(positive=True), "s", 0.12)
    estimation_s: float = _entry("estimate", _number(positive=True), "s", 125.0)
    averaging_s: float = _entry("estimate", _number(positive=True), "s", 15.0)
    segments_s: tuple[float, ...] = _entry(
        "estimate", _times, "end times of the paper scheme's segments, s after t0",
        DEFAULT_SEGMENTS)
    max_condition: float = _entry("estimate", _number(positive=True), "", 1e6)
    complete_linearization: bool = _entry(
        "estimate", _flag, "the piecewise scheme keeps the tr(T*) tr(dT) term (4.2) drops",
        True)
    accumulate_segments: bool = _entry(
        "estimate", _flag, "the piecewise scheme carries earlier segments' normal equations",
        False)
    hint_mat_je: NDArray[np.float64] | None = _entry(
        "estimate", _array((3, 3), _rotation), "3x3, optional branch hint", None)
    source: str = field(default="<config>", compare=False)

    @property
    def latitude(self) -> float:
        """Rad."""
        return float(np.radians(self.latitude_deg))

    @property
    def t_normal(self) -> NDArray[np.float64]:
        """The navigator's normal tensor T_J° (:attr:`field_model`), ENU, s^-2."""
        return normal_tensor(self.latitude, self.height_m, self.field_model, self.ellipsoid)

    @property
    def t_j(self) -> NDArray[np.float64]:
        """T_J° + U (U if known), for the attitude step."""
        return self.t_normal + (self.U if self.U is not None else 0.0)

    @property
    def t_j_invariants(self) -> NDArray[np.float64]:
        """The tensor whose invariants are matched (4.2)."""
        return self.t_j if self.invariants_use_anomaly else self.t_normal

    def build_error_model(self) -> ErrorModel:
        """The told error model, its budget scaled by :attr:`budget_scale`.

        With :attr:`calibration`, the model wrapped in its calibration
        (:class:`gradnav.model.errormodels.Calibrated`): ``budget_scale`` then scales the
        calibration's covariance.

        Raises
        ------
        ConfigError
            For a ``budget_scale`` on a model that has no budget to scale, or a
            calibration file that is missing, malformed, or of another model or arms.
        """
        if self.calibration is not None:
            return self._calibrated_model()
        try:
            return error_model(self.error_model, self.arms_m, self.budget_scale)
        except ValueError as exc:
            raise ConfigError(f"{self.source}: [estimate] budget_scale: {exc}") from None

    def _calibrated_model(self) -> Calibrated:
        """The error model wrapped in :attr:`calibration`'s file (same model, same arms)."""
        where = f"{self.source}: [estimate] calibration: {self.calibration_path()}"
        cal = CalibrationFile.load(self.calibration_path(), where)
        if cal.error_model != self.error_model:
            raise ConfigError(f"{where}: calibrates error model {cal.error_model!r}, "
                              f"nav.toml's is {self.error_model!r}")
        if np.abs(cal.arms_m - self.arms_m).max() > 1e-9:
            raise ConfigError(f"{where}: calibrated at told arms {cal.arms_m.tolist()} m, "
                              f"nav.toml's are {np.asarray(self.arms_m).tolist()}: another "
                              "instrument, or other nominal arms")
        try:
            model = Calibrated(error_model(self.error_model, self.arms_m), cal.mean,
                               cal.covariance)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        model.budget_scale = float(self.budget_scale)
        return model

    def calibration_path(self) -> Path:
        """:attr:`calibration` as a path: relative to this nav.toml's folder (if a file)."""
        p = Path(str(self.calibration)).expanduser()
        if p.is_absolute():
            return p
        src = Path(self.source)
        return (src.parent if src.is_file() else Path.cwd()) / p

    @property
    def earth_rate(self) -> NDArray[np.float64]:
        """u_J, rad/s."""
        return earth_rate_j(self.latitude, self.ellipsoid)

    # -- reading and writing -------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict, source: str = "<config>") -> NavConfig:
        """Build and validate a config from TOML-shaped tables (``{"position": {...}}``).

        Raises
        ------
        ConfigError
            Naming ``source`` and the offending ``[table] key``: an unknown table or key,
            a missing entry without a default, or an invalid value.
        """
        layout = _layout()
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: must be a table of tables")
        for name, sec in data.items():
            if name not in layout:
                raise ConfigError(f"{source}: [{name}]: unknown table (known: "
                                  f"{', '.join(layout)})")
            if not isinstance(sec, dict):
                raise ConfigError(f"{source}: [{name}]: must be a table")
            for key in sec:
                if key not in layout[name]:
                    raise ConfigError(f"{source}: [{name}] {key}: unknown key")
        values: dict[str, Any] = {}
        for name, entries in layout.items():
            sec = data.get(name, {})
            for key, f in entries.items():
                where = f"{source}: [{name}] {key}"
                if key not in sec:
                    if f.default is MISSING:
                        raise ConfigError(f"{where}: missing")
                    values[f.name] = f.default
                    continue
                try:
                    values[f.name] = f.metadata["check"](sec[key])
                except _Bad as exc:
                    raise ConfigError(f"{where}: {exc}") from None
        cfg = cls(**values, source=source)
        if cfg.budget_scale != 1.0 or cfg.calibration is not None:
            cfg.build_error_model()  # refused here: a scale on a model with no budget, a
            # calibration file that cannot be read or is of another model
        return cfg

    @classmethod
    def from_toml(cls, src: str | Path, source: str | None = None) -> NavConfig:
        """Read ``nav.toml``: a :class:`~pathlib.Path` is a file, a ``str`` its text.

        Parameters
        ----------
        src : Path or str
            The file, or the TOML text itself.
        source : str, optional
            What messages name (default: the path, or ``<toml>`` for text).

        Raises
        ------
        ConfigError
            If the file is missing, not TOML, or an entry is unknown, missing or invalid.
        """
        if isinstance(src, Path):
            source = source or str(src)
            try:
                text = src.read_bytes().decode("utf-8")
            except OSError as exc:
                raise ConfigError(f"{source}: cannot read: {exc.strerror or exc}") from None
            except UnicodeDecodeError as exc:
                raise ConfigError(f"{source}: not a text file (byte {exc.start} is not "
                                  "UTF-8): is it nav.toml?") from None
        else:
            text, source = src, source or "<toml>"
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: not valid TOML: {exc}") from None
        return cls.from_dict(data, source)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The TOML-shaped tables with every entry, read back equal by :meth:`from_dict`.

        Plain lists and floats; unset optional entries (None) are left out.
        """
        return _sections({f.name: getattr(self, f.name) for f in fields(self)})

    def to_toml(self) -> str:
        """The ``nav.toml`` text of :meth:`to_dict`."""
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes: Any) -> NavConfig:
        """A copy with some fields changed (validated again).

        Raises
        ------
        TypeError
            For a name that is not a field.
        ConfigError
            For an invalid value.
        """
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise TypeError(f"NavConfig has no field {', '.join(bad)}")
        values = {f.name: getattr(self, f.name) for f in fields(self)} | changes
        return NavConfig.from_dict(_sections(values), self.source)


def _layout() -> dict[str, dict[str, Any]]:
    """``{table: {key: dataclass field}}`` in declaration order."""
    out: dict[str, dict[str, Any]] = {}
    for f in fields(NavConfig):
        if "section" in f.metadata:
            out.setdefault(f.metadata["section"], {})[f.metadata["key"] or f.name] = f
    return out


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray | tuple | list):
        return np.asarray(v).tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _sections(values: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name, entries in _layout().items():
        sec = out.setdefault(name, {})
        for key, f in entries.items():
            if values.get(f.name) is not None:
                sec[key] = _plain(values[f.name])
    return out


def from_dict(data: dict, source: str = "<config>") -> NavConfig:
    """:meth:`NavConfig.from_dict`."""
    return NavConfig.from_dict(data, source)


def load(path: str | Path) -> NavConfig:
    """Read the file ``nav.toml`` (:meth:`NavConfig.from_toml` of a path)."""
    return NavConfig.from_toml(Path(path))


def phases_for(duration_s: float) -> dict[str, Any]:
    """``[estimate]`` phase settings for a record of ``duration_s`` seconds.

    The paper's phases (estimation to 125 s with segments ending at 10, 40 and 125 s,
    then 15 s of attitude averaging) need 140 s; a shorter record gets the same
    proportions (estimation 80 %, averaging 15 % of the record), and a longer one the
    paper's own. Empty for records of 140 s or more (the defaults apply).
    """
    if duration_s >= 140.0:
        return {}
    est = 0.8 * duration_s
    return {
        "estimation_s": est,
        "averaging_s": 0.15 * duration_s,
        "segments_s": [est * s / DEFAULT_SEGMENTS[-1] for s in DEFAULT_SEGMENTS],
    }


def _layout_doc() -> str:
    lines = []
    for name, entries in _layout().items():
        lines.append(f"    [{name}]")
        for key, f in entries.items():
            d = "" if f.default is MISSING or f.default is None else (
                f" = {json.dumps(_plain(f.default))}")
            doc = f.metadata["doc"]
            lines.append(f"        {key}{d}" + (f"  ({doc})" if doc else ""))
    return "::\n\n" + "\n".join(lines) + "\n"


__doc__ = (__doc__ or "") + _layout_doc()
