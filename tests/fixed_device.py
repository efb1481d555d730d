"""A device under test for the tests: a navigator that answers a fixed attitude.

For every 10th SYNC it reads (decoded with cantools and the DBC, as any device would) it
answers, with the packaged encoder (checked against cantools in test_navframes), the
same attitude with sigma 10" / 20'. It runs as a thread on the in-process bus or, as a
script, as its own process on a real one::

    python fixed_device.py socketcan vcan0 answer.npy SECONDS
"""

from __future__ import annotations

import sys
import threading

import can
import cantools
import numpy as np

from gradnav.frames import packaged_dbc
from gradnav.navframes import NavEncoder
from gradnav.solution import NavSolution, NavStatus


class FixedDevice(threading.Thread):
    """Answers ``mat_je`` (3, 3) on ``interface``/``channel`` until ``stop`` is set."""

    def __init__(self, interface: str, channel: str, mat_je: np.ndarray,
                 stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.bus = can.Bus(interface=interface, channel=channel)
        self.sync = cantools.database.load_file(packaged_dbc()).get_message_by_name("SYNC")
        self.enc = NavEncoder("classic")
        self.mat, self.stop = mat_je, stop
        self.answered = 0

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is None or msg.arbitration_id != self.sync.frame_id:
                    continue
                k = self.sync.decode(msg.data)["SampleIndex"]
                if k % 10:
                    continue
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
