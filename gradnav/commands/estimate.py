"""``gradnav estimate``: attitude, rate error and arm lengths (or biases) from a record.

Reads a live bus (python-can's ``-i/-c/-b``), a CAN log (``--log``) or a simulated
run's ``readings.npz`` (``--readings DIR``), with what the navigator is told in
``--nav nav.toml``; prints a short report and, with ``--json``, writes the contract
fields (``delta_omega0``, ``rho`` or ``bias``, ``mat_je``, ``roll_deg``, ``pitch_deg``,
``azimuth_deg``, ``branch_rule``, ``condition_number``, ``health``, and ``errors`` per
method when ``--truth DIR`` is given).

A lost, invalid or saturated sample closes the record (omega* cannot be integrated
across it): the estimate uses the samples before it, and the report says so.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gradnav._cli import UserError, positive_float


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``estimate`` subcommand to ``subparsers``."""
    import can.cli

    p = subparsers.add_parser(
        "estimate", help="estimate attitude, rate error and sensor errors from a record",
        description=__doc__.split("\n\n")[0] if __doc__ else None)
    can.cli.add_bus_arguments(p)
    from gradnav.profiles import add_profile_argument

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
    p.add_argument("--methods", default="paper,whole_record,smoothed",
                   help="comma-separated: paper, whole_record, smoothed (default all)")
    p.set_defaults(func=run)
    return p


def _source(args: argparse.Namespace) -> str:
    from gradnav._cli import bus_config

    bus = getattr(args, "interface", None) is not None or getattr(args, "channel", None) is not None
    if not bus and args.log is None and args.readings is None:
        bus = bus_config(args) is not None  # CAN_INTERFACE/CAN_CHANNEL or can.ini
    given = [name for name, on in (("bus", bus), ("log", args.log is not None),
                                   ("readings", args.readings is not None)) if on]
    if len(given) != 1:
        raise UserError("give exactly one of -i/-c (a bus), --log FILE or --readings DIR"
                        + (f" (got {', '.join(given)})" if given else ""))
    return given[0]


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav estimate``; 0 on success, 2 on bad input (via UserError)."""
    from gradnav.matching import IllConditionedError
    from gradnav.navconfig import ConfigError, load
    from gradnav.navigator import Navigator, feed_events

    source = _source(args)
    # The truth first: a bad --truth must fail before minutes of estimation, not after.
    truth = _load_npz(args.truth / "truth.npz", TRUTH_KEYS) if args.truth is not None else None
    try:
        cfg = load(args.nav)
        if args.extra_unknowns:
            cfg = cfg.replace(extra_unknowns=True)
        nav = Navigator(cfg, tuple(m.strip() for m in args.methods.split(",") if m.strip()))
    except (ConfigError, ValueError) as exc:
        raise UserError(str(exc)) from None
    health: dict = {"samples_after_gap": 0}
    try:
        if source == "readings":
            z = _load_npz(args.readings / "readings.npz", ("t", "specific_force"))
            nav.push_many(z["t"], z["specific_force"])
        else:
            from gradnav.profiles import profile_from_args
            from gradnav.receiver import Receiver

            rx = Receiver(profile_from_args(args), sample_step=cfg.sample_step_s)
            if source == "log":
                from gradnav.receiver import log_frames

                feed_events(nav, rx.iter(log_frames(args.log)), health)
            else:
                _run_bus(args, rx, nav, health)
            health.update(rx.stats.to_dict())
        res = nav.result()
    except (IllConditionedError, ValueError) as exc:
        raise UserError(str(exc).splitlines()[0]) from None
    res.health.update(health)
    if truth is not None and len(truth["mat_je"]) < res.n_samples:
        raise UserError(f"{args.truth / 'truth.npz'}: mat_je: {len(truth['mat_je'])} samples, "
                        f"fewer than the {res.n_samples} estimated: not this record's truth")
    out = res.to_dict(truth)
    _print(out)
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    if args.history is not None:
        np.savez(args.history, **res.history())
    return 0


TRUTH_KEYS = ("mat_je", "delta_omega0", "rho", "bias")


def _load_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Arrays ``keys`` of an ``.npz`` file; one clear line on anything wrong."""
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in keys if k not in z.files]
            if missing:
                raise UserError(f"{path}: missing {', '.join(missing)}")
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:  # not an npz, or pickled objects
        raise UserError(f"{path}: not a readable .npz file ({exc})") from None


def _run_bus(args, rx, nav, health) -> None:
    import can
    import can.cli

    from gradnav.navigator import feed_events
    from gradnav.receiver import BusReader

    try:
        # an FD profile needs an FD-capable bus, --fd given or not
        bus = can.cli.create_bus_from_namespace(args, **({"fd": True} if rx.profile.fd else {}))
    except argparse.ArgumentError as exc:
        raise UserError(f"cannot open CAN bus: {exc.__cause__ or exc}") from None
    try:
        with BusReader(bus, rx) as reader:
            # A line a supervising process can wait for: frames from now on are received.
            print(f"gradnav estimate: listening on {bus.channel_info}", file=sys.stderr,
                  flush=True)
            feed_events(nav, reader.events(duration=args.duration, idle=args.idle), health)
    finally:
        bus.shutdown()


def _print(d: dict) -> None:
    print(f"samples {d['n_samples']}, t = {d['t_s']:.2f} s, method {d['method']}, "
          f"condition number {d['condition_number']:.3g}")
    print(f"azimuth {d['azimuth_deg']:.5f} deg, pitch {d['pitch_deg']:.6f} deg, "
          f"roll {d['roll_deg']:.6f} deg (branch: {d['branch_rule']}: {d['branch_detail']})")
    print("delta_omega0 " + " ".join(f"{v:.4e}" for v in d["delta_omega0"]) + " s^-1")
    if "rho" in d:
        print("rho " + " ".join(f"{v:.10f}" for v in d["rho"]) + " m")
    for name, e in d.get("errors", {}).items():
        coef = e.get("rho_m", e.get("bias"))
        print(f"errors [{name}]: vertical {e['vertical_arcsec']:.3f} arcsec, azimuth "
              f"{e['azimuth_arcmin']:.3f} arcmin, |d omega0| {np.abs(e['delta_omega0']).max():.2e}"
              f" s^-1, |d coef| {np.abs(coef).max():.2e}")
