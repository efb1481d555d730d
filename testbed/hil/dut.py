"""The device under test: whatever navigator answers on the bus, scored live.

A navigator under test is any process (or, on the in-process bus, any participant) that
reads the readings' frames and answers with the navigator frames of the DBC
(:mod:`gradnav.bus.navframes`). The testbed does not know or care what it is: it listens for
those frames while the world steps (:mod:`testbed.world.live`) and scores each answer against
the truth *of the sample the answer names*, at the moment it arrives.

The score (:meth:`LiveScore.summary`) says what a HIL engineer asks first:

* a verdict (:data:`VERDICTS`, worst first): ``no answer`` (not one navigator frame);
  ``garbage`` (frames, but not one epoch that passed its E2E checks: the checks that
  failed are named); ``ahead of data`` (an answer for sample k arrived before k's last
  reading frame had gone out on the bus, or named a sample not streamed yet: the device
  cannot have used k's readings); ``no attitude`` (valid epochs, all initialising or in
  fault); ``inconsistent`` (hazardously misleading information: an answer with an
  attitude more than 5 sigma off, :data:`HMI_SIGMA`); ``stopped`` (a silence between
  answers, or at the end, longer than :data:`SILENCE_LIMIT_S`); else ``answered``;
* time to the first answer, and to the first with an attitude;
* time to 10' and to 1' of azimuth: from when on the azimuth error stays below;
* the last answer's errors, its sigma, and how often the errors were within 3 sigma;
* latency: the answer's sample against the sample being streamed when it arrived, s of
  sample time, and from when its sample went out to when it arrived, s of wall clock
  (the one that counts in real time, on SocketCAN);
* answers due and missing: one is due per ``1 / rate`` of sample time, at 0, 1/rate, ...
  up to the last sample's time (201 for 20 s at 10 Hz), missing are those due beyond the
  distinct samples answered for; of the missing, how many the device sent but the bus
  lost (counter jumps, incomplete epochs);
* silences: the longest time between two answers' arrivals and from the last one to
  the end of the stream, s of sample time (and wall clock);
* the pacing, where the world was paced at real time: how late each sample went out
  behind its schedule (p50, p99, max); past one sample step the wall-clock latency
  means little (:meth:`LiveScore.paced_late`).

The azimuth error is the heading difference (:func:`gradnav.attitude.azimuth_error_arcmin`),
the tilt is kept as its east and north components too (for the consistency tests of
:mod:`testbed.verify`). The verdict never waits for the device: the run lasts the
scenario's duration (plus a short grace for the last answers), whatever the device does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gradnav.attitude import ARCSEC, azimuth_error_arcmin, check_rotation, vertical_error_arcsec
from gradnav.live.navigate import DEFAULT_RATE_HZ
from gradnav.solution import NavSolution, NavStatus

__all__ = ["AZIMUTH_MARKS_ARCMIN", "HMI_SIGMA", "SILENCE_LIMIT_S", "VERDICTS", "LiveScore",
           "exit_status"]

#: Azimuth errors whose time-to-reach the score reports, arcmin.
AZIMUTH_MARKS_ARCMIN = (10.0, 1.0)
#: An answer with an attitude further off than this many of its sigmas is hazardously
#: misleading (HMI), in vertical or in azimuth.
HMI_SIGMA = 5.0
#: A silence longer than this (between answers, or at the end) stops the device, s.
SILENCE_LIMIT_S = 1.0
#: Every verdict, worst first; only ``answered`` is a pass (:func:`exit_status`).
VERDICTS = ("no answer", "garbage", "ahead of data", "no attitude", "inconsistent", "stopped",
            "answered")
#: The decoder's rejection counts, as the ``garbage`` verdict names them.
CHECK_NAMES = {
    "bad_crc": "CRC failures", "bad_counter": "counters out of range",
    "wrong_counter": "frames with another epoch's counter",
    "behind_bad_head": "frames behind a rejected head",
    "no_status": "frames with no head before them", "duplicate": "duplicates",
    "stale": "heads not newer than the last", "bad_value": "values out of the DBC range",
    "wrong_format": "frames of the wrong format (FD, ID, remote)",
    "wrong_length": "frames of the wrong length", "incomplete": "incomplete epochs",
}


def exit_status(live: dict[str, Any], dut: str) -> int:
    """``testbed hil``'s exit status: 3 unless the verdict is ``answered`` (0 without a device)."""
    return 3 if live and dut != "none" and live.get("verdict") != "answered" else 0


@dataclass
class _Answer:
    sample: int
    arrival: int
    wall: float
    stamp: float  # bus timestamp of the frame that completed it, s
    status: int
    vertical: float
    azimuth: float
    tilt: tuple[float, float]  # east, north components of the tilt error, arcsec
    sigma_vertical: float
    sigma_azimuth: float
    angles: tuple[float, float, float]  # azimuth, pitch, roll as answered, deg


@dataclass
class LiveScore:
    """Scores a device's answers as they arrive.

    Parameters
    ----------
    truth : callable
        ``truth(k) -> mat_je (3, 3)``: the true attitude at an already-stepped sample k
        (:meth:`testbed.world.live.LiveWorld.mat_je`).
    sample_step : float
        h, s.
    rate_hz : float
        The rate the device is expected to answer at (for the due count), Hz.
    sent_at : ndarray, shape (n,), optional
        When each sample went out (``time.monotonic()``; NaN before): an answer's
        wall-clock latency is from there (the arrival sample cannot say it for answers
        that come after the last sample went out).
    data_out : ndarray, shape (n,), optional
        Bus timestamp of each sample's last reading frame as the scorer's socket saw it
        (NaN until seen; filled by :mod:`testbed.hil.loop`, which reads that socket): an
        answer completed before it is ahead of its data.
    """

    truth: Callable[[int], NDArray[np.float64]]
    sample_step: float
    rate_hz: float = DEFAULT_RATE_HZ
    sent_at: NDArray[np.float64] | None = None
    data_out: NDArray[np.float64] | None = None
    answers: list[_Answer] = field(default_factory=list)
    future: int = 0
    """Answers naming a sample not yet streamed (a device cannot know it): not scored."""
    decoder_stats: dict[str, int] = field(default_factory=dict)
    lateness_s: NDArray[np.float64] | None = None
    """How late each sample went out behind the real-time schedule, s (paced runs only)."""
    device_error: str = ""
    """Why an in-process device under test stopped (its exception), if it did."""

    def add(self, sol: NavSolution, arrival: int, wall: float, stamp: float = math.nan
            ) -> None:
        """Score one answer, arrived while sample ``arrival`` was the newest streamed.

        ``stamp``: the bus timestamp of the frame that completed it (for the ahead-of-data
        check; NaN: not checked).
        """
        if not 0 <= sol.sample <= arrival:
            self.future += 1
            return
        vert = az = math.nan
        tilt = (math.nan, math.nan)
        if sol.has_attitude:
            true = check_rotation(self.truth(sol.sample))
            est = sol.mat_je
            vert = float(vertical_error_arcsec(est, true))
            az = float(azimuth_error_arcmin(est, true))
            d = est @ true.T  # I + Phi(e) for a small error rotation e (ENU)
            tilt = (float(-d[1, 2] / ARCSEC), float(d[0, 2] / ARCSEC))
        self.answers.append(_Answer(sol.sample, arrival, wall, float(stamp), int(sol.status),
                                    vert, az, tilt, sol.sigma_vertical_arcsec,
                                    sol.sigma_azimuth_arcmin,
                                    (sol.azimuth_deg, sol.pitch_deg, sol.roll_deg)))

    def series(self) -> dict[str, NDArray]:
        """Every scored answer as arrays (for the plot, ``live.npz`` and the verdicts)."""
        a = self.answers
        s = {
            "t": np.array([x.sample for x in a], dtype=float) * self.sample_step,
            "arrival_t": np.array([x.arrival for x in a], dtype=float) * self.sample_step,
            "arrival_wall": np.array([x.wall for x in a], dtype=float),
            "status": np.array([x.status for x in a], dtype=int),
            "latency_wall_s": np.array([x.wall - self.sent_at[x.sample]
                                        if self.sent_at is not None else np.nan for x in a]),
            "vertical_arcsec": np.array([x.vertical for x in a]),
            "azimuth_arcmin": np.array([x.azimuth for x in a]),
            "tilt_arcsec": np.array([x.tilt for x in a], dtype=float).reshape(-1, 2),
            "sigma_vertical_arcsec": np.array([x.sigma_vertical for x in a]),
            "sigma_azimuth_arcmin": np.array([x.sigma_azimuth for x in a]),
            "angles_deg": np.array([x.angles for x in a], dtype=float).reshape(-1, 3),
        }
        s["ahead"] = self._ahead()
        s["hmi"] = _hmi(s)
        return s

    def _ahead(self) -> NDArray[np.bool_]:
        """Per scored answer: completed on the bus before its sample's last reading frame."""
        out = np.zeros(len(self.answers), dtype=bool)
        if self.data_out is None:
            return out
        for i, x in enumerate(self.answers):
            if math.isnan(x.stamp):
                continue
            done = self.data_out[x.sample]
            out[i] = bool(np.isnan(done) or x.stamp < done)
        return out

    def paced_late(self) -> bool:
        """Whether the world fell behind its real-time schedule by more than a sample step."""
        lat = self.lateness_s
        return lat is not None and len(lat) > 0 and float(np.max(lat)) > self.sample_step

    def summary(self, streamed_s: float) -> dict[str, Any]:
        """The score once the samples up to time ``streamed_s`` have gone out (module docstring).

        Parameters
        ----------
        streamed_s : float
            Sample time of the last sample streamed, s (20.0 for a 20 s run: 2001 samples).
        """
        s = self.series()
        n = len(self.answers)
        frames = int(self.decoder_stats.get("frames", 0))
        att = np.isfinite(s["azimuth_arcmin"])
        ahead = int(s["ahead"].sum()) + self.future
        out: dict[str, Any] = {"answers": n, "frames": frames,
                               "decoder": dict(self.decoder_stats),
                               "streamed_s": float(streamed_s),
                               "ahead_of_data": ahead, "future_samples": self.future,
                               "status_counts": {NavStatus(k).name.lower(): int(v) for k, v in
                                                 zip(*np.unique(s["status"], return_counts=True),
                                                     strict=True)}}
        if self.device_error:
            out["device_error"] = self.device_error
        if self.lateness_s is not None and len(self.lateness_s):
            lat = np.asarray(self.lateness_s, dtype=float)
            out["pacing"] = {"lateness_p50_s": float(np.percentile(lat, 50)),
                             "lateness_p99_s": float(np.percentile(lat, 99)),
                             "lateness_max_s": float(lat.max()),
                             "late_samples": int(np.sum(lat > self.sample_step)),
                             "samples": len(lat), "behind": self.paced_late()}
        if n == 0:
            if frames == 0:
                out["verdict"], out["why"] = "no answer", \
                    f"not one navigator frame in {streamed_s:.1f} s"
            elif self.future:
                out["verdict"], out["why"] = "ahead of data", \
                    f"{self.future} answers, every one for a sample not yet streamed"
            else:
                out["verdict"], out["why"] = "garbage", \
                    f"{frames} navigator frames, none in a complete epoch that passed its " \
                    f"E2E checks: {_checks_failed(self.decoder_stats)}"
            return out
        out.update(self._timing(s, streamed_s))
        out.update(self._integrity(s, att))
        if not att.any():
            out["verdict"] = "no attitude"
            out["why"] = f"{n} answers, all initialising or in fault"
        else:
            out.update(self._accuracy(s, att))
        out["verdict"], out["why"] = self._verdict(out)
        return out

    def _timing(self, s: dict[str, NDArray], streamed_s: float) -> dict[str, Any]:
        """First answer, latency, due and missing answers, rate, silences."""
        out: dict[str, Any] = {"first_answer_s": float(s["arrival_t"][0])}
        lat = s["arrival_t"] - s["t"]
        out["latency_s"] = {"median": float(np.median(lat)), "max": float(np.max(lat))}
        wall = s["latency_wall_s"][np.isfinite(s["latency_wall_s"])]
        if len(wall):
            out["latency_wall_s"] = {"median": float(np.median(wall)),
                                     "max": float(np.max(wall))}
        # an answer is due at every 1/rate from 0 up to the last sample's time, both
        # included (half a sample step of slack against the rounding of k h); each
        # distinct sample answered for counts once
        due = int(math.floor((streamed_s + 0.5 * self.sample_step) * self.rate_hz)) + 1
        distinct = len(np.unique(s["t"]))
        out["expected_answers"] = due
        out["missing_answers"] = max(due - distinct, 0)
        span = float(s["t"].max() - s["t"].min())
        out["answer_rate_hz"] = (distinct - 1) / span if span > 0 else None
        st = self.decoder_stats
        out["lost_on_the_bus"] = int(st.get("epochs_skipped", 0)) + int(st.get("incomplete", 0))
        arr = s["arrival_t"]
        gaps = np.diff(arr)
        out["longest_silence_s"] = float(gaps.max()) if len(gaps) else 0.0
        out["longest_silence_at_s"] = float(arr[int(np.argmax(gaps))]) if len(gaps) else None
        out["silence_at_end_s"] = float(max(streamed_s - arr[-1], 0.0))
        walls = s["arrival_wall"]
        if len(walls) > 1 and np.all(np.isfinite(walls)):
            out["longest_silence_wall_s"] = float(np.diff(walls).max())
        return out

    def _integrity(self, s: dict[str, NDArray], att: NDArray[np.bool_]) -> dict[str, Any]:
        """HMI: answers with an attitude more than :data:`HMI_SIGMA` off."""
        hmi = s["hmi"]
        out: dict[str, Any] = {"hmi": int(hmi.sum()), "hmi_sigma": HMI_SIGMA}
        if att.any():
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.fmax(s["vertical_arcsec"] / s["sigma_vertical_arcsec"],
                                np.abs(s["azimuth_arcmin"]) / s["sigma_azimuth_arcmin"])
            ratio = np.where(att & np.isfinite(ratio), ratio, np.nan)
            if np.isfinite(ratio).any():
                worst = int(np.nanargmax(ratio))
                out["worst_sigma_ratio"] = float(ratio[worst])
                out["worst_sigma_ratio_t"] = float(s["t"][worst])
        if hmi.any():
            out["first_hmi_t"] = float(s["t"][np.flatnonzero(hmi)[0]])
        return out

    def _accuracy(self, s: dict[str, NDArray], att: NDArray[np.bool_]) -> dict[str, Any]:
        """First attitude, times to the azimuth marks, the last answer, the 3-sigma shares."""
        out: dict[str, Any] = {"first_attitude_s": float(s["arrival_t"][att][0])}
        az = np.abs(s["azimuth_arcmin"])
        for mark in AZIMUTH_MARKS_ARCMIN:
            out[f"time_to_{mark:g}_arcmin_s"] = _settled(s["arrival_t"], az, mark)
        last = np.flatnonzero(att)[-1]
        out["last"] = {k: float(s[k][last]) for k in
                       ("t", "vertical_arcsec", "azimuth_arcmin", "sigma_vertical_arcsec",
                        "sigma_azimuth_arcmin")}
        sv, sa = s["sigma_vertical_arcsec"][att], s["sigma_azimuth_arcmin"][att]
        known = np.isfinite(sv) & np.isfinite(sa) & (sv > 0) & (sa > 0)
        if known.any():
            zv = s["vertical_arcsec"][att][known] / sv[known]
            za = az[att][known] / sa[known]
            out["within_3_sigma"] = {"vertical": float(np.mean(zv <= 3)),
                                     "azimuth": float(np.mean(za <= 3))}
        return out

    def _verdict(self, out: dict[str, Any]) -> tuple[str, str]:
        """The worst verdict that applies (:data:`VERDICTS`) and why."""
        n = out["answers"]
        if out["ahead_of_data"]:
            return "ahead of data", (
                f"{out['ahead_of_data']} of {n + self.future} answers arrived before their "
                "sample's readings had all gone out on the bus")
        if "first_attitude_s" not in out:
            return "no attitude", out["why"]
        if out["hmi"]:
            return "inconsistent", (
                f"{out['hmi']} answers with an attitude more than {HMI_SIGMA:g} sigma off "
                f"(worst {out['worst_sigma_ratio']:.3g} sigma at t "
                f"{out['worst_sigma_ratio_t']:.2f} s)")
        if out["silence_at_end_s"] > SILENCE_LIMIT_S:
            return "stopped", (f"no answer for the last {out['silence_at_end_s']:.2f} s "
                               f"(more than {SILENCE_LIMIT_S:g} s)")
        if out["longest_silence_s"] > SILENCE_LIMIT_S:
            return "stopped", (f"silent for {out['longest_silence_s']:.2f} s after t "
                               f"{out['longest_silence_at_s']:.2f} s (more than "
                               f"{SILENCE_LIMIT_S:g} s)")
        return "answered", f"{n} answers"


def _hmi(s: dict[str, NDArray]) -> NDArray[np.bool_]:
    """Per answer: an attitude more than :data:`HMI_SIGMA` of its sigma off."""
    with np.errstate(invalid="ignore"):
        return ((s["vertical_arcsec"] > HMI_SIGMA * s["sigma_vertical_arcsec"])
                | (np.abs(s["azimuth_arcmin"]) > HMI_SIGMA * s["sigma_azimuth_arcmin"]))


def _checks_failed(stats: dict[str, int]) -> str:
    """The decoder's rejections, named, largest first ("80 CRC failures, ...")."""
    found = sorted(((int(stats.get(k, 0)), name) for k, name in CHECK_NAMES.items()
                    if stats.get(k, 0)), reverse=True)
    return ", ".join(f"{n} {name}" for n, name in found) or "no check failed (none complete)"


def _settled(t: NDArray, err: NDArray, mark: float) -> float | None:
    """The first time from which ``err`` stays below ``mark`` (NaN counts as above); None."""
    above = ~(err < mark)
    if above[-1]:
        return None
    idx = np.flatnonzero(above)
    return float(t[0] if len(idx) == 0 else t[idx[-1] + 1])
