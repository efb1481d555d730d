"""The run record: one directory per simulated run, written and read in one place.

A run directory holds

``readings.npz``
    ``t`` (n,) s, ``specific_force`` (n, 4, 3) m/s^2 (what a receiver decodes),
    ``saturated`` (n, 4, 3) bool;
``truth.npz``
    the world's truth (:data:`TRUTH_KEYS` at least, ``mat_je`` (n, 3, 3),
    ``omega`` (n, 3) s^-1, ``rho`` (3,) m, ``bias`` (4, 3) m/s^2, ``delta_omega0`` (3,)
    s^-1, ``T_J`` (3, 3) s^-2, ``U`` (3, 3) s^-2, ...);
``nav.toml``
    what the navigator is told (never the truth), read by
    :func:`gradnav.estimation.navconfig.from_dict`;
``run.json``
    the metadata: scenario path and hash, seed, duration, versions.

``testbed simulate`` writes it (:meth:`RunRecord.save`); ``gradnav estimate --readings /
--truth``, ``testbed hil`` and ``gradnav paper-table`` read it (:meth:`RunRecord.from_dir`
or the single-file readers), and every reader reports a bad file as one
:class:`~gradnav.exceptions.RecordError` line naming the file and the field.
"""

from __future__ import annotations

import json
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from gradnav.estimation.navconfig import from_dict
from gradnav.exceptions import RecordError

READINGS = "readings.npz"
TRUTH = "truth.npz"
NAV = "nav.toml"
META = "run.json"

#: Arrays every ``readings.npz`` has.
READING_KEYS = ("t", "specific_force")
#: Arrays every ``truth.npz`` has (the error reports need them).
TRUTH_KEYS = ("mat_je", "delta_omega0", "rho", "bias")


def read_npz(path: str | Path, keys: tuple[str, ...] = ()) -> dict[str, NDArray]:
    """All arrays of an ``.npz`` file, checking that ``keys`` are among them.

    Raises
    ------
    RecordError
        If the file is missing, truncated, not an ``.npz``, holds pickled objects or
        lacks one of ``keys``.
    """
    p = Path(path)
    if not p.is_file():
        raise RecordError(f"{p}: no such file")
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            if missing:
                raise RecordError(f"{p}: missing {', '.join(missing)}")
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, RecordError):
            raise
        raise RecordError(f"{p}: not a readable .npz file ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else 'truncated'})") from None


def read_readings(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t, specific_force)`` of a ``readings.npz``, checked for shape and finiteness.

    Returns
    -------
    t : ndarray, shape (n,)
        s.
    specific_force : ndarray, shape (n, 4, 3)
        m/s^2.

    Raises
    ------
    RecordError
        Naming the file, the array and, for a non-finite reading, the sample.
    """
    z = read_npz(path, READING_KEYS)
    t = np.asarray(z["t"], dtype=float)
    f = np.asarray(z["specific_force"], dtype=float)
    if t.ndim != 1 or f.shape != (len(t), 4, 3):
        raise RecordError(f"{path}: specific_force must have shape (n, 4, 3) for the n = "
                          f"{t.size} times of t, got {f.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(f), axis=(1, 2)) | ~np.isfinite(t))
    if len(bad):
        k = int(bad[0])
        raise RecordError(f"{path}: sample {k} (t = {float(t[k]):.9g} s) is not finite "
                          f"({len(bad)} such samples)")
    return t, f


def read_truth(path: str | Path) -> dict[str, NDArray]:
    """The arrays of a ``truth.npz`` (at least :data:`TRUTH_KEYS`)."""
    return read_npz(path, TRUTH_KEYS)


def read_nav(path: str | Path) -> dict[str, Any]:
    """The TOML sections of a ``nav.toml`` (not yet validated: see ``navconfig``)."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise RecordError(f"{p}: no such file") from None
    except OSError as exc:
        raise RecordError(f"{p}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise RecordError(f"{p}: not a text file (byte {exc.start} is not UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RecordError(f"{p}: not valid TOML: {exc}") from None


@dataclass
class RunRecord:
    """One run: readings, truth, what the navigator is told, and metadata.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s.
    specific_force : ndarray, shape (n, 4, 3)
        Readings after the error models, m/s^2, each in its newtonmeter's axes.
    saturated : ndarray of bool, shape (n, 4, 3)
        Components clipped by the range.
    sample_step : float
        s.
    truth : dict of ndarray
        The contents of ``truth.npz``.
    nav : dict
        The sections of ``nav.toml``: what the navigator is told.
    meta : dict
        The contents of ``run.json``: scenario path and hash, seed, versions.
    directory : Path or None
        Where it was read from or last saved.
    """

    t: NDArray[np.float64]
    specific_force: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    sample_step: float
    truth: dict[str, Any]
    nav: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)
    directory: Path | None = None

    def save(self, out_dir: str | Path) -> Path:
        """Write the four files into ``out_dir`` (created if needed); return it.

        Raises
        ------
        RecordError
            If ``out_dir`` exists and is not a directory.
        """
        out = check_output_dir(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        np.savez(out / READINGS, t=self.t, specific_force=self.specific_force,
                 saturated=self.saturated)
        np.savez(out / TRUTH, **self.truth)
        head = "# What the navigator is told (never the truth): written by testbed simulate\n"
        if "scenario" in self.meta:
            head += (f"# scenario {self.meta['scenario']} sha256 "
                     f"{str(self.meta.get('scenario_sha256', ''))[:16]} seed "
                     f"{self.meta.get('seed')}\n")
        (out / NAV).write_text(head + tomli_w.dumps(self.nav))
        (out / META).write_text(json.dumps(self.meta, indent=2) + "\n")
        self.directory = out
        return out

    @classmethod
    def from_dir(cls, directory: str | Path) -> RunRecord:
        """Read a run directory written by :meth:`save`.

        Raises
        ------
        RecordError
            If the directory or one of its files is missing or malformed (one line
            naming the file and the field).
        """
        d = Path(directory)
        if not d.is_dir():
            raise RecordError(f"{d}: no such run directory")
        t, f = read_readings(d / READINGS)
        sat = read_npz(d / READINGS).get("saturated", np.zeros(f.shape, bool))
        truth = read_truth(d / TRUTH)
        nav = read_nav(d / NAV)
        meta: dict[str, Any] = {}
        if (d / META).is_file():
            try:
                meta = json.loads((d / META).read_text())
            except (OSError, ValueError) as exc:
                raise RecordError(f"{d / META}: not valid JSON ({exc})") from None
        h = float(t[1] - t[0]) if len(t) > 1 else float(nav.get("sensors", {}).get(
            "sample_step_s", 0.0))
        return cls(t, f, np.asarray(sat, bool), h, truth, nav, meta, d)

    @property
    def complete(self) -> bool:
        """False for a run cut short (``run.json``'s ``complete``: an interrupted run)."""
        return bool(self.meta.get("complete", True))

    def truncated(self, n: int) -> RunRecord:
        """The first ``n`` samples, marked incomplete (``meta["complete"] = False``).

        The truth's time series (arrays whose first axis is the record's length) are cut
        to the same samples; its constants are kept.
        """
        total = len(self.t)
        truth = {k: (v[:n] if np.ndim(v) and len(v) == total else v)
                 for k, v in self.truth.items()}
        meta = {**self.meta, "complete": False, "samples_of_planned": [int(n), total]}
        return RunRecord(self.t[:n], self.specific_force[:n], self.saturated[:n],
                         self.sample_step, truth, self.nav, meta)

    def nav_config(self):
        """The validated :class:`gradnav.estimation.navconfig.NavConfig` of ``nav.toml``."""
        where = str(self.directory / NAV) if self.directory is not None else "<nav.toml>"
        return from_dict(self.nav, where)


def check_output_dir(path: str | Path) -> Path:
    """``path`` as an output directory: refuse an existing non-directory, before work.

    Raises
    ------
    RecordError
        If ``path`` exists and is a file, or its parent is a file.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise RecordError(f"{p}: exists and is not a directory")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RecordError(f"{p}: {parent} is not a directory")
            break
    return p


def check_output_file(path: str | Path) -> Path:
    """``path`` as an output file: refuse a directory or a missing parent, before work.

    Raises
    ------
    RecordError
        If ``path`` is a directory or its directory does not exist.
    """
    p = Path(path)
    if p.is_dir():
        raise RecordError(f"{p}: is a directory, not a file")
    if not p.parent.is_dir():
        raise RecordError(f"{p}: directory {p.parent} does not exist")
    return p
