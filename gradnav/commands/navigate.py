"""``gradnav navigate``: the online navigator on a bus, answering as it goes.

Receives the newtonmeter frames on a bus (``-i/-c``, as ``gradnav listen``), estimates
recursively (:class:`gradnav.live.online.OnlineNavigator`, constant memory) and publishes its
answer as the navigator frames of the DBC every ``1 / --rate`` s of sample time, from
the first sample on. It stops ``--idle`` seconds after the last frame; ``--json``
writes its last answer and counters.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from gradnav.bus.profiles import add_profile_argument, profile_from_args
from gradnav.cliutil import add_bus_arguments, open_bus, positive_float
from gradnav.live.navigate import DEFAULT_RATE_HZ
from gradnav.record import check_writable, write_json


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``navigate`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "navigate",
        help="run the online navigator on a bus and publish its answers as navigator frames",
        description=__doc__.split("\n\n")[1].replace("\n", " ") if __doc__ else None,
    )
    add_bus_arguments(p)
    add_profile_argument(p)
    p.add_argument("--nav", type=Path, required=True, metavar="NAV.toml",
                   help="what the navigator is told (a run's nav.toml)")
    p.add_argument("--rate", type=positive_float, default=DEFAULT_RATE_HZ, metavar="HZ",
                   help="answers per second of sample time (default 10)")
    p.add_argument("--idle", type=positive_float, default=3.0, metavar="S",
                   help="stop S seconds after the last frame (default 3)")
    p.add_argument("--wait", type=positive_float, metavar="S",
                   help="give up if no frame came within S seconds (default: wait)")
    p.add_argument("--json", type=Path, metavar="FILE",
                   help="write the last answer and the counters here at the end")
    p.add_argument("--quiet", action="store_true", help="no line per second on stderr")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Serve until the stream goes idle; 0 on success."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.estimation.navconfig import load
    from gradnav.live.navigate import BusNavigator, single_threaded_blas

    if args.json is not None:
        check_writable(args.json, option="--json")
    cfg = load(args.nav)
    profile = profile_from_args(args)
    bus = open_bus(args, profile)
    try:
        dev = BusNavigator(bus, cfg, profile, rate_hz=args.rate)
        every = max(1, round(args.rate))

        def say(sol) -> None:
            if args.quiet or dev.published % every:
                return
            line = f"t {sol.sample * cfg.sample_step_s:8.2f} s  {sol.status.name.lower():12s}"
            if sol.has_attitude:
                line += (f"  azimuth {sol.azimuth_deg:10.5f}°  pitch {sol.pitch_deg:9.5f}°  "
                         f"roll {sol.roll_deg:10.5f}°  σ {sol.sigma_vertical_arcsec:.2g}″ / "
                         f"{sol.sigma_azimuth_arcmin:.2g}′")
            print(line, file=sys.stderr, flush=True)

        # A line a supervising process can wait for: frames from now on are received.
        print(f"gradnav navigate: listening on {bus.channel_info}", file=sys.stderr, flush=True)
        with single_threaded_blas():
            dev.serve(idle_s=args.idle, first_s=args.wait, on_answer=say)
    finally:
        bus.shutdown()
    st = dev.receiver.stats
    last = dev.last
    health = dev.navigator.health
    out = {"answers": dev.published, "samples": dev.navigator.n_samples,
           "receiver": st.to_dict(), "health": health, "last": _last(last)}
    print(f"gradnav navigate: {dev.published} answers, {dev.navigator.n_samples} samples, "
          f"{st.rejected_total} frames rejected", file=sys.stderr)
    if health["fault"] is not None:
        print(f"gradnav navigate: fault: {health['fault']}", file=sys.stderr)
    if args.json is not None:
        write_json(args.json, out)
    return 0


def _last(sol) -> dict | None:
    """The last answer for the JSON: its attitude only where it has one (plain JSON)."""
    if sol is None:
        return None
    out = {"sample": sol.sample, "status": sol.status.name.lower()}
    if sol.has_attitude:
        def finite(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None  # inf: "that much or unknown"

        out.update(azimuth_deg=sol.azimuth_deg, pitch_deg=sol.pitch_deg, roll_deg=sol.roll_deg,
                   sigma_vertical_arcsec=finite(sol.sigma_vertical_arcsec),
                   sigma_azimuth_arcmin=finite(sol.sigma_azimuth_arcmin),
                   rate=[float(x) for x in sol.rate])
    return out
