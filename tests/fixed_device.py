"""A device under test for the tests: a navigator that answers a fixed attitude.

Once per 10 samples, for the first sample of each ten whose SYNC it reads (decoded with
cantools and the DBC, as any device would), once that sample's last reading frame has
come (an answer before it would be ahead of its data; the kernel filters out every other
frame, as a real board's acceptance filter does), it answers, with the packaged encoder
(checked against cantools in test_navframes), the same attitude with sigma 10" / 20'. A
SYNC lost to a busy host delays that answer by a sample; it does not lose it. It runs
as a thread on the in-process bus or, as a script, as its own process on a real one::

    python fixed_device.py socketcan vcan0 answer.npy SECONDS
"""

from __future__ import annotations

import sys
import threading

import can
import cantools
import numpy as np

from gradnav.bus.frames import packaged_dbc
from gradnav.bus.navframes import NavEncoder
from gradnav.solution import NavSolution, NavStatus


class FixedDevice(threading.Thread):
    """Answers ``mat_je`` (3, 3) on ``interface``/``channel`` until ``stop`` is set."""

    def __init__(self, interface: str, channel: str, mat_je: np.ndarray,
                 stop: threading.Event) -> None:
        super().__init__(daemon=True)
        db = cantools.database.load_file(packaged_dbc())
        self.sync, self.last = db.get_message_by_name("SYNC"), db.get_message_by_name("NM3_Z")
        self.bus = can.Bus(interface=interface, channel=channel, can_filters=[
            {"can_id": m.frame_id, "extended": m.is_extended_frame,
             "can_mask": 0x1FFFFFFF if m.is_extended_frame else 0x7FF}
            for m in (self.sync, self.last)])
        self.enc = NavEncoder("classic")
        self.mat, self.stop = mat_je, stop
        self.answered = 0
        self._tens = -1  # the last ten samples answered for
        self._k: int | None = None  # the newest SYNC's sample

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is None:
                    continue
                if msg.arbitration_id == self.sync.frame_id:
                    self._k = self.sync.decode(msg.data)["SampleIndex"]
                    continue
                k = self._k
                if (msg.arbitration_id != self.last.frame_id or k is None
                        or k // 10 == self._tens):
                    continue
                self._tens = k // 10
                sol = NavSolution.from_mat_je(k, NavStatus.NAVIGATING, self.mat,
                                              sigma_vertical_arcsec=10.0,
                                              sigma_azimuth_arcmin=20.0)
                for frame in self.enc.encode(sol):
                    self.bus.send(frame)
                self.answered += 1
        finally:
            self.bus.shutdown()


if __name__ == "__main__":
    interface, channel, answer, seconds = sys.argv[1:5]
    stop = threading.Event()
    dev = FixedDevice(interface, channel, np.load(answer), stop)
    dev.start()
    print("listening", flush=True)
    dev.join(float(seconds))
    stop.set()
    dev.join(5)
