"""The shape shared by every subcommand of the ``gradnav`` and ``testbed`` command lines.

Each subcommand is a module with

``add_parser(subparsers) -> argparse.ArgumentParser``
    registers its parser and ``set_defaults(func=run)``;
``run(args) -> int``
    does the work and returns the exit status (0).

Errors take one path (:func:`dispatch`): an :class:`~gradnav.exceptions.InputError`
(bad input, including a CAN bus that cannot be opened) is one line on stderr and exit
status 2; Ctrl-C (SIGINT) and SIGTERM are one line and 130 / 143
(:mod:`gradnav.interrupts`: the command keeps what ran, cut at a sample, and says so on
that line); anything else is a bug and keeps its traceback (exit 1). Bus options are
python-can's own (``-i/-c/-b``, ``--fd``, ``--data-bitrate``, ``--bus-kwargs``, then
``CAN_INTERFACE``/``CAN_CHANNEL`` and python-can's configuration file), opened by
:func:`open_bus`.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable, Sequence

import can
import can.cli

from gradnav import __version__, interrupts
from gradnav.exceptions import BusError, InputError, Interrupted


def build_parser(prog: str, package: str, commands: Sequence[str], doc: str):
    """Build a parser whose subcommands are the modules ``package.<name>``."""
    parser = argparse.ArgumentParser(prog=prog, description=doc.replace("``", ""))
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in commands:
        importlib.import_module(f"{package}.{name}").add_parser(sub)
    return parser


def dispatch(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse ``argv``, run the chosen subcommand, turn bad input into one line (exit 2)."""
    args = parser.parse_args(argv)
    head = f"{parser.prog} {args.command}"
    try:
        with interrupts.handling():
            status = int(args.func(args) or 0)
            # a signal whose raise the interpreter swallowed (in a weakref callback or a
            # __del__) still ends the run as interrupted, never as a success
            signum = interrupts.received()
            if signum is not None:
                raise Interrupted(signum, "the run went on to its end")
            return status
    except InputError as exc:
        # Plain print, not rich: rich would wrap the line and read "[..]" as markup.
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"{head}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        stop = exc if isinstance(exc, Interrupted) else Interrupted()
        print(f"{head}: {stop.what}" + (f": {stop.detail}" if stop.detail else ""),
              file=sys.stderr)
        return stop.exit_status


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """python-can's bus options (``-i/-c/-b``, ``--fd``, ...), as its own tools take them."""
    can.cli.add_bus_arguments(parser)


def bus_given(args: argparse.Namespace) -> bool:
    """Whether ``-i`` or ``-c`` was given on the command line."""
    return any(getattr(args, k, None) is not None for k in ("interface", "channel"))


def bus_config(args: argparse.Namespace) -> dict | None:
    """The bus python-can would open for ``-i/-c`` in ``args``, or None.

    Command line first, then the ``CAN_INTERFACE``/``CAN_CHANNEL`` environment, then
    python-can's configuration file, as python-can's own tools resolve them; None when
    none of them names an interface.
    """
    given = {k: getattr(args, k) for k in ("interface", "channel")
             if getattr(args, k, None) is not None}
    try:
        cfg = can.util.load_config(config=given)
    except (can.CanInterfaceNotImplementedError, KeyError, ValueError):
        return None
    return cfg if cfg.get("interface") else None


def open_bus(args: argparse.Namespace, profile=None, **kwargs: object):
    """Open the bus named by python-can's bus options in ``args``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a parser that got :func:`add_bus_arguments`.
    profile : gradnav.bus.profiles.FrameProfile, optional
        The frames it will carry: a CAN FD profile opens it FD-capable, ``--fd`` given
        or not.
    **kwargs
        Extra ``can.Bus`` options.

    Returns
    -------
    can.BusABC

    Raises
    ------
    BusError
        One line naming the interface, the channel and the cause (exit status 2 in
        every command).
    """
    cfg = bus_config(args)
    if cfg is None:
        raise BusError("no CAN interface: give -i/-c, set CAN_INTERFACE/CAN_CHANNEL or "
                       "write python-can's config file")
    where = f"interface {cfg['interface']!r}, channel {cfg.get('channel')!r}"
    if profile is not None and profile.fd:
        kwargs.setdefault("fd", True)
    try:
        return can.cli.create_bus_from_namespace(args, **kwargs)
    except (argparse.ArgumentError, can.CanError, OSError) as exc:
        cause = exc.__cause__ if exc.__cause__ is not None else exc
        raise BusError(f"cannot open CAN bus ({where}): {cause}") from cause


def positive_float(text: str) -> float:
    """Parse a finite number > 0 (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def whole_number(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


#: A random seed, a whole number >= 0 (an argparse type).
seed = whole_number(0)
#: A count, a whole number >= 1 (an argparse type).
count = whole_number(1)
