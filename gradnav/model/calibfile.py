"""A calibration file: the error model's coefficients as measured, and their covariance.

``gradnav calibrate`` (:func:`gradnav.estimation.calibrate.calibrate`) writes one;
``nav.toml``'s ``[estimate] calibration`` reads it, and the navigator's error model is
then :class:`gradnav.model.errormodels.Calibrated`: the readings corrected by the mean,
the covariance the coefficients' prior.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from gradnav.exceptions import ConfigError


@dataclass
class CalibrationFile:
    """A calibration: the error model's coefficients as measured, and their covariance.

    Attributes
    ----------
    error_model : str
        The registered model calibrated (``[estimate] error_model``).
    arms_m : ndarray, shape (3,)
        The told arms rho* the coefficients refer to, m.
    labels : list of str
        The coefficients' names.
    mean : ndarray, shape (m,)
    covariance : ndarray, shape (m, m)
    info : dict
        How it was made: samples, positions, duration, reading noise, chi-square, the
        site's anomaly.
    """

    error_model: str
    arms_m: NDArray[np.float64]
    labels: list[str]
    mean: NDArray[np.float64]
    covariance: NDArray[np.float64]
    info: dict[str, Any] = field(default_factory=dict)

    def to_toml(self) -> str:
        """The file's text (TOML: ``[calibration]`` and ``[info]``)."""
        data = {"calibration": {
            "error_model": self.error_model, "arms_m": self.arms_m.tolist(),
            "labels": list(self.labels), "mean": self.mean.tolist(),
            "covariance": self.covariance.tolist()}, "info": _plain(self.info)}
        return ("# A calibration of the newtonmeters (gradnav calibrate): nav.toml's "
                "[estimate] calibration reads it\n" + tomli_w.dumps(data))

    @classmethod
    def load(cls, path: str | Path, where: str | None = None) -> CalibrationFile:
        """Read a calibration file.

        Raises
        ------
        ConfigError
            Naming the file and the field: missing, not TOML, a wrong shape, not finite,
            a covariance that is not symmetric positive semi-definite.
        """
        p = Path(path)
        where = where or str(p)
        try:
            data = tomllib.loads(p.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{where}: no such calibration file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{where}: cannot read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where}: not valid TOML: {exc}") from None
        cal = data.get("calibration")
        if not isinstance(cal, dict):
            raise ConfigError(f"{where}: [calibration]: missing (is it a calibration file?)")
        for key in ("error_model", "arms_m", "labels", "mean", "covariance"):
            if key not in cal:
                raise ConfigError(f"{where}: [calibration] {key}: missing")
        try:
            arms = np.asarray(cal["arms_m"], dtype=float)
            mean = np.asarray(cal["mean"], dtype=float)
            cov = np.asarray(cal["covariance"], dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: [calibration]: arms_m, mean and covariance must "
                              "be numbers") from None
        m = len(mean)
        if arms.shape != (3,) or mean.shape != (m,) or cov.shape != (m, m) \
                or len(cal["labels"]) != m:
            raise ConfigError(f"{where}: [calibration]: shapes do not agree (arms_m "
                              f"{arms.shape}, mean {mean.shape}, covariance {cov.shape}, "
                              f"{len(cal['labels'])} labels)")
        if not (np.all(np.isfinite(arms)) and np.all(np.isfinite(mean))
                and np.all(np.isfinite(cov))):
            raise ConfigError(f"{where}: [calibration]: values must be finite")
        scale = max(float(np.abs(cov).max()), 1e-300)
        ev = np.linalg.eigvalsh(0.5 * (cov + cov.T))
        if np.abs(cov - cov.T).max() > 1e-9 * scale or ev[0] < -1e-9 * ev[-1]:
            raise ConfigError(f"{where}: [calibration] covariance: not symmetric positive "
                              "semi-definite")
        return cls(str(cal["error_model"]), arms, list(cal["labels"]), mean, cov,
                   dict(data.get("info", {})))


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v
