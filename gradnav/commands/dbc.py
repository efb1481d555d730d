"""``gradnav dbc``: print the path of the DBC of a frame profile, for third-party tools.

For example ``cantools decode "$(gradnav dbc)" < capture.log`` or
``cantools dump "$(gradnav dbc)"``; ``--profile NAME`` names a registered profile that
brings its own DBC (default: the packaged one, which the built-in profiles share).
"""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``dbc`` subcommand to ``subparsers``."""
    # start-up: imported only when this command's parser is built
    from gradnav.bus.profiles import add_profile_argument

    p = subparsers.add_parser("dbc", help="print the path of the DBC file defining every frame",
                              description=__doc__.split("\n\n")[0])
    add_profile_argument(p, fd_shorthand=False)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Print the path."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.bus.frames import packaged_dbc
    from gradnav.bus.profiles import get_profile

    profile = get_profile(args.profile) if args.profile is not None else None
    print(packaged_dbc() if profile is None or profile.dbc is None else profile.dbc)
    return 0
