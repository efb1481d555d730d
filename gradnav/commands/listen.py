"""``gradnav listen``: watch the newtonmeter traffic and its health.

Reads a live bus (python-can's ``-i/-c/-b``, ``CAN_INTERFACE``/``CAN_CHANNEL``, config
file) or a log file (``--log``, anything ``can.LogReader`` reads), rebuilds samples of
one frame profile (``--profile NAME``, default ``classic``; ``--fd`` is short for
``--profile fd``) with :class:`gradnav.bus.receiver.Receiver` and shows the sample rate, the
bus load and the health counters in a live table; ``--json`` writes them at the end.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import can
import can.cli
import numpy as np
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table

from gradnav import interrupts
from gradnav.bus.busreader import BusReader
from gradnav.bus.logs import log_frames
from gradnav.bus.profiles import add_profile_argument, profile_from_args
from gradnav.bus.receiver import Receiver
from gradnav.bus.rxstats import ReceiverStats
from gradnav.cliutil import add_bus_arguments, bus_given, open_bus, positive_float
from gradnav.exceptions import BusError, InputError, LogError
from gradnav.record import check_writable, save_npz, write_json
from gradnav.samples import Gap, Sample


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``listen`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "listen",
        help="show sample rate, bus load and health counters of the newtonmeter frames",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_bus_arguments(p)
    add_profile_argument(p)
    p.add_argument("--log", type=Path, metavar="FILE",
                   help="read a log file (.log candump, .asc, .blf, ...) instead of a bus")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the final counters here")
    p.add_argument("--duration", type=positive_float, metavar="S",
                   help="stop after S seconds (wall clock on a bus, frame time in a log)")
    p.add_argument("--sample-step", type=float, default=0.01, metavar="H",
                   help="sample period h, s (default 0.01)")
    p.add_argument("--silence-periods", type=float, default=10.0, metavar="N",
                   help="count a pause longer than N periods as a silence (default 10)")
    p.add_argument("--window", type=int, default=2, metavar="N",
                   help="samples of reordering tolerated before a sample is lost (default 2)")
    p.add_argument("--samples", type=Path, metavar="FILE.npz",
                   help="save the received samples (index, t, specific_force, status) and gaps")
    p.add_argument("--idle", type=positive_float, metavar="S",
                   help="on a bus, stop S seconds after the last frame (counted from the first)")
    p.add_argument("--quiet", action="store_true", help="no live table, only the final one")
    p.set_defaults(func=run)
    return p


class _Rates:
    """Sample rate, frame rate and bus load over the last ~2 s of frame time."""

    def __init__(self, span: float = 2.0) -> None:
        self.span = span
        self.hist: deque[tuple[float, int, int, float]] = deque()

    def update(self, st: ReceiverStats) -> tuple[float, float, float]:
        if st.last_timestamp is None:
            return 0.0, 0.0, 0.0
        self.hist.append((st.last_timestamp, st.samples, st.received, st.bus_time_s))
        while len(self.hist) > 2 and self.hist[-1][0] - self.hist[1][0] >= self.span:
            self.hist.popleft()
        (t0, s0, f0, b0), (t1, s1, f1, b1) = self.hist[0], self.hist[-1]
        dt = t1 - t0
        if dt <= 0:  # one snapshot only (e.g. the final table): whole-run averages
            span = st.span_s
            if span <= 0:
                return 0.0, 0.0, 0.0
            return st.samples / span, st.received / span, st.bus_time_s / span
        return (s1 - s0) / dt, (f1 - f0) / dt, (b1 - b0) / dt


def _table(source: str, st: ReceiverStats, rates: tuple[float, float, float],
           silent_s: float) -> Group:
    sr, fr, load = rates
    top = Table(title=f"gradnav listen: {source}", show_header=False)
    top.add_column("quantity")
    top.add_column("value", justify="right")
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(st.rejected.items())) or "none"
    for name, value in (
        ("sample rate", f"{sr:.1f} Hz"),
        ("frame rate", f"{fr:.0f} frames/s"),
        ("bus load", f"{100 * load:.1f} %"),
        ("samples", f"{st.samples} (index {st.first_index}..{st.last_index})"),
        ("missing samples", f"{st.missing_samples} in {st.gaps} gaps"),
        ("duplicates", f"{st.duplicates}"),
        ("out of order", f"{st.out_of_order}"),
        ("CRC failures", f"{st.crc_failures}"),
        ("counter jumps", f"{st.counter_jumps}"),
        ("saturated / invalid readings", f"{st.saturated_readings} / {st.invalid_readings}"),
        ("silences", f"{st.silences} (longest {st.longest_silence_s:.3f} s, now {silent_s:.1f} s)"),
        ("unknown IDs / wrong length", f"{st.unknown_ids} / {st.wrong_length}"),
        ("frames received = used + rejected + pending",
         f"{st.received} = {st.used} + {st.rejected_total} + {st.pending}"),
        ("rejected by reason", rejected),
    ):
        top.add_row(name, value)
    per = Table(title="per newtonmeter")
    per.add_column("")
    for name in ("SYNC", "NM0", "NM1", "NM2", "NM3"):
        per.add_column(name, justify="right")
    chans = [st.sync, *st.newtonmeters]
    for field in ("frames", "used", "crc_failures", "wrong_length", "duplicates",
                  "out_of_order", "counter_jumps", "missing_samples", "saturated_readings",
                  "invalid_readings"):
        per.add_row(field.replace("_", " "), *(str(getattr(c, field)) for c in chans))
    return Group(top, per)


def _report(source: str, rx: Receiver, bitrate: float, data_bitrate: float) -> dict[str, object]:
    st = rx.stats
    span = st.span_s
    return {
        "source": source,
        "profile": rx.profile.name,
        "fd": rx.profile.fd,
        "sample_step": rx.h,
        "bitrate": bitrate,
        "data_bitrate": data_bitrate if rx.profile.fd else None,
        "sample_rate_hz": st.samples / span if span > 0 else 0.0,
        "frames_per_s": st.received / span if span > 0 else 0.0,
        "bus_load": st.bus_time_s / span if span > 0 else 0.0,
        "stats": st.to_dict(),
        "open_samples": rx.open_samples,
    }


def run(args: argparse.Namespace) -> int:
    """Run ``gradnav listen``; 0 (bad input and bus failures raise: exit 2)."""
    if args.log is not None and bus_given(args):
        raise InputError("give either -i/-c (a bus) or --log FILE, not both")
    if args.log is not None and not args.log.is_file():
        raise InputError(f"--log {args.log}: no such file")
    if args.json is not None:
        check_writable(args.json, option="--json")
    if args.samples is not None:
        check_writable(args.samples, option="--samples", suffix=".npz")
    profile = profile_from_args(args)  # unknown name: UnknownNameError, one line, exit 2
    bitrate = getattr(args, "bitrate", None) or profile.bitrate
    data_bitrate = getattr(args, "data_bitrate", None) or profile.data_bitrate
    try:
        rx = Receiver(profile, sample_step=args.sample_step, window=args.window,
                      silence_periods=args.silence_periods, bitrate=bitrate,
                      data_bitrate=data_bitrate)
    except ValueError as exc:  # --sample-step, --window, --silence-periods out of range
        raise InputError(str(exc)) from None
    # The bus before the live table: a bus that does not open is one line, not a table
    # of zeros.
    # (an FD profile needs an FD-capable bus, --fd given or not)
    bus = open_bus(args, profile) if args.log is None else None
    source = str(args.log) if args.log is not None else str(bus.channel_info)
    samples: list[Sample] = []
    gaps: list[Gap] = []

    def keep(events) -> None:
        if args.samples is not None:
            for ev in events:
                (samples if isinstance(ev, Sample) else gaps).append(ev)

    _receive(args, bus, rx, source, keep)
    if args.json is not None:
        write_json(args.json, _report(source, rx, bitrate, data_bitrate))
    if args.samples is not None:
        save_samples(args.samples, samples, gaps)
    return 0


def _receive(args: argparse.Namespace, bus: can.BusABC | None, rx: Receiver, source: str,
             keep: Callable) -> bool:
    """Feed the log or the bus to ``rx`` under the live table; True if interrupted."""
    console = Console()
    rates = _Rates()

    def view(now: float | None) -> Group:
        silent = rx.silent_for(now) if now is not None else 0.0
        return _table(source, rx.stats, rates.update(rx.stats), silent)

    live = None if args.quiet else Live(view(None), console=console, auto_refresh=False)
    next_draw = 0.0

    def draw(now: float | None) -> None:
        nonlocal next_draw
        if live is not None and time.monotonic() >= next_draw:
            live.update(view(now), refresh=True)
            next_draw = time.monotonic() + 0.25

    if live is not None:
        live.start()
    interrupted = False
    try:
        if args.log is not None:
            t_end = None
            for msg in log_frames(args.log):
                if args.duration is not None:
                    t_end = msg.timestamp + args.duration if t_end is None else t_end
                    if msg.timestamp > t_end:
                        break
                keep(rx.feed(msg))
                draw(rx.stats.last_timestamp)
        else:
            _listen_bus(args, bus, rx, draw, keep)
    except KeyboardInterrupt:
        # Samples still open were cut by the interrupt, not lost on the bus: they stay
        # pending (received = used + rejected + pending), never counted as missing.
        interrupted = True
        interrupts.acknowledge()  # Ctrl-C is how a listener ends
    finally:
        if bus is not None:
            bus.shutdown()
        if not interrupted:
            keep(rx.flush())
        if live is not None:
            live.update(view(None), refresh=True)
            live.stop()
        else:
            console.print(view(None))
    if interrupted:  # Ctrl-C is how a listener ends: said, not an error
        console.print(f"interrupted: {rx.open_samples} samples still open "
                      f"({rx.stats.pending} frames pending), not counted as lost")
    elif args.log is not None:
        why = rx.why_no_samples()
        if why is not None:
            raise LogError(f"{args.log}: {why}")
    return interrupted


def save_samples(path: Path, samples: list[Sample], gaps: list[Gap]) -> None:
    """Write received samples and gaps to an ``.npz`` file.

    Arrays: ``index`` (n,), ``t`` (n,) s, ``specific_force`` (n, 4, 3) m/s^2,
    ``status`` (n, 4, 3) and ``gaps`` (m, 2) = (first index, count).
    """
    save_npz(
        path,
        index=np.array([s.index for s in samples], dtype=np.int64),
        t=np.array([s.t for s in samples], dtype=float),
        specific_force=np.array([s.specific_force for s in samples], dtype=float).reshape(-1, 4, 3),
        status=np.array([s.status for s in samples]).reshape(-1, 4, 3),
        gaps=np.array([(g.first_index, g.count) for g in gaps], dtype=np.int64).reshape(-1, 2),
    )


def _listen_bus(args: argparse.Namespace, bus: can.BusABC, rx: Receiver,
                draw: Callable[[float | None], None], keep: Callable) -> None:
    reader = BusReader(bus, rx).start()
    # A line a supervising process (or person) can wait for: frames sent from now on are
    # received.
    print(f"gradnav listen: listening on {bus.channel_info}", file=sys.stderr, flush=True)
    try:
        for ev in reader.events(duration=args.duration, idle=args.idle):
            if ev is not None:
                keep((ev,))
            draw(time.time())
    except can.CanError as exc:
        raise BusError(f"{bus.channel_info}: {exc}") from exc
    finally:
        reader.stop()  # the notifier must stop before the bus shuts down
