"""``testbed vcan -- COMMAND ...``: run any command with a real SocketCAN ``vcan0``.

Two routes, the same ones the test suite takes (:mod:`testbed.socketcan_uml`):

* this kernel has CAN and a ``vcan0`` exists or can be made (``ip link add dev vcan0
  type vcan``, as root): COMMAND runs here, directly, stdin included;
* otherwise (a container, a CI runner: ``AF_CAN`` fails) COMMAND runs inside the
  user-mode Linux guest, whose root file system is this one (same files, same venv,
  same working directory, same environment) and which has ``vcan0`` up with ``mtu 72``
  (CAN FD). Its stdin is empty. The first use fetches Debian's UML kernel (~35 MB,
  cached in ``~/.cache/gradnav-uml``); a boot takes a few seconds.

Either way COMMAND's stdout and stderr pass through as they come and its exit status
is ``testbed vcan``'s (127 if it cannot be found, 124 after ``--timeout``, 128 + N if
signal N killed it, as a shell would say). Where neither route works the reason is one
line on stderr, exit status 2.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

#: Default limit of one run, s.
TIMEOUT = 3600.0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "vcan",
        help="run COMMAND with a real SocketCAN vcan0 (in a user-mode Linux guest where "
        "this kernel has no CAN)",
        description="Run COMMAND with a real SocketCAN vcan0: here if this kernel has one "
        "(or may make one), else inside the user-mode Linux guest the tests use (same "
        "files, working directory and environment; stdin empty). COMMAND's output and "
        "exit status pass through.",
        usage="%(prog)s [--timeout S] -- COMMAND [ARG ...]",
    )
    p.add_argument("--timeout", type=float, default=TIMEOUT, metavar="S",
                   help=f"end COMMAND after S seconds, exit status 124 (default {TIMEOUT:.0f})")
    p.add_argument("argv", nargs=argparse.REMAINDER, metavar="COMMAND",
                   help="the command and its arguments, after --")
    p.set_defaults(func=run)
    return p


def _status(returncode: int) -> int:
    """A shell's exit status for a child's return code (a signal N: 128 + N)."""
    return 128 - returncode if returncode < 0 else returncode


def _fail(argv: list[str], why: str, status: int) -> int:
    print(f"testbed vcan: {argv[0]}: {why}", file=sys.stderr)
    return status


def _direct(argv: list[str], timeout: float) -> int:
    """Run ``argv`` here, stdio inherited."""
    try:
        proc = subprocess.Popen(argv)
    except FileNotFoundError:
        return _fail(argv, "command not found", 127)
    except PermissionError as exc:
        return _fail(argv, f"cannot run: {exc.strerror}", 126)
    try:
        return _status(proc.wait(timeout=timeout))
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return _fail(argv, f"timed out after {timeout:g} s", 124)
    except BaseException:  # Ctrl-C: the child got it too; do not leave it behind
        proc.kill()
        proc.wait()
        raise


def run(args: argparse.Namespace) -> int:
    """Run the command on this kernel's vcan0, or in the UML guest's."""
    # start-up: imported when the command runs, not when the parser is built
    from gradnav.exceptions import BusError, InputError
    from testbed.socketcan_uml import UMLError, available_vcan, in_uml_guest, run_in_uml

    argv = list(args.argv)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        raise InputError("no COMMAND: give it after --, e.g. testbed vcan -- candump vcan0")
    if not args.timeout > 0:
        raise InputError(f"--timeout: must be positive, got {args.timeout}")
    if available_vcan() is not None:
        return _direct(argv, args.timeout)
    if in_uml_guest():  # the guest made vcan0 at boot: it is gone or down
        raise BusError("inside the user-mode Linux guest, but its vcan0 is not usable")
    try:
        proc = run_in_uml(argv, timeout=args.timeout, cwd=os.getcwd(), stream=True,
                          text=False)
    except UMLError as exc:
        raise BusError(f"no vcan0: this kernel has no SocketCAN vcan0 (nor may this "
                       f"process make one), and the user-mode Linux guest failed: {exc}"
                       ) from None
    except subprocess.TimeoutExpired:
        return _fail(argv, f"timed out after {args.timeout:g} s (in the user-mode Linux "
                     "guest)", 124)
    return _status(proc.returncode)
