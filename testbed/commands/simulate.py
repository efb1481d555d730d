"""``testbed simulate``: run a scenario and write readings, truth and nav files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gradnav.cliutil import positive_float, seed


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate a scenario; write readings.npz, truth.npz and nav.toml",
        description="Simulate an MJCF scenario and write DIR/readings.npz, DIR/truth.npz, "
        "DIR/nav.toml (what the navigator is told) and DIR/instrument.toml (the newtonmeter "
        "set flown).",
    )
    p.add_argument("scenario", type=Path, metavar="SCENARIO.xml")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="simulated time, s (default: the scenario's)")
    p.add_argument("--seed", type=seed, default=0, metavar="N", help="random seed (0)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--ideal", action="store_true",
                   help="turn every sensor error, the noise and the bus rounding off")
    p.add_argument("--instrument", type=Path, metavar="FILE",
                   help="fly this newtonmeter set (an instrument file, e.g. another run's "
                        "DIR/instrument.toml) instead of the one the seed draws")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Simulate and save."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.record import check_writable
    from testbed.world.controllers import CONTROLLERS
    from testbed.world.instrument import INSTRUMENT, Instrument
    from testbed.world.simulation import simulate

    check_writable(args.out, option="--out", directory=True)  # before the simulation
    overrides = {"instrument": str(args.instrument)} if args.instrument else None
    r = simulate(args.scenario, args.duration, args.seed, args.ideal, not args.quiet,
                 overrides=overrides)
    out = r.save(args.out)
    # the run's newtonmeter set, for another scenario to fly (testbed.world.instrument)
    Instrument.from_dict(r.meta["instrument"]).save(
        out / INSTRUMENT, f"The newtonmeter set of {args.scenario}, seed {args.seed}: "
        "written by testbed simulate\n(a scenario's gradnav/instrument, or "
        "testbed simulate --instrument, flies it)")
    print(f"{len(r.t)} samples ({r.t[-1]:.2f} s at {r.sample_step} s) written to {out}/")
    if CONTROLLERS.get(r.meta["controller"]).acts:
        print(f"note: {args.scenario}: its controller {r.meta['controller']!r} acts on a "
              "navigator's answers; simulated open loop (testbed hil closes the loop)",
              file=sys.stderr)
    return 0
