"""The navigator's configuration: what it is told (``nav.toml``), never the truth.

Sections and fields (``[estimate]`` entries other than ``error_model`` are optional and
default to the paper's §7 choices)::

    [position]  latitude_deg, height_m, ellipsoid ("GRS80" | "WGS84")
    [field]     model ("paper": formula (7.1)), U (3x3, s^-2, only when known: a map)
    [sensors]   arms_m (rho*, 3 values, m), sample_step_s
    [prior]     t0_s, omega0 (omega*(t0), 3 values, s^-1, body axes)
    [estimate]  error_model ("arm_lengths" | "biases"), extra_unknowns (false),
                invariants_use_anomaly (true: match against T_J° + U when U is given),
                quadrature_order (6 | 8), kinematics_order (6 | 8),
                kinematics_variant ("panov" | "taylor" | "increments"),
                epoch_step_s (0.12), estimation_s (125), averaging_s (15),
                segments_s (end times of the paper scheme's segments, s after t0),
                max_condition (1e6), complete_linearization (true: the piecewise
                scheme keeps the tr(T*) tr(dT) term that (4.2) drops),
                hint_mat_je (3x3, optional branch hint)
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .earth import ELLIPSOIDS, earth_rate_j, normal_tensor_71
from .errormodels import MODELS as ERROR_MODELS
from .exceptions import ConfigError
from .kinematics import VARIANTS

FIELD_MODELS = ("paper",)
DEFAULT_SEGMENTS = (10.0, 40.0, 125.0)


@dataclass(frozen=True)
class NavConfig:
    """Everything the navigator is told. See the module docstring for the fields."""

    latitude_deg: float
    height_m: float
    arms_m: NDArray[np.float64]
    sample_step_s: float
    omega0: NDArray[np.float64]
    t0_s: float = 0.0
    ellipsoid: str = "GRS80"
    field_model: str = "paper"
    U: NDArray[np.float64] | None = None
    error_model: str = "arm_lengths"
    extra_unknowns: bool = False
    invariants_use_anomaly: bool = True
    quadrature_order: int = 6
    kinematics_order: int = 6
    kinematics_variant: str = "panov"
    epoch_step_s: float = 0.12
    estimation_s: float = 125.0
    averaging_s: float = 15.0
    segments_s: tuple[float, ...] = DEFAULT_SEGMENTS
    max_condition: float = 1e6
    complete_linearization: bool = True
    hint_mat_je: NDArray[np.float64] | None = None
    source: str = field(default="<config>", compare=False)

    @property
    def latitude(self) -> float:
        """Rad."""
        return float(np.radians(self.latitude_deg))

    @property
    def t_normal(self) -> NDArray[np.float64]:
        """The navigator's normal tensor T_J° (7.1), ENU, s^-2."""
        return normal_tensor_71(self.latitude, self.height_m, self.ellipsoid)

    @property
    def t_j(self) -> NDArray[np.float64]:
        """T_J° + U (U if known), for the attitude step."""
        return self.t_normal + (self.U if self.U is not None else 0.0)

    @property
    def t_j_invariants(self) -> NDArray[np.float64]:
        """The tensor whose invariants are matched (4.2)."""
        return self.t_j if self.invariants_use_anomaly else self.t_normal

    @property
    def earth_rate(self) -> NDArray[np.float64]:
        """u_J, rad/s."""
        return earth_rate_j(self.latitude, self.ellipsoid)

    def replace(self, **changes: Any) -> NavConfig:
        """A copy with some fields changed (validated again)."""
        from dataclasses import asdict

        d = {k: v for k, v in asdict(self).items()}
        d.update(changes)
        return from_dict(_to_sections(d), self.source)


def _to_sections(d: dict) -> dict:
    est = {k: d[k] for k in (
        "error_model", "extra_unknowns", "invariants_use_anomaly", "quadrature_order",
        "kinematics_order", "kinematics_variant", "epoch_step_s", "estimation_s",
        "averaging_s", "segments_s", "max_condition", "complete_linearization")}
    if d.get("hint_mat_je") is not None:
        est["hint_mat_je"] = np.asarray(d["hint_mat_je"]).tolist()
    fld: dict[str, Any] = {"model": d["field_model"]}
    if d.get("U") is not None:
        fld["U"] = np.asarray(d["U"]).tolist()
    return {
        "position": {"latitude_deg": d["latitude_deg"], "height_m": d["height_m"],
                     "ellipsoid": d["ellipsoid"]},
        "field": fld,
        "sensors": {"arms_m": list(np.asarray(d["arms_m"], float)),
                    "sample_step_s": d["sample_step_s"]},
        "prior": {"t0_s": d["t0_s"], "omega0": list(np.asarray(d["omega0"], float))},
        "estimate": est,
    }


class _Reader:
    def __init__(self, data: dict, source: str) -> None:
        self.data, self.source = data, source

    def fail(self, where: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.source}: {where}: {msg}")

    def get(self, section: str, key: str, default: Any = ...) -> Any:
        sec = self.data.get(section, {})
        if not isinstance(sec, dict):
            raise self.fail(f"[{section}]", "must be a table")
        if key not in sec:
            if default is ...:
                raise self.fail(f"[{section}] {key}", "missing")
            return default
        return sec[key]

    def number(self, section: str, key: str, default: Any = ..., positive: bool = False):
        v = self.get(section, key, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.fail(f"[{section}] {key}", f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(f"[{section}] {key}", f"must be positive, got {v!r}")
        return float(v)

    def array(self, section: str, key: str, shape: tuple, default: Any = ...):
        v = self.get(section, key, default)
        if v is None:
            return None
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(f"[{section}] {key}", f"must be numbers, got {v!r}") from None
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise self.fail(f"[{section}] {key}", f"must be finite numbers of shape {shape}, "
                                                  f"got shape {a.shape}")
        return a

    def choice(self, section: str, key: str, options: tuple, default: Any = ...):
        v = self.get(section, key, default)
        if v not in options:
            raise self.fail(f"[{section}] {key}",
                            f"must be one of {', '.join(map(repr, options))}, got {v!r}")
        return v

    def flag(self, section: str, key: str, default: bool) -> bool:
        v = self.get(section, key, default)
        if not isinstance(v, bool):
            raise self.fail(f"[{section}] {key}", f"must be true or false, got {v!r}")
        return v


def from_dict(data: dict, source: str = "<config>") -> NavConfig:
    """Build and validate a :class:`NavConfig` from TOML-shaped sections.

    Raises
    ------
    ConfigError
        Naming ``source`` and the offending ``[section] field``.
    """
    r = _Reader(data, source)
    lat = r.number("position", "latitude_deg")
    if not -90 < lat < 90:
        raise r.fail("[position] latitude_deg", f"must be in (-90, 90), got {lat}")
    arms = r.array("sensors", "arms_m", (3,))
    if np.any(arms <= 0):
        raise r.fail("[sensors] arms_m", f"must be positive lengths, got {arms.tolist()}")
    u = r.array("field", "U", (3, 3), None)
    if u is not None:
        scale = max(np.abs(u).max(), 1e-300)
        if np.abs(u - u.T).max() > 1e-9 * scale or abs(np.trace(u)) > 1e-9 * scale:
            raise r.fail("[field] U", "the anomaly must be symmetric with trace 0")
    order_q = int(r.choice("estimate", "quadrature_order", (6, 8), 6))
    order_k = int(r.choice("estimate", "kinematics_order", (6, 8), 6))
    segs = r.get("estimate", "segments_s", list(DEFAULT_SEGMENTS))
    try:
        segs_a = np.asarray(segs, dtype=float)
    except (TypeError, ValueError):
        raise r.fail("[estimate] segments_s", f"must be a list of times, got {segs!r}") from None
    if segs_a.ndim != 1 or len(segs_a) == 0 or np.any(np.diff(segs_a) <= 0) or segs_a[0] <= 0:
        raise r.fail("[estimate] segments_s", f"must be increasing positive times, got {segs!r}")
    hint = r.array("estimate", "hint_mat_je", (3, 3), None)
    if hint is not None and np.abs(hint.T @ hint - np.eye(3)).max() > 1e-3:
        raise r.fail("[estimate] hint_mat_je", "must be a rotation matrix")
    return NavConfig(
        latitude_deg=lat,
        height_m=r.number("position", "height_m"),
        ellipsoid=r.choice("position", "ellipsoid", ELLIPSOIDS, "GRS80"),
        field_model=r.choice("field", "model", FIELD_MODELS, "paper"),
        U=u,
        arms_m=arms,
        sample_step_s=r.number("sensors", "sample_step_s", positive=True),
        t0_s=r.number("prior", "t0_s", 0.0),
        omega0=r.array("prior", "omega0", (3,)),
        error_model=r.choice("estimate", "error_model", ERROR_MODELS, "arm_lengths"),
        extra_unknowns=r.flag("estimate", "extra_unknowns", False),
        invariants_use_anomaly=r.flag("estimate", "invariants_use_anomaly", True),
        quadrature_order=order_q,
        kinematics_order=order_k,
        kinematics_variant=r.choice("estimate", "kinematics_variant", VARIANTS, "panov"),
        epoch_step_s=r.number("estimate", "epoch_step_s", 0.12, positive=True),
        estimation_s=r.number("estimate", "estimation_s", 125.0, positive=True),
        averaging_s=r.number("estimate", "averaging_s", 15.0, positive=True),
        segments_s=tuple(float(x) for x in segs_a),
        max_condition=r.number("estimate", "max_condition", 1e6, positive=True),
        complete_linearization=r.flag("estimate", "complete_linearization", True),
        hint_mat_je=hint,
        source=source,
    )


def load(path: str | Path) -> NavConfig:
    """Read ``nav.toml``.

    Raises
    ------
    ConfigError
        If the file is missing, not TOML, or a field is missing or invalid.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return from_dict(data, str(p))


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
