"""A device under test for the tests: a navigator that answers a fixed attitude.

Once per 10 samples, on the first SYNC of each ten it reads (decoded with cantools and
the DBC, as any device would; the kernel filters out every other frame, as a real board's
acceptance filter does), it answers, with the packaged encoder (checked against cantools
in test_navframes), the same attitude with sigma 10" / 20'. A SYNC lost to a busy host
delays that answer by a sample; it does not lose it. It runs as a thread on the
in-process bus or, as a script, as its own process on a real one::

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
        self.sync = cantools.database.load_file(packaged_dbc()).get_message_by_name("SYNC")
        self.bus = can.Bus(interface=interface, channel=channel, can_filters=[
            {"can_id": self.sync.frame_id, "extended": self.sync.is_extended_frame,
             "can_mask": 0x1FFFFFFF if self.sync.is_extended_frame else 0x7FF}])
        self.enc = NavEncoder("classic")
        self.mat, self.stop = mat_je, stop
        self.answered = 0
        self._tens = -1  # the last ten samples answered for

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is None or msg.arbitration_id != self.sync.frame_id:
                    continue
                k = self.sync.decode(msg.data)["SampleIndex"]
                if k // 10 == self._tens:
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
