"""A navigator under test written from the DBC alone: python-can, cantools, numpy; no gradnav.

Everything it knows of the bus comes from ``gradnav.dbc``: the frames' IDs, layouts and
scales (cantools), the Data IDs (the ``E2E_DataID`` attributes), and, from the comments,
the E2E rules (AUTOSAR P01: CRC-8 with polynomial 0x1D, start and XOR 0x00, over the Data
ID's low and high byte, the implicit header ``k mod 256`` for every navigator frame but
the head, then the payload without its CRC byte; ``Counter = n mod 15``) and the attitude
convention (``C = Rz(90 - Azimuth) Ry(-Pitch) Rx(Roll)``, C body to east-north-up; the
angles by ``atan2(C[0][0], C[1][0])``, ``asin(C[2][0])``, ``atan2(C[2][1], C[2][2])``). If
the comments did not say enough, the testbed would not decode this device's answers.

It answers for every tenth sample k, once k's last reading frame (``NM3_Z``) is on the
bus, the truth of sample k (from a
``truth.npz`` that ``testbed simulate`` wrote for the same scenario, seed and duration)
turned by an error, with a stated sigma:

``honest``
    errors drawn from the sigma it states (2" vertical, 1' azimuth);
``wrong``
    5 deg of azimuth off, stating 1" (and 1" of azimuth): confidently wrong;
``stop``
    honest, and silent from 10 s on;
``ahead``
    honest, but ahead of its data: once sample k's readings are out it answers for
    sample k + 50, half a second before that sample's SYNC and readings go out (a
    device that mislabels its epochs, or extrapolates and says it measured);
``badcrc``
    honest, every CRC wrong.

In-process it is a thread (:class:`DbcDevice`); on a real bus a script::

    python dbc_device.py socketcan vcan0 DBC TRUTH.npz MODE SECONDS
"""

from __future__ import annotations

import math
import sys
import threading

import can
import cantools
import numpy as np

MODES = ("honest", "wrong", "stop", "ahead", "badcrc")
ARCSEC = math.pi / 180 / 3600
#: How many samples ahead of its data the ``ahead`` device names.
AHEAD = 50


def _crc8(data: bytes, poly: int = 0x1D) -> int:
    """CRC-8, MSB first, start 0x00, no final XOR (E2E P01 as the DBC comment states)."""
    reg = 0
    for byte in data:
        reg ^= byte
        for _ in range(8):
            reg = ((reg << 1) ^ poly) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
    return reg


def _rot(axis: str, deg: float) -> np.ndarray:
    """The DBC comment's Rx, Ry, Rz (right-handed), of an angle in degrees."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def angles(mat: np.ndarray) -> tuple[float, float, float]:
    """Azimuth, Pitch, Roll (deg) of C by the DBC comment's formulas."""
    az = math.degrees(math.atan2(mat[0][0], mat[1][0])) % 360.0
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, mat[2][0]))))
    roll = math.degrees(math.atan2(mat[2][1], mat[2][2]))
    return az, pitch, roll


def _axis_angle(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), Rodrigues."""
    th = float(np.linalg.norm(v))
    if th == 0:
        return np.eye(3)
    k = v / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


class DbcDevice(threading.Thread):
    """The device (module docstring) on ``interface``/``channel`` until ``stop`` is set."""

    SIGMA = {"honest": (2.0, 1.0), "wrong": (1.0, 1.0 / 60), "stop": (2.0, 1.0),
             "ahead": (2.0, 1.0), "badcrc": (2.0, 1.0)}

    def __init__(self, interface: str, channel: str, dbc: str, truth: str, mode: str,
                 stop: threading.Event, seed: int = 0) -> None:
        super().__init__(daemon=True)
        if mode not in MODES:
            raise ValueError(f"mode: one of {MODES}")
        self.db = cantools.database.load_file(dbc)
        self.sync = self.db.get_message_by_name("SYNC")
        self.last = self.db.get_message_by_name("NM3_Z")
        self.nav = [self.db.get_message_by_name(n) for n in (
            "NAV_STATUS", "NAV_AZIMUTH", "NAV_PITCH", "NAV_ROLL", "NAV_SIGMA", "NAV_RATE_X",
            "NAV_RATE_Y", "NAV_RATE_Z")]
        self.data_id = {m.name: int(m.dbc.attributes["E2E_DataID"].value) for m in self.nav}
        self.truth = np.load(truth)["mat_je"]
        self.h = float(np.load(truth)["t"][1] - np.load(truth)["t"][0])
        self.mode, self.stop = mode, stop
        self.rng = np.random.default_rng(seed)
        self.bus = can.Bus(interface=interface, channel=channel, can_filters=[
            {"can_id": m.frame_id, "can_mask": 0x7FF, "extended": False}
            for m in (self.sync, self.last)])
        self.epoch = 0
        self.answered = 0
        self._k: int | None = None  # the newest SYNC's sample
        self._tens = -1

    def answer_for(self, k: int) -> dict[str, float]:
        """The signals of the answer about sample k."""
        sv, sa = self.SIGMA[self.mode]
        true = self.truth[k]
        if self.mode == "wrong":
            err = np.array([0.0, 0.0, -math.radians(5.0)])  # 5 deg turn about up
        else:  # tilt split evenly east/north (RMS sv), a turn about up of sigma sa
            tilt = self.rng.normal(0, sv / math.sqrt(2), 2) * ARCSEC
            err = np.array([tilt[0], tilt[1], self.rng.normal(0, sa) * ARCSEC * 60])
        est = _axis_angle(err) @ true
        az, pitch, roll = angles(est)
        return {"NavSampleIndex": k, "Status": "Navigating", "Azimuth": az, "Pitch": pitch,
                "Roll": roll, "SigmaVertical": sv, "SigmaAzimuth": sa,
                "RateX": 0.0, "RateY": 0.0, "RateZ": 0.0}

    def frames(self, values: dict[str, float]) -> list[can.Message]:
        """The epoch's frames, E2E P01 as the DBC's comments say."""
        k = int(values["NavSampleIndex"])
        out = []
        for m in self.nav:
            sig = {s.name: values[s.name] for s in m.signals if s.name in values}
            sig["Counter"], sig["CRC"] = self.epoch % 15, 0
            data = bytearray(m.encode(sig, strict=False))
            did = self.data_id[m.name]
            head = "NavSampleIndex" in sig
            prefix = bytes([did & 0xFF, did >> 8]) + (b"" if head else bytes([k % 256]))
            crc = _crc8(prefix + bytes(data[1:]))
            data[0] = crc ^ (0x01 if self.mode == "badcrc" else 0)
            out.append(can.Message(arbitration_id=m.frame_id, is_extended_id=False, data=data))
        self.epoch += 1
        return out

    def _send(self, k: int) -> None:
        if k // 10 == self._tens or k >= len(self.truth):
            return
        if self.mode == "stop" and k * self.h >= 10.0:
            return
        self._tens = k // 10
        for msg in self.frames(self.answer_for(k)):
            self.bus.send(msg)
        self.answered += 1

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is None:
                    continue
                if msg.arbitration_id == self.sync.frame_id:
                    try:
                        self._k = int(self.sync.decode(msg.data)["SampleIndex"])
                    except (ValueError, KeyError, cantools.database.DecodeError):
                        self._k = None
                elif msg.arbitration_id == self.last.frame_id and self._k is not None:
                    self._send(self._k + AHEAD if self.mode == "ahead" else self._k)
        finally:
            self.bus.shutdown()


if __name__ == "__main__":
    interface, channel, dbc, truth, mode, seconds = sys.argv[1:7]
    stop = threading.Event()
    dev = DbcDevice(interface, channel, dbc, truth, mode, stop)
    dev.start()
    print("listening", flush=True)
    dev.join(float(seconds))
    stop.set()
    dev.join(5)
    print(f"answered {dev.answered}", flush=True)
