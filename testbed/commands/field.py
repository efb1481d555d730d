"""``testbed field``: the reference gravity-gradient tensor T_J at a position, as JSON."""

from __future__ import annotations

import argparse
import json

import numpy as np

from gradnav.earth import ELLIPSOIDS
from gradnav.exceptions import InputError
from testbed.world.field import MODELS, make_field


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "field",
        help="print the normal gravity-gradient tensor T_J (ENU, s^-2) as JSON",
        description="Print the normal gravitational gradient tensor T_J in ENU axes.",
    )
    p.add_argument("--latitude", type=float, required=True, metavar="DEG",
                   help="geodetic latitude, degrees")
    p.add_argument("--height", type=float, required=True, metavar="M",
                   help="height above the ellipsoid, m")
    p.add_argument("--model", choices=tuple(MODELS), default="paper",
                   help="(7.1) of the paper, or the exact normal field (default: paper)")
    p.add_argument("--ellipsoid", choices=ELLIPSOIDS, default="GRS80")
    p.add_argument("--mjcf", action="store_true",
                   help="print the gradfield plugin <config> lines instead of JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Print T_J (or the plugin configuration)."""
    if not -90 <= args.latitude <= 90:
        raise InputError(f"--latitude: must be within [-90, 90] degrees, got {args.latitude}")
    if not np.isfinite(args.height):
        raise InputError("--height: must be finite")
    fld = make_field(np.radians(args.latitude), args.height, args.model, args.ellipsoid)
    if args.mjcf:
        # start-up: imported when the command runs, not when the parser is built
        from testbed.world.simulation import plugin_config

        for key, value in plugin_config(fld).items():
            print(f'        <config key="{key}" value="{value}"/>')
        return 0
    out = {
        "frame": "ENU",
        "units": "s^-2",
        "model": args.model,
        "ellipsoid": args.ellipsoid,
        "latitude_deg": args.latitude,
        "height_m": args.height,
        "T_J": fld.T_normal.tolist(),
    }
    print(json.dumps(out, indent=2))
    return 0
