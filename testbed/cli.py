"""``testbed``: the command line of the simulated world."""

from __future__ import annotations

import sys

from gradnav.cliutil import build_parser, dispatch

COMMANDS: tuple[str, ...] = ("field", "simulate", "run", "hil", "verify", "campaign",
                             "campaign_report", "vcan")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``testbed`` console script."""
    parser = build_parser("testbed", "testbed.commands", COMMANDS, __doc__.splitlines()[0])
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
