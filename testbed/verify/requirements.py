"""Requirements on a live score, and their verdicts: pass, fail or inconclusive.

A requirement is a name of :data:`KINDS` and its thresholds (``max``, ``min``, ...). It
is evaluated on one run of a case (:class:`RunData`: the live score of
:class:`testbed.hil.dut.LiveScore`, its series, the faults injected and the device's
starts) and gets a :class:`Verdict`: the measured value, the threshold, the margin
(how far inside, positive, or outside, negative, the measured value is) and a
sentence. ``inconclusive`` is neither: the run cannot say (a reaction asked of a case
without a frozen or silent newtonmeter; a wall-clock latency on a run whose world fell
behind real time; a consistency test with too few independent answers; a run that
failed). Over a case's seeds the worst verdict counts (fail, then inconclusive).

=====================  ======================================  ===========================
requirement            measured                                keys (unit)
=====================  ======================================  ===========================
``answered``           the verdict of the run is not           (every case has it)
                       ``no answer`` or ``garbage``
``first_attitude``     arrival of the first answer with an     ``max`` (s)
                       attitude
``time_to_10_arcmin``  from when on the azimuth error stays    ``max`` (s)
                       within 10'
``time_to_1_arcmin``   the same, 1'                            ``max`` (s)
``final_vertical``     the last answer with an attitude:       ``max`` (arcsec)
                       its vertical error
``final_azimuth``      its azimuth (heading) error             ``max`` (arcmin)
``within_3_sigma``     share of the answers with an attitude   ``min`` (0..1), ``after``
                       within 3 sigma, the lower of vertical   (s)
                       and azimuth
``nees``               a chi-square test of the normalised     ``alpha`` (0.01),
                       errors over the run (below)             ``sided`` ("two"/"upper")
``hmi``                answers with an attitude more than 5    ``max`` (count)
                       sigma off (hazardously misleading)
``availability``       share of the time with an attitude      ``min`` (0..1), ``after``
                       (the newest answer has one and is at    (s)
                       most 1 s old)
``staleness``          the longest silence between answers,    ``max`` (s)
                       and at the end
``rate``               answers a second (distinct samples)     ``min`` (Hz)
``latency``            answer's arrival minus its sample: the  ``max`` (s of sample time),
                       largest, in sample time and wall clock  ``wall_max`` (s)
``ahead_of_data``      answers completed before their          ``max`` (count)
                       sample's last reading frame went out
``reaction``           from a frozen or silent newtonmeter's   ``max`` (s)
                       first sample to the first answer for a
                       later sample that is not Aligning or
                       Navigating (Degraded, Fault, ...)
``recovery``           from the data's return (the end of an   ``max`` (s)
                       outage, a device restart) to the first
                       answer with an attitude for a later
                       sample; the worst over the outages
=====================  ======================================  ===========================

The chi-square test (``nees``)
------------------------------
Per answer with an attitude and a finite sigma the normalised error is
``eps = (az / sigma_az)^2 + 2 |tilt|^2 / sigma_v^2``: 3 degrees of freedom, taking the
vertical sigma as the RMS of a tilt split evenly between east and north (as
:mod:`gradnav.estimation.sigma` defines it) and the azimuth independent of the tilt.
Successive answers of a filter are correlated, so the N answers are not N independent
draws: for Gaussian errors whose normalised components have the autocorrelation
rho(k), ``Var(sum eps) = 2 d N tau`` with ``tau = 1 + 2 sum rho(k)^2``. ``tau`` is
estimated from the components' fluctuations about their mean (Sokal's automatic
window, ``c = 5``) and the sum is tested as ``tau`` times a chi-square of ``3 N / tau``
degrees of freedom (the Satterthwaite match of mean and variance), two-sided at
``alpha`` (a sigma too small and a sigma too large both fail) or upper only. With fewer
than 3 independent answers (N / tau) the test is inconclusive. The verdict states N,
tau and the acceptance range of the mean NEES per degree of freedom.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gradnav.solution import NavStatus
from testbed.verify.values import SuiteError, seconds

__all__ = ["FAIL", "INCONCLUSIVE", "KINDS", "PASS", "RunData", "Requirement", "Verdict",
           "combine", "evaluate", "nees_test"]

PASS, FAIL, INCONCLUSIVE = "pass", "fail", "inconclusive"
#: A silence longer than this makes an answer too old to count as available, s.
AVAILABLE_AGE_S = 1.0
#: Fewer independent answers than this: the chi-square test cannot say.
MIN_EFFECTIVE = 3.0
#: A key's default meaning "not given" (None means required).
OPTIONAL = "optional"


@dataclass
class RunData:
    """What one run of a case gives the requirements.

    Attributes
    ----------
    live : dict
        The live score (:meth:`testbed.hil.dut.LiveScore.summary`).
    series : dict of ndarray
        Its per-answer series (:meth:`testbed.hil.dut.LiveScore.series`).
    sample_step : float
        h, s.
    onsets : list of float
        Times a newtonmeter froze or fell silent, s.
    returns : list of float
        Times the data came back (outages' ends, device restarts), s.
    error : str
        Why the run failed (empty when it ran).
    """

    live: dict[str, Any]
    series: dict[str, NDArray]
    sample_step: float
    onsets: list[float] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    error: str = ""


@dataclass(frozen=True)
class Verdict:
    """A requirement's verdict on one run, or on a case (:func:`combine`)."""

    requirement: str
    verdict: str
    measured: float | str | None
    threshold: str
    margin: float | None
    unit: str
    detail: str
    seed: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {k: getattr(self, k) for k in ("requirement", "verdict", "measured",
                                              "threshold", "margin", "unit", "detail",
                                              "seed")}


# keys: name -> (kind, default); kind "s" time, "num" number, "frac" 0..1, "count",
# "word:a|b"; a default of None is required
_Spec = dict[str, tuple[str, Any]]


@dataclass(frozen=True)
class Kind:
    """One requirement kind: its keys, unit and evaluator."""

    keys: _Spec
    unit: str
    evaluate: Callable[[RunData, dict[str, Any]], tuple[str, Any, str, float | None, str]]
    text: str


@dataclass(frozen=True)
class Requirement:
    """A named requirement with its thresholds (keys of its :data:`KINDS` entry)."""

    name: str
    params: dict[str, Any]

    @classmethod
    def parse(cls, name: str, params: Any, where: str) -> Requirement:
        """Check a suite's ``name = { key = value, ... }``; one line on a bad one."""
        kind = KINDS.get(name)
        if kind is None:
            raise SuiteError(f"{where}: unknown requirement (requirements: "
                             f"{', '.join(KINDS)})")
        if params is True:
            params = {}
        if not isinstance(params, dict):
            raise SuiteError(f"{where}: expected a table such as {{ max = 1 }}")
        out: dict[str, Any] = {}
        for key, value in params.items():
            if key not in kind.keys:
                raise SuiteError(f"{where}: unknown key {key!r} ({name} takes "
                                 f"{', '.join(kind.keys) or 'none'})")
            typ = kind.keys[key][0]
            out[key] = _value(value, typ, f"{where}.{key}", seconds, SuiteError)
        for key, (_typ, default) in kind.keys.items():
            if key not in out:
                if default is None:
                    raise SuiteError(f"{where}: {key} is required")
                out[key] = None if default is OPTIONAL else default
        if name == "latency" and not {"max", "wall_max"} & set(params):
            raise SuiteError(f"{where}: give max (s of sample time) or wall_max (s)")
        return cls(name, out)

    def evaluate(self, run: RunData, seed: int | None = None) -> Verdict:
        """Its verdict on one run."""
        kind = KINDS[self.name]
        if run.error:
            return Verdict(self.name, INCONCLUSIVE, None, _threshold(self), None, kind.unit,
                           f"the run failed: {run.error}", seed)
        verdict, measured, threshold, margin, detail = kind.evaluate(run, self.params)
        return Verdict(self.name, verdict, measured, threshold, margin, kind.unit, detail,
                       seed)


def _value(value: Any, typ: str, where: str, seconds: Callable, error: type) -> Any:
    if typ == "s":
        return seconds(value, where)
    if typ.startswith("word:"):
        words = typ[5:].split("|")
        if value not in words:
            raise error(f"{where}: expected one of {', '.join(words)}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise error(f"{where}: expected a number, got {value!r}")
    if typ == "frac" and not 0 <= value <= 1:
        raise error(f"{where}: expected a share in [0, 1], got {value!r}")
    if typ == "count" and (value < 0 or value != int(value)):
        raise error(f"{where}: expected a whole number >= 0, got {value!r}")
    if typ == "alpha" and not 0 < value < 1:
        raise error(f"{where}: expected a level in (0, 1), got {value!r}")
    return float(value) if typ != "count" else int(value)


def _threshold(req: Requirement) -> str:
    p = req.params
    unit = KINDS[req.name].unit
    parts = []
    for key, sym in (("max", "≤"), ("min", "≥"), ("wall_max", "wall ≤")):
        if key in p and p[key] is not None:
            parts.append(f"{sym} {p[key]:g}{(' ' + unit) if unit else ''}")
    if "alpha" in p:
        parts.append(f"α {p['alpha']:g} ({p['sided']}-sided)")
    return ", ".join(parts)


def _cmp_max(measured: float | None, limit: float, unit: str, what: str
             ) -> tuple[str, Any, str, float | None, str]:
    thr = f"≤ {limit:g}{(' ' + unit) if unit else ''}"
    if measured is None:
        return FAIL, None, thr, None, f"{what}: never"
    ok = measured <= limit
    return (PASS if ok else FAIL), float(measured), thr, float(limit - measured), \
        f"{what} {measured:.4g}{(' ' + unit) if unit else ''}"


def _cmp_min(measured: float | None, limit: float, unit: str, what: str
             ) -> tuple[str, Any, str, float | None, str]:
    thr = f"≥ {limit:g}{(' ' + unit) if unit else ''}"
    if measured is None:
        return FAIL, None, thr, None, f"{what}: none"
    ok = measured >= limit
    return (PASS if ok else FAIL), float(measured), thr, float(measured - limit), \
        f"{what} {measured:.4g}{(' ' + unit) if unit else ''}"


# -- the evaluators ----------------------------------------------------------------------


def _answered(run: RunData, p: dict) -> tuple:
    v = run.live.get("verdict", "no answer")
    ok = v not in ("no answer", "garbage")
    why = run.live.get("why", "")
    return (PASS if ok else FAIL), v, "answers that pass their E2E checks", None, \
        f"{v}: {why}" if why else v


def _first_attitude(run: RunData, p: dict) -> tuple:
    return _cmp_max(run.live.get("first_attitude_s"), p["max"], "s", "first attitude at")


def _time_to(mark: int) -> Callable[[RunData, dict], tuple]:
    def ev(run: RunData, p: dict) -> tuple:
        return _cmp_max(run.live.get(f"time_to_{mark}_arcmin_s"), p["max"], "s",
                        f"within {mark}′ from")
    return ev


def _final(key: str, unit: str) -> Callable[[RunData, dict], tuple]:
    def ev(run: RunData, p: dict) -> tuple:
        last = run.live.get("last")
        value = None if last is None else abs(last[key])
        out = _cmp_max(value, p["max"], unit, "last answer's error")
        if last is not None:
            sig = last["sigma_" + key]
            out = (*out[:4], out[4] + f" (σ {sig:.3g}, t {last['t']:.2f} s)")
        return out
    return ev


def _after(run: RunData, after: float) -> NDArray[np.bool_]:
    return run.series["arrival_t"] >= after - 1e-9


def _within(run: RunData, p: dict) -> tuple:
    s = run.series
    sel = _after(run, p["after"]) & np.isfinite(s["azimuth_arcmin"]) \
        & np.isfinite(s["sigma_vertical_arcsec"]) & np.isfinite(s["sigma_azimuth_arcmin"])
    if not sel.any():
        return FAIL, None, f"≥ {p['min']:g}", None, "no answer with an attitude and a sigma"
    zv = s["vertical_arcsec"][sel] / s["sigma_vertical_arcsec"][sel]
    za = np.abs(s["azimuth_arcmin"][sel]) / s["sigma_azimuth_arcmin"][sel]
    v, a = float(np.mean(zv <= 3)), float(np.mean(za <= 3))
    out = _cmp_min(min(v, a), p["min"], "", "share within 3σ")
    return (*out[:4], f"vertical {100 * v:.1f} %, azimuth {100 * a:.1f} % of {int(sel.sum())} "
            "answers")


def _hmi(run: RunData, p: dict) -> tuple:
    n = int(run.live.get("hmi", 0))
    out = _cmp_max(n, p["max"], "", "answers more than 5σ off:")
    if n:
        out = (*out[:4], out[4] + f" (worst {run.live['worst_sigma_ratio']:.3g}σ at t "
               f"{run.live['worst_sigma_ratio_t']:.2f} s)")
    return out


def _availability(run: RunData, p: dict) -> tuple:
    s = run.series
    end = float(run.live.get("streamed_s", 0.0))
    after = p["after"]
    if end <= after:
        return INCONCLUSIVE, None, f"≥ {p['min']:g}", None, \
            f"the run ended at {end:.2f} s, before {after:g} s"
    arr = s["arrival_t"]
    has = np.isfinite(s["azimuth_arcmin"])
    nxt = np.append(arr[1:], end)
    lo = np.clip(arr, after, end)
    hi = np.clip(np.minimum(nxt, arr + AVAILABLE_AGE_S), after, end)
    covered = float(np.sum((hi - lo)[has]))
    share = covered / (end - after)
    out = _cmp_min(share, p["min"], "", "share of the time with an attitude")
    return (*out[:4], out[4] + f" from {after:g} s to {end:.2f} s")


def _staleness(run: RunData, p: dict) -> tuple:
    if not run.live.get("answers"):
        return FAIL, None, f"≤ {p['max']:g} s", None, "no answer at all"
    gap, end = run.live["longest_silence_s"], run.live["silence_at_end_s"]
    out = _cmp_max(max(gap, end), p["max"], "s", "longest silence")
    return (*out[:4], f"longest silence {gap:.2f} s, {end:.2f} s at the end")


def _rate(run: RunData, p: dict) -> tuple:
    out = _cmp_min(run.live.get("answer_rate_hz"), p["min"], "Hz", "answers at")
    if run.live.get("answers"):
        out = (*out[:4], out[4] + f" ({run.live['missing_answers']} missing of "
               f"{run.live['expected_answers']} due)")
    return out


def _latency(run: RunData, p: dict) -> tuple:
    live = run.live
    if not live.get("answers"):
        return FAIL, None, "", None, "no answer at all"
    parts, verdicts, margins = [], [], []
    thr = []
    measured: float | None = None
    if p.get("max") is not None:
        v = live["latency_s"]["max"]
        measured = v
        thr.append(f"≤ {p['max']:g} s")
        verdicts.append(PASS if v <= p["max"] else FAIL)
        margins.append(p["max"] - v)
        parts.append(f"largest {v:.3f} s of sample time (median "
                     f"{live['latency_s']['median']:.3f} s)")
    if p.get("wall_max") is not None:
        thr.append(f"wall ≤ {p['wall_max']:g} s")
        wall = live.get("latency_wall_s")
        if wall is None:
            verdicts.append(INCONCLUSIVE)
            parts.append("no wall-clock latency measured")
        else:
            v = wall["max"]
            measured = v if measured is None else measured
            margins.append(p["wall_max"] - v)
            pacing = live.get("pacing", {})
            if pacing.get("behind"):  # the clock it is measured on slipped: it cannot pass
                ok = INCONCLUSIVE if v <= p["wall_max"] else FAIL
                parts.append(f"wall clock {v:.3f} s, but the world ran up to "
                             f"{pacing['lateness_max_s']:.2f} s behind real time")
            else:
                ok = PASS if v <= p["wall_max"] else FAIL
                parts.append(f"wall clock {v:.3f} s")
            verdicts.append(ok)
    verdict = FAIL if FAIL in verdicts else INCONCLUSIVE if INCONCLUSIVE in verdicts else PASS
    return verdict, measured, ", ".join(thr), min(margins) if margins else None, \
        "; ".join(parts)


def _ahead(run: RunData, p: dict) -> tuple:
    n = int(run.live.get("ahead_of_data", 0))
    return _cmp_max(n, p["max"], "", "answers ahead of their data:")


def _reaction(run: RunData, p: dict) -> tuple:
    thr = f"≤ {p['max']:g} s"
    if not run.onsets:
        return INCONCLUSIVE, None, thr, None, "no frozen or silent newtonmeter in this case"
    s = run.series
    worst, lines = -math.inf, []
    for t0 in run.onsets:
        sel = (s["t"] >= t0 - 1e-9) & ~np.isin(s["status"], (NavStatus.ALIGNING,
                                                             NavStatus.NAVIGATING))
        if not sel.any():
            return FAIL, None, thr, None, f"newtonmeter frozen or silent at {t0:.2f} s: " \
                "never an answer that says so"
        i = int(np.flatnonzero(sel)[0])
        dt = float(s["arrival_t"][i] - t0)
        worst = max(worst, dt)
        lines.append(f"{NavStatus(int(s['status'][i])).name.lower()} {dt:.2f} s after {t0:.2f} s")
    out = _cmp_max(worst, p["max"], "s", "reacted in")
    return (*out[:4], "; ".join(lines))


def _recovery(run: RunData, p: dict) -> tuple:
    thr = f"≤ {p['max']:g} s"
    if not run.returns:
        return INCONCLUSIVE, None, thr, None, "no outage or restart in this case"
    s = run.series
    worst, lines = -math.inf, []
    for t0 in run.returns:
        sel = (s["t"] >= t0 - 1e-9) & np.isfinite(s["azimuth_arcmin"])
        if not sel.any():
            return FAIL, None, thr, None, f"data back at {t0:.2f} s: never an attitude again"
        dt = float(s["arrival_t"][int(np.flatnonzero(sel)[0])] - t0)
        worst = max(worst, dt)
        lines.append(f"an attitude {dt:.2f} s after {t0:.2f} s")
    out = _cmp_max(worst, p["max"], "s", "recovered in")
    return (*out[:4], "; ".join(lines))


def _nees(run: RunData, p: dict) -> tuple:
    s = run.series
    thr = f"α {p['alpha']:g} ({p['sided']}-sided)"
    sel = np.isfinite(s["azimuth_arcmin"]) & np.isfinite(s["sigma_vertical_arcsec"]) \
        & np.isfinite(s["sigma_azimuth_arcmin"]) & (s["sigma_vertical_arcsec"] > 0) \
        & (s["sigma_azimuth_arcmin"] > 0)
    z = np.column_stack([
        s["azimuth_arcmin"][sel] / s["sigma_azimuth_arcmin"][sel],
        np.sqrt(2.0) * s["tilt_arcsec"][sel] / s["sigma_vertical_arcsec"][sel, None]])
    res = nees_test(z, p["alpha"], p["sided"])
    if res["verdict"] == INCONCLUSIVE:
        return INCONCLUSIVE, None, thr, None, res["detail"]
    return res["verdict"], res["mean"], thr, res["margin"], res["detail"]


def nees_test(z: NDArray[np.float64], alpha: float, sided: str = "two") -> dict[str, Any]:
    """The chi-square test of normalised errors over a run (module docstring).

    Parameters
    ----------
    z : ndarray, shape (n, d)
        Normalised error components of n successive answers (each N(0, 1) if the
        sigma is honest).
    alpha : float
        Level of the test.
    sided : {"two", "upper"}
        Fail on both tails, or only on errors larger than their sigma.

    Returns
    -------
    dict
        ``verdict``, ``mean`` (mean NEES per degree of freedom), ``tau`` (answers per
        independent one), ``dof`` (of the scaled chi-square), ``range`` (the mean's
        acceptance range), ``margin`` (distance of the mean inside the nearer bound),
        ``detail`` (a sentence).
    """
    # start-up: scipy.stats is heavy, imported only where it is used
    from scipy.stats import chi2

    n, d = z.shape
    if n < 2:
        return {"verdict": INCONCLUSIVE, "detail": f"{n} answers with an attitude and a sigma"}
    tau = _tau(z)
    dof = d * n / tau
    total = float(np.sum(z ** 2))
    mean = total / (d * n)
    if n / tau < MIN_EFFECTIVE:
        return {"verdict": INCONCLUSIVE, "tau": tau, "mean": mean,
                "detail": f"{n} answers, but successive ones correlated over {tau:.0f}: "
                          f"{n / tau:.1f} independent (fewer than {MIN_EFFECTIVE:g})"}
    lo = chi2.ppf(alpha / 2, dof) / dof if sided == "two" else 0.0
    hi = chi2.ppf(1 - (alpha / 2 if sided == "two" else alpha), dof) / dof
    ok = lo <= mean <= hi
    margin = min(mean - lo, hi - mean) if sided == "two" else hi - mean
    side = "" if ok else (" (σ too small for the errors)" if mean > hi else
                          " (σ too large for the errors)")
    return {"verdict": PASS if ok else FAIL, "mean": mean, "tau": tau, "dof": dof,
            "range": (lo, hi), "margin": float(margin),
            "detail": f"mean NEES {mean:.3g} per degree of freedom over {n} answers "
                      f"({d} each; successive answers correlated over τ = {tau:.1f}: "
                      f"{n / tau:.1f} independent), accepted {lo:.3g} to {hi:.3g}{side}"}


def _tau(z: NDArray[np.float64], c: float = 5.0) -> float:
    """``1 + 2 sum rho(k)^2`` of the components' fluctuations, Sokal's window ``c``."""
    x = z - z.mean(axis=0)
    var = np.sum(x ** 2, axis=0)
    keep = var > 1e-12 * max(float(var.max()), 1e-300)
    if not keep.any():
        return 1.0  # constant errors: nothing correlates but a bias, which the sum sees
    x, var = x[:, keep], var[keep]
    n = len(x)
    # autocorrelation by FFT, averaged over the components
    f = np.fft.rfft(x, n=2 * n, axis=0)
    acf = np.fft.irfft(f * np.conj(f), axis=0)[:n] / var
    rho = acf.mean(axis=1)
    tau = 1.0
    for m in range(1, n // 3):
        tau = 1.0 + 2.0 * float(np.sum(rho[1:m + 1] ** 2))
        if m >= c * tau:
            break
    return max(tau, 1.0)


#: Every requirement a suite may state (module docstring).
KINDS: dict[str, Kind] = {
    "answered": Kind({}, "", _answered, "the device answered with valid frames"),
    "first_attitude": Kind({"max": ("s", None)}, "s", _first_attitude,
                           "time to the first attitude"),
    "time_to_10_arcmin": Kind({"max": ("s", None)}, "s", _time_to(10),
                              "time to within 10′ of azimuth"),
    "time_to_1_arcmin": Kind({"max": ("s", None)}, "s", _time_to(1),
                             "time to within 1′ of azimuth"),
    "final_vertical": Kind({"max": ("num", None)}, "″", _final("vertical_arcsec", "″"),
                           "final vertical error"),
    "final_azimuth": Kind({"max": ("num", None)}, "′", _final("azimuth_arcmin", "′"),
                          "final azimuth error"),
    "within_3_sigma": Kind({"min": ("frac", None), "after": ("s", 0.0)}, "", _within,
                           "share within 3σ"),
    "nees": Kind({"alpha": ("alpha", 0.01), "sided": ("word:two|upper", "two")}, "",
                 _nees, "χ² test of the normalised errors"),
    "hmi": Kind({"max": ("count", 0)}, "", _hmi, "hazardously misleading answers"),
    "availability": Kind({"min": ("frac", None), "after": ("s", 0.0)}, "", _availability,
                         "share of the time with an attitude"),
    "staleness": Kind({"max": ("s", None)}, "s", _staleness, "longest silence"),
    "rate": Kind({"min": ("num", None)}, "Hz", _rate, "answer rate"),
    "latency": Kind({"max": ("s", OPTIONAL), "wall_max": ("s", OPTIONAL)}, "s", _latency,
                    "latency"),
    "ahead_of_data": Kind({"max": ("count", 0)}, "", _ahead, "answers ahead of their data"),
    "reaction": Kind({"max": ("s", None)}, "s", _reaction,
                     "reaction to a frozen or silent newtonmeter"),
    "recovery": Kind({"max": ("s", None)}, "s", _recovery, "recovery after an outage"),
}


def evaluate(requirements: tuple[Requirement, ...], run: RunData, seed: int | None = None
             ) -> list[Verdict]:
    """Every requirement's verdict on one run, ``answered`` first."""
    reqs = [Requirement("answered", {})] + [r for r in requirements if r.name != "answered"]
    return [r.evaluate(run, seed) for r in reqs]


def combine(verdicts: list[Verdict]) -> Verdict:
    """A case's verdict on one requirement from its runs' (one per seed): the worst."""
    order = {FAIL: 0, INCONCLUSIVE: 1, PASS: 2}

    def key(v: Verdict) -> tuple:
        return (order[v.verdict], v.margin if v.margin is not None else -math.inf)

    worst = min(verdicts, key=key)
    if len(verdicts) > 1:
        seeds = ", ".join(str(v.seed) for v in verdicts)
        return Verdict(worst.requirement, worst.verdict, worst.measured, worst.threshold,
                       worst.margin, worst.unit,
                       f"{worst.detail} (worst of seeds {seeds}: seed {worst.seed})",
                       worst.seed)
    return worst
