"""``gradnav calibrate``: the error model's coefficients from a multi-position record.

Reads a live bus (python-can's ``-i/-c/-b``), a CAN log (``--log``) or a run's
``readings.npz`` (``--readings DIR``), with what the navigator is told in ``--nav
nav.toml`` (the site, the told arms, the error model and its budget) and the table's
attitude in ``--reference FILE.npz`` (``t`` (n,) s and ``mat_je`` (n, 3, 3), body to
ENU, to ~10″: a simulated run's ``truth.npz`` is one); fits the coefficients,
the site's anomaly and each position's attitude (:mod:`gradnav.estimation.calibrate`)
and writes the coefficients with their covariance to ``--out FILE`` (TOML), which
``nav.toml``'s ``[estimate] calibration = "FILE"`` then takes as the error model's
prior (relative to the nav.toml's folder), and ``gradnav estimate`` / ``navigate``
apply to the readings.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gradnav.cliutil import add_bus_arguments, bus_config, bus_given, open_bus, positive_float
from gradnav.exceptions import InputError, LogError, RecordError
from gradnav.record import check_writable, read_npz, read_readings, write_text


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``calibrate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "calibrate", help="fit the newtonmeters' error coefficients from a multi-position "
        "record (a calibration table), with their covariance",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    add_bus_arguments(p)
    # start-up: imported only when this command's parser is built
    from gradnav.bus.profiles import add_profile_argument

    add_profile_argument(p)
    p.add_argument("--log", type=Path, metavar="FILE", help="a CAN log file (.log, .asc, .blf)")
    p.add_argument("--readings", type=Path, metavar="DIR", help="a run directory with readings.npz")
    p.add_argument("--nav", type=Path, required=True, metavar="FILE", help="nav.toml")
    p.add_argument("--reference", type=Path, required=True, metavar="FILE.npz",
                   help="the table's attitude: t (n,) s and mat_je (n, 3, 3)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the calibration file to write (TOML)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="on a bus, stop after S s")
    p.add_argument("--idle", type=positive_float, metavar="S",
                   help="on a bus, stop S s after the last frame")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav calibrate``; 0 on success (bad input raises InputError: exit 2)."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.estimation.calibrate import calibrate
    from gradnav.estimation.navconfig import load
    from gradnav.record import READINGS

    source = _source(args)
    if source == "readings" and args.readings.is_file():
        raise RecordError(f"--readings {args.readings}: give the run directory that holds "
                          "readings.npz, not the file")
    check_writable(args.out, option="--out")  # before the fit
    cfg = load(args.nav)
    ref = read_npz(args.reference, ("t", "mat_je"))
    if source == "readings":
        t, f = read_readings(args.readings / READINGS)
        present = np.all(np.isfinite(f), axis=(1, 2))
    else:
        t, f, present = _collect(args, cfg.sample_step_s, source)
    n = len(t)
    if len(ref["mat_je"]) < n:
        raise RecordError(f"{args.reference}: mat_je: {len(ref['mat_je'])} samples, fewer "
                          f"than the record's {n}")
    res = calibrate(cfg, t, f, np.asarray(ref["mat_je"])[:n], present)
    write_text(args.out, res.file.to_toml())
    info = res.file.info
    sd = np.sqrt(np.diag(res.file.covariance))
    print(f"{len(res.positions)} positions at rest, {info['samples_at_rest']} samples of "
          f"{n}; reading noise {info['reading_noise']:.3g} m/s^2; chi-square per degree "
          f"{res.chi2:.3g}; site anomaly |U| {np.abs(res.anomaly).max():.3g} s^-2")
    blocks = _blocks(res.file.labels, sd)
    print("1 sigma: " + ", ".join(f"{k} {v:.2g}" for k, v in blocks.items()))
    # nav.toml reads a relative name from its own folder: the absolute one is safe
    print(f"wrote {args.out} (nav.toml: [estimate] calibration = "
          f"\"{args.out.resolve()}\")", file=sys.stderr)
    return 0


def _source(args: argparse.Namespace) -> str:
    """Which one of a bus, a log or a readings folder was given."""
    bus = bus_given(args)
    if not bus and args.log is None and args.readings is None:
        bus = bus_config(args) is not None  # CAN_INTERFACE/CAN_CHANNEL or can.ini
    given = [name for name, on in (("bus", bus), ("log", args.log is not None),
                                   ("readings", args.readings is not None)) if on]
    if len(given) != 1:
        raise InputError("give exactly one of -i/-c (a bus), --log FILE or --readings DIR"
                         + (f" (got {', '.join(given)})" if given else ""))
    return given[0]


def _blocks(labels: list[str], sd: np.ndarray) -> dict[str, float]:
    """The median sigma of each block of coefficients (by the labels' letters)."""
    out: dict[str, list[float]] = {}
    for lab, s in zip(labels, sd, strict=True):
        out.setdefault(lab.rstrip("0123456789xyz'"), []).append(float(s))
    return {k: float(np.median(v)) for k, v in out.items()}


def _collect(args, h: float, source: str):
    """Samples from a log or a bus: t (n,), readings (n, 4, 3) (NaN where missing), present."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.bus.busreader import BusReader
    from gradnav.bus.logs import log_frames
    from gradnav.bus.profiles import profile_from_args
    from gradnav.bus.receiver import Receiver
    from gradnav.samples import Gap

    rx = Receiver(profile_from_args(args), sample_step=h)
    rows: list[np.ndarray] = []
    ok: list[bool] = []

    def take(events) -> None:
        for ev in events:
            if ev is None:
                continue
            if isinstance(ev, Gap):
                rows.extend([np.full((4, 3), np.nan)] * ev.count)
                ok.extend([False] * ev.count)
                continue
            flagged = bool(np.any(np.asarray(ev.status)))
            rows.append(np.full((4, 3), np.nan) if flagged else np.asarray(ev.specific_force))
            ok.append(not flagged)

    if source == "log":
        take(rx.iter(log_frames(args.log)))
        why = rx.why_no_samples()
        if why is not None:
            raise LogError(f"{args.log}: {why}")
    else:
        bus = open_bus(args, rx.profile)
        try:
            with BusReader(bus, rx) as reader:
                print(f"gradnav calibrate: listening on {bus.channel_info}", file=sys.stderr,
                      flush=True)
                take(reader.events(duration=args.duration, idle=args.idle))
        finally:
            bus.shutdown()
    if not rows:
        raise InputError(f"{source}: no samples received")
    f = np.array(rows)
    return np.arange(len(f)) * h, f, np.array(ok)
