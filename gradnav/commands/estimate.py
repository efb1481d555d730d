"""``gradnav estimate``: attitude, rate error and arm lengths (or biases) from a record.

Reads a live bus (python-can's ``-i/-c/-b``), a CAN log (``--log``) or a simulated
run's ``readings.npz`` (``--readings DIR``), with what the navigator is told in
``--nav nav.toml``; prints a short report and, with ``--json``, writes the contract
fields (``delta_omega0``, ``rho`` or ``bias``, ``mat_je``, ``roll_deg``, ``pitch_deg``,
``azimuth_deg``, ``branch_rule``, ``condition_number``, ``health``, and ``errors`` per
method when ``--truth DIR`` is given).

A lost, invalid, saturated or frozen sample is a missing measurement: omega* is bridged
across the gap and every method uses the samples on both sides
(:mod:`gradnav.estimation.navigator`); the report says how many were lost, where, and which
newtonmeter was degraded.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gradnav.cliutil import add_bus_arguments, bus_config, bus_given, open_bus, positive_float
from gradnav.exceptions import InputError, LogError, RecordError
from gradnav.record import check_writable, read_readings, read_truth, save_npz, write_json


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``estimate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "estimate", help="estimate attitude, rate error and sensor errors from a record",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    add_bus_arguments(p)
    # start-up: imported only when this command's parser is built
    from gradnav.bus.profiles import add_profile_argument

    add_profile_argument(p)
    p.add_argument("--log", type=Path, metavar="FILE", help="a CAN log file (.log, .asc, .blf)")
    p.add_argument("--readings", type=Path, metavar="DIR", help="a run directory with readings.npz")
    p.add_argument("--nav", type=Path, required=True, metavar="FILE", help="nav.toml")
    p.add_argument("--truth", type=Path, metavar="DIR", help="a run directory with truth.npz")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the results here")
    p.add_argument("--duration", type=positive_float, metavar="S", help="on a bus, stop after S s")
    p.add_argument("--idle", type=positive_float, metavar="S",
                   help="on a bus, stop S s after the last frame (counted from the first)")
    p.add_argument("--history", type=Path, metavar="FILE.npz",
                   help="write the time histories (epochs, refinements) for plots")
    p.add_argument("--extra-unknowns", action="store_true",
                   help="add the two unknowns that absorb an unknown anomaly")
    p.add_argument("--methods", metavar="NAME[,NAME]",
                   help="comma-separated registered estimation methods (default: the "
                        "built-in ones; an unknown name lists the registered ones)")
    p.set_defaults(func=run)
    return p


def _source(args: argparse.Namespace) -> str:
    bus = bus_given(args)
    if not bus and args.log is None and args.readings is None:
        bus = bus_config(args) is not None  # CAN_INTERFACE/CAN_CHANNEL or can.ini
    given = [name for name, on in (("bus", bus), ("log", args.log is not None),
                                   ("readings", args.readings is not None)) if on]
    if len(given) != 1:
        raise InputError("give exactly one of -i/-c (a bus), --log FILE or --readings DIR"
                        + (f" (got {', '.join(given)})" if given else ""))
    return given[0]


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav estimate``; 0 on success (bad input raises InputError: exit 2)."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.estimation.navconfig import load
    from gradnav.estimation.navigator import AllRefused, Navigator, feed_events
    from gradnav.record import READINGS, TRUTH

    source = _source(args)
    if source == "readings" and args.readings.is_file():
        raise RecordError(f"--readings {args.readings}: give the run directory that holds "
                          "readings.npz, not the file")
    # Inputs and output paths first: a bad one must fail before minutes of estimation.
    if args.json is not None:
        check_writable(args.json, option="--json")
    if args.history is not None:
        check_writable(args.history, option="--history", suffix=".npz")
    truth = None
    if args.truth is not None:
        if source == "bus":  # a live rig writes its truth as the record ends: read it then
            if not args.truth.is_dir():
                raise RecordError(f"{args.truth}: --truth: not a directory")
        else:
            truth = _report_truth(read_truth(args.truth / TRUTH))
    cfg = load(args.nav)
    if args.extra_unknowns:
        cfg = cfg.replace(extra_unknowns=True)
    methods = (None if args.methods is None else
               [m.strip() for m in args.methods.split(",") if m.strip()])
    nav = Navigator(cfg, methods)
    readings = read_readings(args.readings / READINGS) if source == "readings" else None
    if readings is not None:
        _check_full_scale(args.readings / READINGS, readings[1], args)
    partial = _partial(args.readings) if source == "readings" else None
    rx = None
    if readings is not None:
        nav.push_many(*readings)
        del readings  # the navigator holds its own copy
    else:
        # start-up: imported when the command runs, not when the parser is built
        from gradnav.bus.profiles import profile_from_args
        from gradnav.bus.receiver import Receiver

        rx = Receiver(profile_from_args(args), sample_step=cfg.sample_step_s)
        if source == "log":
            # start-up: imported when the command runs, not when the parser is built
            from gradnav.bus.logs import log_frames

            feed_events(nav, rx.iter(log_frames(args.log)))
            why = rx.why_no_samples()
            if why is not None:  # e.g. an FD log read as classic: say what to try
                raise LogError(f"{args.log}: {why}")
        else:
            _run_bus(args, rx, nav)
    try:
        res = nav.result()
    except AllRefused as exc:  # the JSON still says why, method by method
        if args.json is not None:
            out = nav.refusal(exc)
            if rx is not None:
                out["receiver"] = rx.stats.to_dict()
            write_json(args.json, out)
        raise
    if rx is not None:
        res.add_receiver(rx.stats.to_dict())
    if partial:
        res.health["record_complete"] = False
        print(f"note: {args.readings} is {partial}", file=sys.stderr)
    if args.truth is not None and truth is None:
        truth = _report_truth(read_truth(args.truth / TRUTH))
    if truth is not None and len(truth["mat_je"]) < res.n_samples:
        raise InputError(f"{args.truth / TRUTH}: mat_je: {len(truth['mat_je'])} samples, "
                         f"fewer than the {res.n_samples} estimated: not this record's truth")
    out = res.to_dict(truth)
    _print(out, nav.model)
    if args.json is not None:
        write_json(args.json, out)
    if args.history is not None:
        save_npz(args.history, **res.history())
    return 0


def _check_full_scale(path: Path, specific_force: np.ndarray, args) -> None:
    """Refuse readings no newtonmeter could have sent: beyond the DBC's full scale."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.bus.profiles import profile_from_args

    codec = profile_from_args(args).codec
    top = codec.raw_max * codec.lsb
    over = np.flatnonzero(np.any(np.abs(specific_force) > top, axis=(1, 2)))
    if len(over):
        k = int(over[0])
        raise RecordError(f"{path}: specific_force: sample {k} holds "
                          f"{np.abs(specific_force[k]).max():.3g} m/s^2, beyond the "
                          f"newtonmeters' full scale ({top:.4g} m/s^2, the DBC's range; "
                          f"{len(over)} such samples)")


def _report_truth(truth: dict) -> dict:
    """What the errors need of a ``truth.npz``: ``mat_je`` (n, 3, 3) and the constants.

    The other time series (rates, the pivot's track: ~120 bytes a sample) are dropped
    before the estimate, whose memory they would add to.
    """
    n = len(truth["mat_je"])
    return {k: v for k, v in truth.items()
            if k == "mat_je" or not (np.ndim(v) and len(v) == n and n > 4)}


def _partial(directory: Path) -> str | None:
    """Why a run directory is incomplete (its ``run.json`` says so), or None."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.record import META

    try:
        meta = json.loads((directory / META).read_text())
    except (OSError, ValueError):  # readings without a run.json: nothing says it is partial
        return None
    if meta.get("complete", True):
        return None
    done, planned = meta.get("samples_of_planned", ["?", "?"])
    return f"an interrupted run: {done} of {planned} samples"


def _run_bus(args, rx, nav) -> None:
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.bus.busreader import BusReader
    from gradnav.estimation.navigator import feed_events

    bus = open_bus(args, rx.profile)
    try:
        with BusReader(bus, rx) as reader:
            # A line a supervising process can wait for: frames from now on are received.
            print(f"gradnav estimate: listening on {bus.channel_info}", file=sys.stderr,
                  flush=True)
            feed_events(nav, reader.events(duration=args.duration, idle=args.idle))
    finally:
        bus.shutdown()


def _print(d: dict, model) -> None:
    print(f"samples {d['n_samples']}, t = {d['t_s']:.2f} s, method {d['method']}, "
          f"condition number {d['condition_number']:.3g}")
    h = d.get("health", {})
    if h.get("lost_samples"):
        br = h["bridged"]
        longest = max((c for _, c in h["gaps"]), default=0)
        line = (f"samples {h['lost_samples']} lost in {h['gap_count']} gaps (longest "
                f"{longest}), bridged: largest added error {br['max_added_error_s^-1']:.2g} "
                f"s^-1 (walk of omega* {br['walk_s^-1']:.2g} s^-1)")
        if h.get("cut_at_end"):
            line += f", {h['cut_at_end']} cut at the end"
        print(line)
        if br["long"]:
            print(f"warning: {len(br['long'])} gaps too long to bridge within the walk of "
                  "omega* (first at sample {}, {} samples): only the smoothed fit's walk "
                  "absorbs them".format(*br["long"][0][:2]))
    for k, nm in enumerate(h.get("newtonmeters", [])):
        if nm.get("degraded") or nm.get("status") != "valid":
            print(f"newtonmeter {k} {'degraded' if nm.get('degraded') else nm['status']} "
                  f"({nm['status']}): {nm.get('reason', '')}")
    for name, why in d.get("refused", {}).items():
        print(f"refused [{name}]: {why}")
    print(f"azimuth {d['azimuth_deg']:.5f} deg, pitch {d['pitch_deg']:.6f} deg, "
          f"roll {d['roll_deg']:.6f} deg (branch: {d['branch_rule']}: {d['branch_detail']})")
    print("delta_omega0 " + " ".join(f"{v:.4e}" for v in d["delta_omega0"]) + " s^-1")
    for line in model.lines(d):
        print(line)
    for name, e in d.get("errors", {}).items():
        print(f"errors [{name}]: vertical {e['vertical_arcsec']:.3f} arcsec, azimuth "
              f"{e['azimuth_arcmin']:.3f} arcmin, |d omega0| {np.abs(e['delta_omega0']).max():.2e}"
              f" s^-1, |d coef| {e['coefficient_max_error']:.2e}")
