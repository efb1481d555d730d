"""``testbed``: the command line of the simulated world."""

from __future__ import annotations

import sys

from gradnav._cli import build_parser, dispatch

COMMANDS: tuple[str, ...] = ("field", "simulate", "run", "hil")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``testbed`` console script."""
    from testbed.plugin import PluginError
    from testbed.scenario import ScenarioError

    parser = build_parser("testbed", "testbed.commands", COMMANDS, __doc__.splitlines()[0])
    return dispatch(parser, argv, (ScenarioError, PluginError))


if __name__ == "__main__":
    sys.exit(main())
