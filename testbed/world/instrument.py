"""The instrument apart from the world: one newtonmeter set as a file of its own.

A scenario's sensor errors are, by default, drawn from its seed
(:meth:`testbed.world.sensor_models.SensorErrors.draw`); an *instrument file* fixes them
instead, so that the same newtonmeter set can be calibrated in one scenario and flown
in another. A scenario names one in ``<text name="gradnav/instrument" data="FILE"/>``
(relative to the scenario's folder; ``testbed simulate --instrument FILE`` and
``testbed campaign --vary instrument=FILE`` set it too), and ``testbed simulate``
writes the instrument of every run, drawn or named, to ``DIR/instrument.toml``.

The file (TOML, SI units, newtonmeters nm0..nm3 in rows, axes x, y, z in columns)::

    [newtonmeters]
    bias = [[...], [...], [...], [...]]            # (4, 3) m/s^2
    scale_factor = [[...], ...]                    # (4, 3)
    misalignment_rad = [[...], ...]                # (4, 3) rotation vectors of the axes
    noise_std = 1e-10                              # white noise per sample, m/s^2
    quantization = 0.0                             # LSB, m/s^2 (0: none)
    saturation = 0.0                               # range, m/s^2 (0: none)
    bias_instability = 0.0                         # B, m/s^2 (flicker: ADEV 0.664 B)
    bias_random_walk = 0.0                         # K, m/s^2/sqrt(s)

    [arms]
    true_m = [1.0, 1.0, 1.0]       # rho_i: nm_i sits at nm0 + rho_i e_i (optional)
    told_error_m = [1e-3, 1e-3, 1e-3]   # rho* - rho: the nominal arms' error

With ``true_m`` the scenario's sites nm1..nm3 are placed at nm0's position plus the arms
(nm0 stays where the scenario mounts it); without it they stay where the scenario puts
them. ``told_error_m`` replaces the scenario's ``arm_error_m``. The noise, drift and
every other random draw of a run still come from its seed.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from gradnav.exceptions import ScenarioError
from testbed.world.sensor_models import SensorErrors

INSTRUMENT = "instrument.toml"
"""The instrument file ``testbed simulate`` writes beside a run."""

_ERRORS = {"bias": (4, 3), "scale_factor": (4, 3), "misalignment_rad": (4, 3)}
_LEVELS = ("noise_std", "quantization", "saturation", "bias_instability", "bias_random_walk")
_ARMS = {"true_m": (3,), "told_error_m": (3,)}


@dataclass(frozen=True)
class Instrument:
    """One newtonmeter set (module docstring).

    Attributes
    ----------
    errors : SensorErrors
        Its biases, scale factors, misalignments, noise, quantization, range and drift.
    arms : ndarray, shape (3,), or None
        The true arms rho, m (None: the scenario's sites).
    arm_error : ndarray, shape (3,)
        What the navigator is told wrong, rho* - rho, m.
    source : str
        Where it was read from, for messages.
    """

    errors: SensorErrors
    arms: NDArray[np.float64] | None
    arm_error: NDArray[np.float64]
    source: str = "<instrument>"

    def to_dict(self) -> dict[str, Any]:
        """The TOML tables (plain lists and floats), read back equal by :meth:`from_dict`."""
        e = self.errors
        nm: dict[str, Any] = {"bias": e.bias.tolist(), "scale_factor": e.scale.tolist(),
                              "misalignment_rad": e.misalignment.tolist()}
        nm.update({k: float(getattr(e, k)) for k in _LEVELS})
        arms: dict[str, Any] = {"told_error_m": np.asarray(self.arm_error).tolist()}
        if self.arms is not None:
            arms["true_m"] = np.asarray(self.arms).tolist()
        return {"newtonmeters": nm, "arms": arms}

    def save(self, path: str | Path, head: str = "") -> Path:
        """Write the file (``head``: comment lines first, each without its ``#``)."""
        p = Path(path)
        text = "".join(f"# {line}\n" for line in head.splitlines())
        p.write_text(text + tomli_w.dumps(self.to_dict()))
        return p

    @classmethod
    def from_dict(cls, data: Any, source: str = "<instrument>") -> Instrument:
        """Build and check an instrument from its TOML tables.

        Raises
        ------
        ScenarioError
            Naming ``source`` and the ``[table] key``: an unknown table or key, a
            missing entry, a wrong shape, a value not finite or a negative level.
        """
        def fail(where: str, why: str) -> ScenarioError:
            return ScenarioError(f"{source}: {where}: {why}")

        if not isinstance(data, dict):
            raise fail("file", "must be a table of tables")
        known = {"newtonmeters": set(_ERRORS) | set(_LEVELS), "arms": set(_ARMS)}
        for name, table in data.items():
            if name not in known:
                raise fail(f"[{name}]", f"unknown table (known: {', '.join(known)})")
            if not isinstance(table, dict):
                raise fail(f"[{name}]", "must be a table")
            for key in table:
                if key not in known[name]:
                    raise fail(f"[{name}] {key}", "unknown key")
        nm, arms = data.get("newtonmeters", {}), data.get("arms", {})

        def array(table: dict, name: str, key: str, shape: tuple, required: bool):
            if key not in table:
                if required:
                    raise fail(f"[{name}] {key}", "missing")
                return None
            try:
                a = np.asarray(table[key], dtype=float)
            except (TypeError, ValueError):
                raise fail(f"[{name}] {key}", f"must be numbers, got {table[key]!r}") from None
            if a.shape != shape:
                raise fail(f"[{name}] {key}", f"must have shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise fail(f"[{name}] {key}", "must be finite")
            return a

        err = {k: array(nm, "newtonmeters", k, shape, True) for k, shape in _ERRORS.items()}
        levels = {}
        for key in _LEVELS:
            v = nm.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or v < 0:
                raise fail(f"[newtonmeters] {key}", f"must be a finite number >= 0, got {v!r}")
            levels[key] = float(v)
        true_m = array(arms, "arms", "true_m", (3,), False)
        if true_m is not None and np.any(true_m <= 0):
            raise fail("[arms] true_m", f"must be positive lengths, got {true_m.tolist()}")
        told = array(arms, "arms", "told_error_m", (3,), False)
        errors = SensorErrors(bias=err["bias"], scale=err["scale_factor"],
                              misalignment=err["misalignment_rad"], **levels)
        return cls(errors, true_m, np.zeros(3) if told is None else told, source)

    @classmethod
    def load(cls, path: str | Path, source: str | None = None) -> Instrument:
        """Read an instrument file.

        Raises
        ------
        ScenarioError
            If the file is missing, not TOML or malformed (:meth:`from_dict`), naming it.
        """
        p = Path(path)
        where = source or str(p)
        try:
            data = tomllib.loads(p.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            raise ScenarioError(f"{where}: no such instrument file") from None
        except OSError as exc:
            raise ScenarioError(f"{where}: cannot read: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{where}: not a text file (byte {exc.start} is not "
                                "UTF-8): is it an instrument file?") from None
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
        return cls.from_dict(data, where)


def drawn(params: dict[str, Any], seed: int, arms: NDArray[np.float64]) -> Instrument:
    """The instrument a scenario draws from its seed (the scenario's error parameters)."""
    p = params
    errs = SensorErrors.draw(
        seed,
        bias_max=p["bias_max"],
        scale_factor_std=p["scale_factor_std"],
        misalignment_std=p["misalignment_std_rad"],
        noise_std=p["noise_std"],
        quantization=p["quantization"],
        saturation=p["saturation"],
        bias_instability=p["bias_instability"],
        bias_random_walk=p["bias_random_walk"],
    )
    return Instrument(errs, np.asarray(arms, dtype=float).copy(),
                      np.asarray(p["arm_error_m"], dtype=float), "<drawn>")


def resolve(scenario_path: Path, name: str) -> Path:
    """An instrument file named by a scenario: relative to the scenario's folder."""
    p = Path(name).expanduser()
    return p if p.is_absolute() else scenario_path.parent / p
