"""A ``testbed hil`` run's traffic log and its navigator processes.

The log of an in-process run (every frame on the bus, the device's answers included)
and the candump-like capture of a real bus, each written under a temporary name and
renamed when whole; and the navigators started as their own processes on a real bus.
"""

from __future__ import annotations

import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from gradnav.exceptions import (
    BusError,
    GradnavError,
    InputError,
    OutputError,
)
from testbed.bus.streaming import StagedLog


class TrafficLog(can.Listener):
    """The candump log of an in-process run: every frame on the bus, in bus order.

    The streamer writes the readings (stamped with the nominal sample schedule); the
    scorer adds every other frame it reads (the device's answers), stamped just after
    the newest frame logged, so that the log's times never go back.
    """

    def __init__(self, path: Path) -> None:
        self._log = StagedLog(path)  # renamed when whole (or cut at a sample)
        self._last = -np.inf

    def on_message_received(self, msg: can.Message) -> None:
        """Log a frame the streamer sent (stamped on the nominal schedule)."""
        self._last = max(self._last, msg.timestamp)
        self._write(msg)

    def _write(self, msg: can.Message) -> None:
        self._log.write((msg,))

    def answer(self, msg: can.Message) -> None:
        """Log a frame another node sent, after the newest frame logged."""
        stamp = self._last + 1e-6 if np.isfinite(self._last) else msg.timestamp
        self._last = stamp
        self._write(can.Message(
            timestamp=stamp, arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id, is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch, data=msg.data, is_rx=True))

    def close(self, keep: bool) -> None:
        """Stop; rename into place if ``keep``, else remove."""
        self._log.close(keep)


@dataclass
class NavProcess:
    """A navigator process and its stderr, read by one thread (never by two)."""

    proc: subprocess.Popen
    lines: list[str]
    pump: threading.Thread

    def kill(self) -> None:
        """Kill the process and reap it."""
        self.proc.kill()
        self.proc.wait()


def start_process(cmd: list[str], what: str, interface: str, channel: str,
           wait: bool = True) -> NavProcess:
    """Start a navigator process and wait for its "listening on" line.

    Not ``wait``: a device that joins a running bus starts as it would, while the world
    goes on.
    """
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    ready = threading.Event()
    lines: list[str] = []

    def pump() -> None:
        for line in proc.stderr:
            lines.append(line)
            if "listening on" in line:
                ready.set()

    p = NavProcess(proc, lines, threading.Thread(target=pump, daemon=True))
    p.pump.start()
    deadline = time.monotonic() + 60
    while wait and not ready.wait(0.1):
        if proc.poll() is not None or time.monotonic() > deadline:
            p.kill()
            why = "".join(lines).strip().splitlines()
            raise BusError(f"{what} did not start on {interface} {channel}: "
                           + (why[-1] if why else "no output"))
    return p


def finish_process(p: NavProcess, what: str, timeout: float) -> None:
    """Wait for a navigator process; its refusal is one line, its crash a traceback."""
    proc = p.proc
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        raise GradnavError(f"{what} did not finish within {timeout:g} s") from None
    p.pump.join(5)  # its stderr to the end
    lines = p.lines
    if proc.returncode == 2:  # its input was refused: one line, the user's to act on
        why = "".join(lines).strip().splitlines()
        raise InputError(why[-1] if why else f"{what} refused its input")
    if proc.returncode != 0:  # a crash: keep its traceback for whoever debugs it
        raise GradnavError(f"{what} failed ({proc.returncode}):\n"
                           + "".join(lines)[-3000:].strip())


class TrafficCapture:
    """The traffic as candump would record it, written under a temporary name.

    :meth:`close` renames it into place (``keep``: the run ended or was stopped between
    two samples) or removes it (the run failed); a write that fails is one
    :class:`~gradnav.exceptions.OutputError` naming the log.
    """

    def __init__(self, bus: can.BusABC, path: Path) -> None:
        self.bus, self.path = bus, path
        self.log = StagedLog(path)
        self.notifier = can.Notifier(bus, [self.log.writer], timeout=0.05)

    def close(self, keep: bool) -> None:
        """Stop; rename into place if ``keep``, else remove."""
        time.sleep(0.1)  # the last frames sent reach the capture socket
        self.notifier.stop()
        self.bus.shutdown()
        failed = self.notifier.exception  # a write error in the notifier's thread
        if isinstance(failed, OSError):
            self.log.close(False)
            raise OutputError(f"{self.path}: cannot write: {failed.strerror or failed}")
        self.log.close(keep)
