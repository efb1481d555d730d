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

Every file a command writes appears whole or not at all (:func:`atomic_files`: written
under a temporary name in the same folder, then renamed with ``os.replace``); a write
that fails (no permission, a full disk, ``ulimit -f``) is one
:class:`~gradnav.exceptions.OutputError` line naming the file, and leaves nothing
behind. A run cut short says so: ``run.json``'s ``complete`` is false.
"""

from __future__ import annotations

import io
import json
import os
import tomllib
import uuid
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import tomli_w
from numpy.typing import NDArray

from gradnav.estimation.navconfig import from_dict
from gradnav.exceptions import OutputError, RecordError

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
        out = make_output_dir(out_dir)
        head = "# What the navigator is told (never the truth): written by testbed simulate\n"
        if "scenario" in self.meta:
            head += (f"# scenario {self.meta['scenario']} sha256 "
                     f"{str(self.meta.get('scenario_sha256', ''))[:16]} seed "
                     f"{self.meta.get('seed')}\n")
        meta = {"complete": True, **self.meta}
        # the four together: none is renamed into place until all are written
        with atomic_files(out / READINGS, out / TRUTH, out / NAV, out / META) as fh:
            np.savez(fh[0], t=self.t, specific_force=self.specific_force,
                     saturated=self.saturated)
            np.savez(fh[1], **self.truth)
            fh[2].write((head + tomli_w.dumps(self.nav)).encode())
            fh[3].write((json.dumps(meta, indent=2) + "\n").encode())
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


def make_output_dir(path: str | Path) -> Path:
    """Create an output directory (and its parents); a failure is one line.

    Raises
    ------
    OutputError
        If it cannot be created (a file in the way, no permission, a read-only disk).
    """
    p = check_output_dir(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{p}: cannot create the directory: {_why(exc)}") from None
    return p


def check_writable(path: str | Path, *, directory: bool = False, suffix: str = "",
                   option: str = "") -> Path:
    """Refuse an output that could not be written, before the long work.

    A file's folder must exist and take a new file (a probe is created in it and
    removed: root passes a permission test, not a read-only disk); a directory's first
    existing ancestor likewise. An existing device or pipe (``/dev/stdout``) is taken
    as it is: its write errors (``/dev/full``) come when it is written, one line too.

    Parameters
    ----------
    path : str or Path
        The output.
    directory : bool
        ``path`` is a directory to be created (if need be) and filled.
    suffix : str
        The extension the file must have (``.npz``), if any.
    option : str
        The option that named it (``--json``), for the message.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        Naming the option, the path and the reason.
    """
    p = Path(path)
    name = f"{option} {p}" if option else str(p)
    if suffix and p.suffix.lower() != suffix:
        raise OutputError(f"{name}: must end in {suffix}")
    try:
        if directory:
            check_output_dir(p)
            where = next(q for q in (p, *p.parents) if q.exists())
        else:
            check_output_file(p)
            if p.exists() and not p.is_file():
                return p  # a device or a pipe: written in place
            where = p.parent
    except RecordError as exc:
        raise OutputError(f"{option + ' ' if option else ''}{exc}") from None
    probe = where / f".{p.name}.{uuid.uuid4().hex[:8]}.probe"
    try:
        probe.open("xb").close()
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"{name}: cannot write in {where}: {_why(exc)}") from None
    return p


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


@contextmanager
def atomic_files(*paths: str | Path) -> Iterator[list[BinaryIO]]:
    """Binary files that appear whole, all of them, or not at all.

    Each is written under a temporary name in its own folder; when the block ends
    without error every one is renamed into place (``os.replace``: atomic on POSIX),
    in order; on any error, a signal included, the temporary files are removed and
    the old files (if any) are left as they were. A path that is an existing device or
    pipe (``/dev/stdout``, ``/dev/full``) is written in place.

    Raises
    ------
    OutputError
        If a file cannot be created or written (naming it and the reason).
    """
    targets = [Path(p) for p in paths]
    temps: list[Path | None] = []
    handles: list[BinaryIO] = []
    current = targets[0] if targets else Path()
    try:
        try:
            for p in targets:
                current = p
                if p.exists() and not p.is_file():
                    temps.append(None)
                    handles.append(open(p, "wb"))  # noqa: SIM115 - closed below
                    continue
                tmp = p.with_name(f".{p.name}.{uuid.uuid4().hex[:8]}.tmp")
                temps.append(tmp)
                handles.append(open(tmp, "xb"))  # noqa: SIM115 - closed below
            current = targets[0] if targets else current
            yield handles
            for p, fh in zip(targets, handles, strict=True):
                current = p
                fh.close()
            for p, tmp in zip(targets, temps, strict=True):
                current = p
                if tmp is not None:
                    os.replace(tmp, p)
        except OSError as exc:
            which = Path(exc.filename).name if getattr(exc, "filename", None) else None
            named = next((p for p, t in zip(targets, temps, strict=False)
                          if which in (p.name, t.name if t else None)), current)
            raise OutputError(f"{named}: cannot write: {_why(exc)}") from None
    finally:
        for fh in handles:
            try:
                fh.close()
            except OSError:
                pass
        for tmp in temps:
            if tmp is not None and tmp.exists():
                tmp.unlink(missing_ok=True)


@contextmanager
def atomic_file(path: str | Path) -> Iterator[BinaryIO]:
    """One binary file that appears whole or not at all (:func:`atomic_files`)."""
    with atomic_files(path) as (fh,):
        yield fh


def write_text(path: str | Path, text: str) -> Path:
    """Write a text file whole or not at all (UTF-8); return its path."""
    with atomic_file(path) as fh:
        fh.write(text.encode("utf-8"))
    return Path(path)


def write_json(path: str | Path, obj: object, indent: int = 2) -> Path:
    """Write ``obj`` as JSON (and a newline), whole or not at all; return its path."""
    return write_text(path, json.dumps(obj, indent=indent) + "\n")


def save_npz(path: str | Path, **arrays: Any) -> Path:
    """``np.savez`` under exactly the name given, whole or not at all; return its path."""
    buf = io.BytesIO()  # np.savez seeks in its file: a pipe or device could not take it
    np.savez(buf, **arrays)
    with atomic_file(path) as fh:
        fh.write(buf.getbuffer())
    return Path(path)
