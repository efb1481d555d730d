"""``gradnav dbc``: print the path of the packaged DBC, for third-party tools.

For example ``cantools decode "$(gradnav dbc)" < capture.log`` or
``cantools dump "$(gradnav dbc)"``.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``dbc`` subcommand to ``subparsers``."""
    p = subparsers.add_parser("dbc", help="print the path of the DBC file defining every frame",
                              description=__doc__.split("\n\n")[0])
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Print the path."""
    from importlib import resources

    print(resources.files("gradnav.data").joinpath("gradnav.dbc"))
    return 0
