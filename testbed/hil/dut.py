"""The device under test: whatever navigator answers on the bus, scored live.

A navigator under test is any process (or, on the in-process bus, any participant) that
reads the readings' frames and answers with the navigator frames of the DBC
(:mod:`gradnav.bus.navframes`). The testbed does not know or care what it is: it listens for
those frames while the world steps (:mod:`testbed.world.live`) and scores each answer against
the truth *of the sample the answer names*, at the moment it arrives.

The score (:meth:`LiveScore.summary`) says what a HIL engineer asks first:

* a verdict: ``answered``; ``no answer`` (not one navigator frame); ``garbage`` (frames,
  but not one epoch that passed its E2E checks); ``no attitude`` (valid epochs, all
  initialising or in fault);
* time to the first answer, and to the first with an attitude;
* time to 10' and to 1' of azimuth: from when on the azimuth error stays below;
* the last answer's errors, its sigma, and how often the errors were within 3 sigma;
* latency: the answer's sample against the sample being streamed when it arrived, s of
  sample time, and from when its sample went out to when it arrived, s of wall clock
  (the one that counts in real time, on SocketCAN);
* missing answers: epochs expected at the device's rate that never came (its measured
  rate beside), and of those, how many it sent but the bus lost (counter jumps,
  incomplete epochs);
* integrity: ``hmi``, the answers that claim an attitude (initialising and fault do
  not) whose vertical or azimuth error is more than :data:`HMI_SIGMA` of its sigma
  (hazardously misleading information, as aviation counts it); ``status_share``, the
  share of the streamed time each status was the newest answer's (``silent`` where none
  came for more than two answer periods);
* recovery (given the outages, :meth:`LiveScore.summary`): from each outage's end, when
  the data returned, the time to the first attitude naming a sample after it and to
  10' and 1' of azimuth (from when on it stays below, until the next outage), beside the
  same figures of the cold start (from the first sample to the first outage).

The verdict never waits for the device: the run lasts the scenario's duration (plus a
short grace for the last answers), whatever the device does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec
from gradnav.live.navigate import DEFAULT_RATE_HZ
from gradnav.solution import NavSolution, NavStatus

__all__ = ["AZIMUTH_MARKS_ARCMIN", "HMI_SIGMA", "LiveScore"]

#: Azimuth errors whose time-to-reach the score reports, arcmin.
AZIMUTH_MARKS_ARCMIN = (10.0, 1.0)

#: An answer with an attitude whose error exceeds this many of its sigma is misleading.
HMI_SIGMA = 5.0


@dataclass
class _Answer:
    sample: int
    arrival: int
    wall: float
    status: int
    vertical: float
    azimuth: float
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
        The rate the device is expected to answer at (for the missing count), Hz.
    sent_at : ndarray, shape (n,), optional
        When each sample went out (``time.monotonic()``; NaN before): an answer's
        wall-clock latency is from there (the arrival sample cannot say it for answers
        that come after the last sample went out).
    """

    truth: Callable[[int], NDArray[np.float64]]
    sample_step: float
    rate_hz: float = DEFAULT_RATE_HZ
    sent_at: NDArray[np.float64] | None = None
    answers: list[_Answer] = field(default_factory=list)
    future: int = 0
    """Answers naming a sample not yet streamed (a device cannot know it): not scored."""
    decoder_stats: dict[str, int] = field(default_factory=dict)

    def add(self, sol: NavSolution, arrival: int, wall: float) -> None:
        """Score one answer, arrived while sample ``arrival`` was the newest streamed."""
        if not 0 <= sol.sample <= arrival:
            self.future += 1
            return
        vert = az = math.nan
        if sol.has_attitude:
            true = self.truth(sol.sample)
            est = sol.mat_je
            vert = float(vertical_error_arcsec(est, true))
            az = float(azimuth_error_arcmin(est, true))
        self.answers.append(_Answer(sol.sample, arrival, wall, int(sol.status), vert, az,
                                    sol.sigma_vertical_arcsec, sol.sigma_azimuth_arcmin,
                                    (sol.azimuth_deg, sol.pitch_deg, sol.roll_deg)))

    def series(self) -> dict[str, NDArray]:
        """Every scored answer as arrays (for the plot and ``live.npz``)."""
        a = self.answers
        return {
            "t": np.array([x.sample for x in a], dtype=float) * self.sample_step,
            "arrival_t": np.array([x.arrival for x in a], dtype=float) * self.sample_step,
            "status": np.array([x.status for x in a], dtype=int),
            "latency_wall_s": np.array([x.wall - self.sent_at[x.sample]
                                        if self.sent_at is not None else np.nan for x in a]),
            "vertical_arcsec": np.array([x.vertical for x in a]),
            "azimuth_arcmin": np.array([x.azimuth for x in a]),
            "sigma_vertical_arcsec": np.array([x.sigma_vertical for x in a]),
            "sigma_azimuth_arcmin": np.array([x.sigma_azimuth for x in a]),
            "angles_deg": np.array([x.angles for x in a], dtype=float).reshape(-1, 3),
        }

    def summary(self, streamed_s: float,
                outages: list[tuple[float, float]] = ()) -> dict[str, Any]:
        """The score after ``streamed_s`` seconds of samples (see the module docstring).

        ``outages``: ``(start_s, end_s)`` of each stretch in which the data were missing
        or faulty (the faults injected), for the recovery figures.
        """
        s = self.series()
        n = len(self.answers)
        frames = int(self.decoder_stats.get("frames", 0))
        att = np.isfinite(s["azimuth_arcmin"])
        out: dict[str, Any] = {"answers": n, "frames": frames,
                               "decoder": dict(self.decoder_stats),
                               "future_samples": self.future,
                               "status_counts": {NavStatus(k).name.lower(): int(v) for k, v in
                                                 zip(*np.unique(s["status"], return_counts=True),
                                                     strict=True)}}
        if n == 0:
            if frames == 0:
                out["verdict"], out["why"] = "no answer", \
                    f"not one navigator frame in {streamed_s:.1f} s"
            elif self.future:
                out["verdict"], out["why"] = "future samples", \
                    f"{self.future} answers, every one for a sample not yet streamed"
            else:
                out["verdict"], out["why"] = "garbage", \
                    f"{frames} navigator frames, none in a complete epoch that passed its " \
                    "E2E checks"
            return out
        out["first_answer_s"] = float(s["arrival_t"][0])
        lat = s["arrival_t"] - s["t"]
        out["latency_s"] = {"median": float(np.median(lat)), "max": float(np.max(lat))}
        wall = s["latency_wall_s"][np.isfinite(s["latency_wall_s"])]
        if len(wall):
            out["latency_wall_s"] = {"median": float(np.median(wall)),
                                     "max": float(np.max(wall))}
        expected = int(math.floor(streamed_s * self.rate_hz))
        # epochs: distinct samples answered for, against the rate's count from the first
        distinct = len(np.unique(s["t"]))
        first = s["arrival_t"][0]
        out["expected_answers"] = max(expected - int(math.floor(first * self.rate_hz)), distinct)
        out["missing_answers"] = out["expected_answers"] - distinct
        span = float(s["t"].max() - s["t"].min())
        out["answer_rate_hz"] = (distinct - 1) / span if span > 0 else None
        st = self.decoder_stats
        out["lost_on_the_bus"] = int(st.get("epochs_skipped", 0)) + int(st.get("incomplete", 0))
        out["status_share"] = _status_share(s["arrival_t"], s["status"], streamed_s,
                                            self.rate_hz)
        out["hmi"] = _hmi(s, att)
        if not att.any():
            out["verdict"] = "no attitude"
            out["why"] = f"{n} answers, all initialising or in fault"
            out["recovery"] = _recovery(s, outages, streamed_s)
            return out
        out["verdict"] = "answered"
        out["first_attitude_s"] = float(s["arrival_t"][att][0])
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
        out["recovery"] = _recovery(s, outages, streamed_s)
        return out


def _status_share(arrival: NDArray, status: NDArray, streamed_s: float,
                  rate_hz: float) -> dict[str, float]:
    """Share of ``streamed_s`` each status was the newest answer's; ``silent`` beyond."""
    hold = 2.0 / rate_hz  # an answer stands for two periods at most
    ends = np.minimum(np.append(arrival[1:], streamed_s), arrival + hold)
    span = np.clip(ends - arrival, 0.0, None)
    out = {NavStatus(k).name.lower(): float(np.sum(span[status == k]) / streamed_s)
           for k in np.unique(status)} if streamed_s > 0 else {}
    out["silent"] = max(0.0, 1.0 - sum(out.values()))
    return out


def _hmi(s: dict[str, NDArray], att: NDArray) -> dict[str, Any]:
    """Answers with an attitude beyond :data:`HMI_SIGMA` of their sigma.

    An unknown (infinite) sigma claims nothing.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        zv = np.abs(s["vertical_arcsec"][att]) / s["sigma_vertical_arcsec"][att]
        za = np.abs(s["azimuth_arcmin"][att]) / s["sigma_azimuth_arcmin"][att]
    z = np.nan_to_num(np.maximum(zv, za), nan=0.0, posinf=np.inf)
    bad = np.flatnonzero(z > HMI_SIGMA)
    return {"count": int(len(bad)), "limit_sigma": HMI_SIGMA,
            "worst_sigma": float(z.max()) if len(z) else None,
            "first_s": float(s["arrival_t"][att][bad[0]]) if len(bad) else None}


def _times_from(s: dict[str, NDArray], t0: float, t1: float) -> dict[str, float | None]:
    """The times from ``t0`` (s) to the first attitude naming a sample after it, 10', 1'.

    Settled (from when on below) among the answers that arrive before ``t1``.
    """
    sel = (s["t"] >= t0 - 1e-9) & (s["arrival_t"] < t1)
    t, az = s["arrival_t"][sel], np.abs(s["azimuth_arcmin"][sel])
    att = np.isfinite(az)
    out: dict[str, float | None] = {"first_attitude_s": float(t[att][0] - t0)
                                    if att.any() else None}
    for mark in AZIMUTH_MARKS_ARCMIN:
        when = _settled(t, az, mark) if len(t) else None
        out[f"to_{mark:g}_arcmin_s"] = None if when is None else float(when - t0)
    return out


def _recovery(s: dict[str, NDArray], outages, streamed_s: float) -> dict[str, Any]:
    """The cold start's figures, and each outage's from its end (module docstring)."""
    outages = sorted((float(a), float(b)) for a, b in outages)
    first = outages[0][0] if outages else streamed_s
    out: dict[str, Any] = {"cold_start": _times_from(s, 0.0, first), "outages": []}
    for i, (a, b) in enumerate(outages):
        nxt = outages[i + 1][0] if i + 1 < len(outages) else streamed_s + 1.0
        out["outages"].append({"start_s": a, "end_s": b, **_times_from(s, b, nxt)})
    return out


def _settled(t: NDArray, err: NDArray, mark: float) -> float | None:
    """The first time from which ``err`` stays below ``mark`` (NaN counts as above); None."""
    above = ~(err < mark)
    if above[-1]:
        return None
    idx = np.flatnonzero(above)
    return float(t[0] if len(idx) == 0 else t[idx[-1] + 1])
