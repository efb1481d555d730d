"""Shared machinery of the ``gradnav`` and ``testbed`` command lines.

Each subcommand is a module with ``add_parser(subparsers)`` (which registers its parser
and ``set_defaults(func=run)``) and ``run(args) -> int``. Errors the user can fix come
out as one line on stderr with exit status 2; anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gradnav.exceptions import InputError

#: Bad input from a command line: one line, exit status 2.
UserError = InputError


def build_parser(prog: str, package: str, commands: Sequence[str], doc: str):
    """Build a parser whose subcommands are the modules ``package.<name>``."""
    from gradnav import __version__

    parser = argparse.ArgumentParser(prog=prog, description=doc.replace("``", ""))
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in commands:
        importlib.import_module(f"{package}.{name}").add_parser(sub)
    return parser


def error_line(prog: str, msg: str) -> None:
    """Print a one-line error as ``prog: msg`` on stderr.

    Plain ``print``, not rich: rich would wrap the line and read ``[..]`` as markup.
    """
    print(f"{prog}: {msg}", file=sys.stderr)


def dispatch(
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    user_errors: tuple[type[BaseException], ...] = (),
) -> int:
    """Parse ``argv``, run the chosen subcommand, turn user errors into one line."""
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, FileNotFoundError, *user_errors) as exc:
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted", file=sys.stderr)
        return 130


def bus_config(args: argparse.Namespace) -> dict | None:
    """The bus python-can would open for ``-i/-c`` in ``args``, or None.

    Command line first, then the ``CAN_INTERFACE``/``CAN_CHANNEL`` environment, then
    python-can's configuration file, as python-can's own tools resolve them; None when
    none of them names an interface.
    """
    import can

    given = {k: getattr(args, k) for k in ("interface", "channel")
             if getattr(args, k, None) is not None}
    try:
        cfg = can.util.load_config(config=given)
    except (can.CanInterfaceNotImplementedError, KeyError, ValueError):
        return None
    return cfg if cfg.get("interface") else None


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (an argparse type)."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def seed(text: str) -> int:
    """Parse a random seed, a whole number >= 0 (an argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value
