"""``gradnav``: the navigator's command line (listen, estimate, navigate live, calibrate)."""

from __future__ import annotations

import sys

from gradnav.cliutil import build_parser, dispatch

COMMANDS: tuple[str, ...] = ("listen", "estimate", "navigate", "calibrate", "paper_table",
                             "dbc")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gradnav`` console script."""
    parser = build_parser("gradnav", "gradnav.commands", COMMANDS, __doc__.splitlines()[0])
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
