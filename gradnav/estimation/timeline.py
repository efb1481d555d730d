"""One timeline of samples for both navigators, keyed by the sample index k.

The batch :class:`~gradnav.estimation.navigator.Navigator` and the online
:class:`~gradnav.live.online.OnlineNavigator` take the same input, a receiver's samples
and gaps (:mod:`gradnav.samples`), and need the same things done to it before an
estimator sees it; :class:`Timeline` does them once, for both:

* **Samples by index.** ``t = t0 + k h``; the first sample may have any index (a
  navigator started after the world, a capture started late), and a run of missing
  samples is a gap wherever it falls, sample 0 included.
* **Missing samples.** Lost (a receiver's gap), flagged (invalid or saturated readings),
  frozen (a newtonmeter whose three readings repeat bit for bit for :data:`FROZEN_RUN`
  samples while another's change: white reading noise of 1e-10 m/s^2 on a 1e-12 LSB
  repeats one reading with probability ~3e-3, all three ~3e-8), or corrupted: a reading
  whose 6th difference across the neighbouring samples is more than
  :data:`OUTLIER_SIGMAS` times that difference's own robust spread (a reading corrupted
  past the frames' checks, such as P01's CRC-8 lets through: the 6th difference of a
  smooth motion sampled at 100 Hz is ~1e-12 of the signal, of white noise sqrt(924)
  sigma, and a spike of size A makes it 20 A at its sample, 15 A at the next ones, so a
  1e-7 m/s^2 spike on 1e-10 of noise stands at ~700 sigma; a 2e-9 one, which would move
  the answer by ~0.04 sigma, is still caught). Every one of them is a missing
  measurement, removed *before* it enters omega*. Every sample is held back
  :data:`FROZEN_RUN` samples for these checks.
* **Bridges, where they are honest.** omega* and the r_j are integrals over every
  interval, so a gap is bridged (:func:`gradnav.model.quadrature.bridge`: the readings
  predicted at the missing indices by a least-squares polynomial through the present
  samples around, the integral's added error estimated from the next degree's and the
  noise) only where that estimate holds: at most :data:`BRIDGE_MAX_ERROR` of omega*.
  There the bridge's own error estimate is its leading remainder term, and the
  navigators' models stay linear in it. Measured (a gap placed in present data, the
  bridged integral against the gap-free one, paper1993, level_platform, hull_waves and
  pendulum, 3 places each): true / estimated error 0.13-2.5 where the estimate is below
  1e-10 s^-1 (noise), 1.0-1.1 from there to 1e-6 s^-1 on every scenario; above 1e-4
  s^-1 the polynomial no longer resolves the motion and the estimate can be 10x low.
  The navigators carry what a bridge costs: its error of omega* is extra variance of
  the rate walk's steps across the gap, and its error of the attitude increment across
  the gap (at most the omega* error times the gap's length, :func:`gap_attitude_sd`)
  extra attitude variance.
* **Splits.** A gap that cannot be bridged honestly (its estimate above the limit, too
  few present samples around it, or longer than :data:`MAX_BRIDGE_WIDTH`) splits the
  timeline: the part before it ends, the next part starts afresh at the first present
  sample after it, with omega* integrated from zero (:func:`initial_rate` then finds
  the rate at its first sample from the data; only a part that starts at sample 0 starts
  from the rate the navigator is told). A gap that is still growing is split at once
  when a bridge of its length, tried on the present samples just before it, errs by
  more than ten times the limit: there is no point waiting for the samples after it.
  A consumer may split the timeline itself (:meth:`Timeline.split_here`: an online
  navigator whose residual test failed starts afresh after what it has).

:meth:`Timeline.advance` hands out, in index order, :class:`Chunk` s of released samples
(readings bridged where missing, their integrals, which are present), the
:class:`~gradnav.model.quadrature.Bridge` s made and the :class:`Split` s; the navigators
do the rest. Memory is bounded (:data:`LOOKBACK` samples behind the integrator).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.estimation.navconfig import NavConfig
from gradnav.exceptions import InputError
from gradnav.model.errormodels import ErrorModel
from gradnav.model.quadrature import Bridge, OnlineIntegrator, bridge, bridge_nodes, half_width
from gradnav.model.tensor import check_readings, differences, sym, vee
from gradnav.samples import Gap, Status

__all__ = ["BRIDGE_MAX_ERROR", "FROZEN_RUN", "MAX_BRIDGE_WIDTH", "NOISE_GAP", "OUTLIER_SIGMAS",
           "Chunk", "Split", "Timeline", "events_to", "gap_attitude_sd", "initial_rate"]

FROZEN_RUN = 10
"""Samples of bit-identical readings after which a newtonmeter counts as frozen."""
BRIDGE_MAX_ERROR = 1e-6
"""Largest estimated error of omega* (s^-1) a bridge may add (module docstring)."""
MAX_BRIDGE_WIDTH = 1000
"""Present samples a bridge looks at on each side of a gap, at most; a longer gap splits."""
NOISE_GAP = 50
"""Gaps of at most this many samples wait for the bridge's wider windows (noise-bound)."""
LOOKBACK = 2 * MAX_BRIDGE_WIDTH
"""Samples kept behind the integrator, for bridges."""
OUTLIER_SIGMAS = 8.0
"""A 6th difference this many times its robust spread marks its sample corrupted."""
OUTLIER_MIN = 64
"""6th differences seen before the corruption test runs (for the spread)."""
OUTLIER_FLOOR = 1e-12
"""Smallest spread of a 6th difference, m/s^2 (noise-free readings)."""
_SPREAD_RING = 1024
_D6 = np.array([1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0])
MAX_LISTED = 50
"""Gaps and splits listed one by one (the first ones, and the longest)."""
NEWTONMETERS = 4
RATE_INIT_N = 300
"""Samples the rate at a part's start is found from (:func:`initial_rate`)."""


@dataclass(frozen=True)
class Chunk:
    """Consecutive released samples of one part.

    Attributes
    ----------
    part : int
        The part (0, 1, ... in order; a split starts the next).
    start : int
        Sample index of row 0.
    f : ndarray, shape (j, 4, 3)
        Readings, m/s^2, bridged where missing.
    y : ndarray, shape (j, 3 + 3 m)
        omega* (s^-1, from the part's start value) and the r_j.
    present : ndarray of bool, shape (j,)
        Samples measured.
    """

    part: int
    start: int
    f: NDArray[np.float64]
    y: NDArray[np.float64]
    present: NDArray[np.bool_]


@dataclass(frozen=True)
class Split:
    """Where the timeline splits: ``count`` samples from ``first`` could not be bridged.

    ``part`` is the part that begins after it; ``reason`` says why (one line).
    """

    first: int
    count: int
    reason: str
    part: int


@dataclass
class _Runs:
    """Runs of missing samples, added in index order: a count, the first few, the longest."""

    count: int = 0
    samples: int = 0
    listed: list[list[int]] = field(default_factory=list)
    longest: list[int] | None = None
    _last: list[int] | None = None

    def add(self, first: int, count: int) -> None:
        """Samples ``first .. first + count - 1`` are missing (a run, or more of the last)."""
        last = self._last
        if last is not None and first == last[0] + last[1]:
            last[1] += count
        else:
            self.count += 1
            last = self._last = [first, count]
            if len(self.listed) < MAX_LISTED:
                self.listed.append(last)
        self.samples += count
        if self.longest is None or last[1] > self.longest[1]:
            self.longest = last

    def listing(self) -> list[list[int]]:
        """``[first, count]`` of the first :data:`MAX_LISTED` runs, and the longest."""
        out = [list(g) for g in self.listed]
        if self.longest is not None and list(self.longest) not in out:
            out.append(list(self.longest))
        return out


def gap_attitude_sd(info: Bridge, h: float) -> NDArray[np.float64]:
    """1 sigma (3,) rad of the error a bridge adds to the attitude increment across its gap.

    The bridged omega* errs by at most its added error (the integral of the fill's error
    grows across the gap to that), so the attitude increment by at most that times the
    gap's length; measured, 0.5-0.8 of it.
    """
    return np.asarray(info.added_error[:3]) * (info.count + 1) * h


def initial_rate(cfg: NavConfig, model: ErrorModel, f: NDArray, y: NDArray,
                 present: NDArray, c: NDArray | None = None) -> NDArray[np.float64]:
    """The absolute rate at a part's first sample, s^-1 (3,), from its first samples.

    ``sym(N) = Phi(omega)^2 - T_E`` with ``tr Phi(omega)^2 = -2 |omega|^2`` and
    ``tr T_E = 0`` (Laplace), so ``M = sym(N) - tr(N)/2 I = omega omega' - T_E``, and
    with ``omega = omega_0 + I(t)`` (I the integral of omega_dot* from the first
    sample): ``M - I I' = omega_0 omega_0' + omega_0 I' + I omega_0' - T_E``, linear in
    omega_0 and in the constant ``K = omega_0 omega_0'``; T_E (~|T_J|, 3e-6 s^-2) is
    left as noise. Least squares over the present samples among the first
    :data:`RATE_INIT_N`. Its error is ~|T_J| / |I| and the coefficients' (an arm error of
    1e-3 m: ~1e-3 |omega|): 3e-5-3e-4 s^-1 on the scenarios of ``models/``, within what
    the matching then removes (a ``whole_record`` fit from there converges, Delta
    omega0 to ~1e-10 s^-1: tests/test_timeline.py).

    Parameters
    ----------
    cfg, model : NavConfig, ErrorModel
        What the navigator is told.
    f : ndarray, shape (n, 4, 3)
        The part's readings from its first sample.
    y : ndarray, shape (n, 3 + 3 m)
        Their integrals from zero (:class:`Chunk` ``y``).
    present : ndarray of bool, shape (n,)
        Samples measured.
    c : ndarray, optional
        The coefficients if known (a carried estimate); zero otherwise.
    """
    n = min(len(f), RATE_INIT_N)
    f, y, p = f[:n], y[:n], np.asarray(present[:n], dtype=bool)
    m = model.n_params
    d = differences(f) / cfg.arms_m
    i_w = y[:, :3]
    if c is not None and np.any(c):
        d = d - np.einsum("nmij,m->nij", model.q_from_readings(f), c)
        i_w = i_w - np.einsum("nmk,m->nk", y[:, 3:].reshape(n, m, 3), c)
    s = -np.trace(d, axis1=1, axis2=2) / 2
    mm = sym(d) + s[:, None, None] * np.eye(3) - i_w[:, :, None] * i_w[:, None, :]
    iu = np.triu_indices(3)
    a = np.zeros((n, 6, 9))
    for row, (r, q) in enumerate(zip(*iu, strict=True)):
        a[:, row, row] = 1.0  # K_rq
        a[:, row, 6 + r] += i_w[:, q]
        a[:, row, 6 + q] += i_w[:, r]
    b = mm[:, iu[0], iu[1]]
    x = np.linalg.lstsq(a[p].reshape(-1, 9), b[p].ravel(), rcond=None)[0]
    return x[6:]


class Timeline:
    """Samples, gaps, checks, bridges and splits, by sample index (module docstring).

    Parameters
    ----------
    config : NavConfig
        What the navigator is told.
    model : ErrorModel
        Its error model (the r_j are integrated with omega*).
    bridge_max_error : float
        Largest estimated error of omega* a bridge may add, s^-1: what the consumer's
        model carries (at most :data:`BRIDGE_MAX_ERROR`, where the estimate holds).
    """

    def __init__(self, config: NavConfig, model: ErrorModel,
                 bridge_max_error: float = BRIDGE_MAX_ERROR) -> None:
        if not 0 < bridge_max_error <= BRIDGE_MAX_ERROR:
            raise ValueError(f"bridge_max_error: must be in (0, {BRIDGE_MAX_ERROR:g}], got "
                             f"{bridge_max_error}")
        self.bridge_max_error = float(bridge_max_error)
        self.cfg, self.model = config, model
        self.h = config.sample_step_s
        self.order = config.quadrature_order
        self.s = half_width(self.order)
        m = model.n_params
        self.ny = 3 + 3 * m
        cap = 2 * LOOKBACK + 4 * MAX_BRIDGE_WIDTH
        self._f = np.full((cap, 4, 3), np.nan)
        self._p = np.zeros(cap, dtype=bool)  # measured
        self._ok = np.zeros(cap, dtype=bool)  # measured or bridged
        self.first: int | None = None  # index of the first sample or gap
        self.base = 0  # index of row 0
        self.n = 0  # next index
        self.certain = 0  # samples whose presence is final (FROZEN_RUN behind the newest)
        self.fed = 0  # samples handed to the integrator (or skipped by a split)
        self.released = 0  # samples whose integrals are known
        self.part = -1  # the current part; -1 before the first
        self._integ: OnlineIntegrator | None = None
        self._part_start = 0
        self._part_fed = 0  # samples pushed into the current part's integrator
        # health
        self.missing_kinds: dict[str, int] = {}
        self.flagged: dict[int, dict[str, int]] = {}  # newtonmeter -> kind -> samples
        self.runs = _Runs()  # missing samples among the certain ones
        self._seen = False  # a certain sample was present
        self.bridges = 0
        self.bridged_max = (0, 0.0)  # longest bridged gap, largest added error
        self.one_sided = 0
        self.splits: list[Split] = []
        self.split_count = 0
        self.corrupted: list[int] = []  # the first MAX_LISTED corrupted samples
        self._last_flag: dict[int, int] = {}  # newtonmeter -> last flagged index + 1
        self._flag_since: dict[int, int] = {}  # ... and where that run of flags began
        # frozen detection: per newtonmeter the last reading, its run of repeats
        self._fz_last = np.full((4, 3), np.nan)
        self._fz_run = np.zeros(4, dtype=int)
        self.frozen: list[list[list[int]]] = [[] for _ in range(NEWTONMETERS)]
        self._frozen_runs = [0] * NEWTONMETERS
        # corruption test: a ring of |6th differences| per difference channel
        self._spread = np.empty((_SPREAD_RING, 9))
        self._spread_n = 0
        # the robust spread, recomputed once a sixteenth of the ring is new (a median of
        # 1024 x 9 at every call was a sixth of the online navigator's time at 10 Hz)
        self._sd = np.full(9, OUTLIER_FLOOR)
        self._sd_at = -1
        self._tested = 0  # samples the corruption test has looked at
        self._hopeless: dict[tuple[int, int], tuple | None] = {}
        self._tried: dict[tuple[int, int, int], tuple] = {}  # bridges tried, by window
        self._pending: list[Chunk | Split | Bridge] = []  # events of a jump

    # -- input -------------------------------------------------------------------------
    def _start(self, k: int) -> None:
        if self.first is None:
            if k < 0:
                raise InputError(f"sample {k}: a sample index is never negative")
            self.first = self.base = self.n = self.certain = self.fed = k
            self.released = self._tested = k

    def next_index(self) -> int | None:
        """The index the next sample will have (None before the first)."""
        return None if self.first is None else self.n

    def push(self, specific_force: ArrayLike, first: int | None = None) -> None:
        """Readings (j, 4, 3) m/s^2 of consecutive samples from index ``first``.

        ``first`` defaults to the next index; a later one leaves the samples between
        missing (lost). At most :data:`MAX_BRIDGE_WIDTH` samples a call, with
        :meth:`advance` between calls (the buffer is bounded).

        Raises
        ------
        InputError
            For an index before the next one (out of order, or repeated).
        ValueError
            For malformed readings, or too many at once.
        """
        f = check_readings(specific_force)
        if len(f) > MAX_BRIDGE_WIDTH:
            raise ValueError(f"at most {MAX_BRIDGE_WIDTH} samples a push, got {len(f)}")
        if not len(f):
            return
        k = self._index(first)
        i = self._room(len(f))
        # a calibration is applied to the readings (ErrorModel.correct); a frozen
        # newtonmeter is found in the raw ones (its corrected readings move with
        # newtonmeter 0's)
        self._f[i:i + len(f)] = self.model.correct(f)
        self._p[i:i + len(f)] = True
        self._ok[i:i + len(f)] = True
        self._check_frozen(k, f)

    def push_gap(self, count: int, reason: str = "lost", newtonmeters: Sequence[int] = (),
                 first: int | None = None) -> None:
        """Report ``count`` missing samples from index ``first`` (default: the next).

        ``reason``: ``lost`` (not received), ``invalid`` or ``saturated`` (flagged by the
        sensor, ``newtonmeters`` naming whose readings), counted by reason in the health.
        A gap longer than :data:`MAX_BRIDGE_WIDTH` splits the timeline at once (the
        events wait for the next :meth:`advance`).
        """
        count = int(count)
        if count < 1:
            raise ValueError(f"a gap must have at least 1 sample, got {count}")
        k = self._index(first)
        self.missing_kinds[reason] = self.missing_kinds.get(reason, 0) + count
        for nm in newtonmeters:
            nm = int(nm)
            kinds = self.flagged.setdefault(nm, {})
            kinds[reason] = kinds.get(reason, 0) + count
            if self._last_flag.get(nm) != k:  # a new run of flagged samples
                self._flag_since[nm] = k
            self._last_flag[nm] = k + count
        if count > MAX_BRIDGE_WIDTH:
            self._jump(k, count)
            return
        i = self._room(count)
        self._f[i:i + count] = np.nan
        self._p[i:i + count] = False
        self._ok[i:i + count] = False

    def _jump(self, k: int, count: int) -> None:
        """A gap no bridge covers: what is before it is final; the next part after it."""
        if self.n > self.fed:  # nothing can freeze or be flagged after the last sample
            self._pending.extend(self.advance(closing=True))
        self.runs.add(k, count)
        if self._integ is not None or self.fed < k:
            self._integ = None
            sp = Split(k, count, f"{count} samples missing from sample {k} "
                       f"({count * self.h:.2f} s): longer than a bridge covers", self.part + 1)
            self._note_split(sp)
            self._pending.append(sp)
        self.base = self.n = self.certain = self.fed = self.released = k + count
        self._tested = k + count

    def _index(self, first: int | None) -> int:
        if first is None:
            if self.first is None:
                first = 0
            else:
                return self.n
        first = int(first)
        self._start(first)
        if first < self.n:
            raise InputError(f"sample {first}: before the next sample {self.n} (readings "
                             "out of order, or repeated)")
        if first > self.n:  # the samples between are missing, though nobody said so
            self.push_gap(first - self.n, "lost")
        return first

    def _room(self, count: int) -> int:
        """Room for ``count`` more samples; returns the row of the first."""
        cap = len(self._p)
        keep = min(self.released, self.fed - LOOKBACK, self.certain - LOOKBACK)
        if self.n + count - self.base > cap and keep > self.base:
            d, used = keep - self.base, self.n - self.base
            for arr in (self._f, self._p, self._ok):
                arr[:used - d] = arr[d:used]
            self.base = keep
        if self.n + count - self.base > cap:
            # samples pile up behind a gap still waiting for its window: the part before
            # it ends there (nothing is lost but that gap's bridge)
            raise RuntimeError("timeline buffer overflow (a bug: bounds broken)")
        row = self.n - self.base
        self.n += count
        return row

    def _check_frozen(self, start: int, f: NDArray) -> None:
        """Samples ``start ..`` (readings f): a frozen newtonmeter's are missing.

        A newtonmeter whose three readings repeat bit for bit for :data:`FROZEN_RUN`
        samples while another's change is missing from its first repeat until it changes.
        """
        prev = np.concatenate([self._fz_last[None], f[:-1]])
        same = np.all(f == prev, axis=2)  # (j, 4)
        self._fz_last = f[-1].copy()
        if not same.any():
            self._fz_run[:] = 0
            return
        b0, run = self.base, self._fz_run
        for i in range(len(f)):
            row = same[i]
            if row.all():  # the world, not one sensor, stands still: tells nothing
                continue
            run = np.where(row, run + 1, 0)
            k = start + i
            frozen = np.flatnonzero(run >= FROZEN_RUN)
            if not len(frozen):
                continue
            lo = k  # from the first repeat of a newly frozen one, else this sample
            for nm in frozen.tolist():
                fr = self.frozen[nm]
                if run[nm] == FROZEN_RUN:  # detected: from its first repeat on
                    lo = min(lo, k - FROZEN_RUN + 1)
                    self._frozen_runs[nm] += 1
                    if len(fr) < MAX_LISTED:
                        fr.append([k - FROZEN_RUN + 1, 0])
                if fr and self._frozen_runs[nm] == len(fr):
                    fr[-1][1] = k + 1 - fr[-1][0]
            sl = slice(max(lo, b0) - b0, k + 1 - b0)
            newly = int(np.count_nonzero(self._p[sl]))
            self.missing_kinds["frozen"] = self.missing_kinds.get("frozen", 0) + newly
            self._p[sl] = False
            self._ok[sl] = False
            self._f[sl] = np.nan
        self._fz_run = run

    # -- the checks, bridges and splits ------------------------------------------------
    def advance(self, closing: bool = False) -> list[Chunk | Split | Bridge]:
        """Check, bridge or split, integrate what is known; the events, in index order.

        ``closing``: the record's end: no sample is held back, gaps wait for nothing,
        and the samples after the last integrator block are released; missing samples
        at the end are cut off.
        """
        out: list[Chunk | Split | Bridge] = self._pending
        self._pending = []
        if self.first is None:
            return out
        b0 = self.base
        certain = self.n if closing else max(self.n - FROZEN_RUN, self.certain)
        if certain > self.certain:
            self._corruption(certain)
            self._count_missing(self.certain, certain)
            self.certain = certain
        pos = self.fed
        while True:
            miss = np.flatnonzero(~self._ok[pos - b0:certain - b0])
            if not len(miss):
                break
            first = pos + int(miss[0])
            nxt = np.flatnonzero(self._ok[first - b0:certain - b0])
            if not len(nxt):  # the gap may still grow
                # (a missing sample is final: the newest ones say how long it is so far)
                later = np.flatnonzero(self._ok[certain - b0:self.n - b0])
                upto = certain + int(later[0]) if len(later) else self.n
                if not closing and self._growing_hopeless(first, upto - first):
                    self._split(out, first, upto - first,
                                self._hopeless_why(first, upto - first))
                break
            count = int(nxt[0])
            end = first + count
            if first == self.fed and self._integ is None:  # before the part's first sample
                if not self._lead(out, first, count, certain, closing):
                    break
                pos = self.fed
                continue
            if count > MAX_BRIDGE_WIDTH:
                self._split(out, first, count, "longer than a bridge covers")
                pos = self.fed
                continue
            verdict = self._try_bridge(out, first, count, certain, closing)
            if verdict == "wait":
                if self._growing_hopeless(first, count):
                    self._split(out, first, count, self._hopeless_why(first, count))
                    pos = self.fed
                    continue
                break
            if verdict:
                self._split(out, first, count, verdict)
                pos = self.fed
                continue
            pos = end
        if closing:
            ok = np.flatnonzero(self._ok[self.fed - b0:certain - b0])
            frontier = self.fed + int(ok[-1]) + 1 if len(ok) else self.fed
        else:
            bad = np.flatnonzero(~self._ok[self.fed - b0:certain - b0])
            frontier = self.fed + int(bad[0]) if len(bad) else certain
        self._release(out, frontier, closing)
        return out

    def split_here(self, reason: str) -> Split | None:
        """End the current part after the samples released so far; the next starts afresh.

        For a consumer that cannot go on with this part (its residual test failed): the
        samples pushed into the integrator but not yet released are dropped with it.
        Returns the :class:`Split` (None before the first part).
        """
        if self._integ is None:
            return None
        first = self.released
        self._integ = None
        self.fed = max(self.fed, first)
        sp = Split(first, 0, reason, self.part + 1)
        self._note_split(sp)
        return sp

    def _note_split(self, sp: Split) -> None:
        self.split_count += 1
        if len(self.splits) < MAX_LISTED:
            self.splits.append(sp)

    def _split(self, out: list, first: int, count: int, why: str) -> None:
        """The current part ends before ``first``; the next one starts after the gap."""
        self._tried = {k: v for k, v in self._tried.items() if k[0] > first}
        self._release(out, first, closing=True)
        self._integ = None
        self.fed = first + count
        sp = Split(first, count, f"{count} samples missing from sample {first} "
                   f"({count * self.h:.2f} s): {why}", self.part + 1)
        self._note_split(sp)
        out.append(sp)

    def _lead(self, out: list, first: int, count: int, certain: int, closing: bool) -> bool:
        """Missing samples before a part's first one; False: wait for more samples.

        At sample 0 the navigator is told the rate, so a short gap there is bridged from
        the samples after it (an extrapolation), if honestly; elsewhere, and otherwise,
        the part starts after it.
        """
        if first == 0 and count <= MAX_BRIDGE_WIDTH:
            verdict = self._try_bridge(out, first, count, certain, closing)
            if verdict == "wait":
                return False
            if not verdict:
                return True
        self.fed = first + count
        return True

    def _widths(self, g: int) -> list[int]:
        """The windows (samples each side) a gap of ``g`` is bridged over, shortest first.

        The bridge's error is the fit's noise carried into the gap, which a wider window
        lowers, and its truncation, which grows with the span as (L + g)^(p+1): measured
        (module docstring's gaps), g/2 each side errs 10-1000x less than 2g on gaps of
        1 s and more, its estimate as honest; 2g is better where the noise dominates
        (short gaps, far within the limit either way). The shortest comes first: it is
        also the soonest decided.
        """
        m = 2 * self.s + 2
        return sorted({max(m, -(-g // 2)), max(m, g), bridge_nodes(self.s, g)})

    def _try_bridge(self, out: list, first: int, count: int, certain: int,
                    closing: bool) -> str:
        """Bridge a gap if honest: ``""`` if done, ``"wait"``, or why not (it splits).

        ``"wait"``: the samples after it a window needs are still to come. Each window in
        turn (:meth:`_widths`), as its samples are certain; the first whose estimated error
        is within the limit is used, except on a gap of :data:`NOISE_GAP` samples or
        fewer: there the noise the fit carries into the gap dominates, which the wider
        windows lower (2g errs 2-3x less than g/2 on a 0.3 s gap), and they are waited
        for (1.5 g samples more at most) while the error falls with the width. A wider
        one is waited for otherwise only while the error falls and none was within it.
        """
        prev, why, best = None, "too few measured samples around it to bridge", None
        for width in self._widths(count):
            if first + count + width > certain and not closing:
                if best is None or count <= NOISE_GAP:
                    return "wait"
                break
            key = (first, count, width)
            if key not in self._tried:
                self._tried[key] = self._fit_bridge(first, count, width, certain)
            filled, info, err = self._tried[key]
            if info is not None and err <= self.bridge_max_error:
                if best is None or err < best[2]:
                    best = (filled, info, err)
                if count > NOISE_GAP:
                    break
            elif info is not None:
                why = (f"a bridge would add {err:.2g} s^-1 to omega*, more than "
                       f"{self.bridge_max_error:g}")
            if prev is not None and err >= prev:
                break  # wider windows only err more
            prev = err
        if best is None:
            return why
        filled, info, err = best
        b0 = self.base
        self._f[first - b0:first + count - b0] = filled
        self._ok[first - b0:first + count - b0] = True
        self.bridges += 1
        self.one_sided += info.one_sided
        self.bridged_max = (max(self.bridged_max[0], count), max(self.bridged_max[1], err))
        self._tried = {k: v for k, v in self._tried.items() if k[0] > first}
        out.append(info)
        return ""

    def _fit_bridge(self, first: int, count: int, width: int, limit: int
                    ) -> tuple[NDArray | None, Bridge | None, float]:
        """The fill (count, 4, 3), its :class:`Bridge` and its error over ``width``."""
        b0, order = self.base, self.order
        end = first + count
        known = np.empty(0, dtype=int)
        for _ in range(4):  # widen where too few samples in the window are present
            lo, hi = max(b0, first - width), min(limit, end + width)
            known = np.arange(lo, hi)[self._p[lo - b0:hi - b0]]
            if len(known) >= order + 2 or (lo == b0 and hi == limit):
                break
            width = min(2 * width, MAX_BRIDGE_WIDTH)
        if len(known) < order + 2:
            return None, None, np.inf
        f = self._f[known - b0]
        rates = vee(differences(f) / self.cfg.arms_m)
        filled, info = bridge(known, rates, np.arange(first, end), self.h, order,
                              fill=f.reshape(len(f), 12))
        # each component's truncation estimate is one difference of two degrees, small
        # by chance on one axis (measured: 3.4x low on level_platform's x while its y
        # estimate held); the error of the rate vector is not tied to the body axes, so
        # every component gets the largest one
        err = float(np.max(info.added_error[:3]))
        info.added_error = np.full(len(info.added_error), err)
        return filled.reshape(count, 4, 3), info, err

    def _growing_hopeless(self, first: int, count: int) -> bool:
        """Whether a gap of ``count`` from ``first`` is past bridging already.

        A bridge of the same length (over the shortest window) placed on the present
        samples just before it, against what they measured, more than ten times the
        limit off; or, where fewer present samples precede it than that test needs, a
        shorter one (its error grows steeply with the length: ~g^(p+2)) already beyond
        the limit.
        """
        if count > MAX_BRIDGE_WIDTH:
            return True
        key = (first, count)
        if key in self._hopeless:
            return self._hopeless[key] is not None
        b0 = self.base
        before = self._p[max(b0, first - 3 * count - 4 * (2 * self.s + 2)) - b0:first - b0]
        run = len(before) - (int(np.flatnonzero(~before)[-1]) + 1 if (~before).any() else 0)
        g = count
        while g >= 2 and 2 * self._widths(g)[0] + g > run:
            g //= 2
        verdict = None
        if g >= 2 and (g == count or 2 * g >= 32):
            width = self._widths(g)[0]
            hi = first - width
            lo_gap = hi - g
            known = np.r_[lo_gap - width:lo_gap, hi:first]
            f = self._f[known - b0]
            rates = vee(differences(f) / self.cfg.arms_m)
            fill, _ = bridge(known, rates, np.arange(lo_gap, hi), self.h, self.order)
            actual = vee(differences(self._f[lo_gap - b0:hi - b0]) / self.cfg.arms_m)
            err = float(np.max(self.h * np.abs(np.sum(fill - actual, axis=0))))
            if err > (10 if g == count else 1) * self.bridge_max_error:
                verdict = (g, err)
        self._hopeless[key] = verdict
        return verdict is not None

    def _hopeless_why(self, first: int, count: int) -> str:
        g, err = self._hopeless[(first, count)]
        return (f"a bridge of {g} samples tried on the samples before it errs by {err:.2g} "
                f"s^-1, beyond what a bridge may add ({self.bridge_max_error:g})")

    def _release(self, out: list, frontier: int, closing: bool) -> None:
        """Integrate samples ``fed .. frontier - 1``; ``closing`` also the part's tail."""
        b0 = self.base
        vals = np.empty((0, self.ny))
        if frontier > self.fed:
            if self._integ is None:  # a part starts: from the told rate only at sample 0
                self.part += 1
                self._part_start = self.released = self.fed
                self._part_fed = 0
                w0 = self.cfg.omega0 if self.fed == 0 else np.zeros(3)
                self._integ = OnlineIntegrator(np.concatenate([w0, np.zeros(self.ny - 3)]),
                                               self.h, self.order)
            f = self._f[self.fed - b0:frontier - b0]
            rates = np.concatenate(
                [vee(differences(f) / self.cfg.arms_m),
                 vee(self.model.q_from_readings(f)).reshape(len(f), -1)], axis=1)
            vals = self._integ.push_many(rates)
            self._part_fed += len(f)
            self.fed = frontier
        if closing and self._integ is not None:
            if self._part_fed > 2 * self.s:
                vals = np.concatenate([vals, self._integ.flush()])
            else:  # too short a part to integrate: its samples are lost with it
                self.released = self.fed
                vals = np.empty((0, self.ny))
        if len(vals):
            lo = self.released - b0
            out.append(Chunk(self.part, self.released, self._f[lo:lo + len(vals)].copy(),
                             vals, self._p[lo:lo + len(vals)].copy()))
            self.released += len(vals)

    def _corruption(self, certain: int) -> None:
        """The corruption test (module docstring) on samples ``_tested .. certain - 1``.

        A spike shows in the 6th differences centred within 3 samples of it, most at its
        own: a sample is flagged where its statistic is the largest of those within 3,
        so each decision looks 3 centres ahead (which the samples held back allow).
        """
        b0, t0 = self.base, self._tested
        self._tested = certain
        lo, hi = max(t0 - 6, b0), min(certain + 6, self.n)
        if hi - lo < 7:
            return
        p = self._p[lo - b0:hi - b0]
        ok = np.convolve(p.astype(np.int8), np.ones(7, dtype=np.int8), "valid") == 7
        if not ok.any():
            return
        win = np.flatnonzero(ok)
        d = (self._f[lo - b0:hi - b0, 1:] - self._f[lo - b0:hi - b0, :1]).reshape(-1, 9)
        m = len(ok)  # the 7-point stencil as shifted sums over every window, then those
        d6 = _D6[0] * d[:m]  # whose samples are all present (no (n, 7, 9) copy)
        for i in range(1, 7):
            d6 += _D6[i] * d[i:i + m]
        d6 = np.abs(d6[win])
        centres = lo + 3 + win
        decide = (centres >= t0) & (centres < certain)
        flagged: list[int] = []
        if self._spread_n >= OUTLIER_MIN:
            if self._sd_at < 0 or self._spread_n - self._sd_at >= min(
                    _SPREAD_RING // 16, self._sd_at):
                nr = min(self._spread_n, _SPREAD_RING)
                self._sd = np.maximum(np.median(self._spread[:nr], axis=0) / 0.6745,
                                      OUTLIER_FLOOR)
                self._sd_at = self._spread_n
            sd = self._sd
            z = np.max(d6 / sd, axis=1)
            for i in np.flatnonzero(decide & (z > OUTLIER_SIGMAS)).tolist():
                near = np.abs(centres - centres[i]) <= 3
                if z[i] >= z[near].max() and all(abs(centres[i] - k) > 3 for k in flagged):
                    flagged.append(int(centres[i]))
        for k in flagged:
            self._p[k - b0] = self._ok[k - b0] = False
            self._f[k - b0] = np.nan
            self.missing_kinds["corrupted"] = self.missing_kinds.get("corrupted", 0) + 1
            if len(self.corrupted) < MAX_LISTED:
                self.corrupted.append(k)
            decide &= np.abs(centres - k) > 3
        for row in d6[decide][-_SPREAD_RING:]:  # the spread: of clean windows only
            self._spread[self._spread_n % _SPREAD_RING] = row
            self._spread_n += 1

    def _count_missing(self, lo: int, hi: int) -> None:
        """Health's runs of missing samples over newly certain samples ``lo .. hi - 1``."""
        present = self._p[lo - self.base:hi - self.base]
        if present.any():
            self._seen = True
        if present.all():
            return
        miss = ~present
        edges = np.flatnonzero(np.diff(np.concatenate([[0], miss.view(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            self.runs.add(lo + int(a), int(b - a))

    # -- state -------------------------------------------------------------------------
    @property
    def last_missing(self) -> int:
        """The newest missing sample among the certain ones (-1: none yet)."""
        last = self.runs._last
        return -1 if last is None else last[0] + last[1] - 1

    @property
    def lost(self) -> int:
        """Missing samples among the certain ones (lost, flagged, frozen or corrupted)."""
        return self.runs.samples

    def frozen_now(self) -> list[int]:
        """Newtonmeters frozen at the newest sample."""
        return np.flatnonzero(self._fz_run >= FROZEN_RUN).tolist()

    def stopped(self, samples: int) -> str | None:
        """Why the newest ``samples`` samples are none of them usable yet, or None.

        All missing (lost or flagged: the data have stopped), or a newtonmeter frozen for
        that long up to the newest sample. Unlike :meth:`failing_now` this is no fault,
        only no news: what comes after may still bridge it.
        """
        rows = self.n - self.base
        if rows <= 0 or samples < 1:
            return None
        if rows >= samples and not self._p[rows - samples:rows].any():
            present = np.flatnonzero(self._p[:rows])
            run = rows - (int(present[-1]) + 1 if len(present) else 0)
            return f"the newest {run * self.h:.2f} s of samples are missing"
        frozen = [nm for nm in range(NEWTONMETERS) if self._fz_run[nm] >= max(samples,
                                                                               FROZEN_RUN)]
        if frozen:
            return (f"newtonmeter {', '.join(map(str, frozen))} frozen for the newest "
                    f"{max(self._fz_run[frozen]) * self.h:.2f} s")
        return None

    def failing_now(self, samples: int) -> str | None:
        """Why a newtonmeter's every sample of the last ``samples`` failed, or None.

        Frozen or flagged for that long, up to the newest sample: the evidence of a
        fault, for as long as it lasts.
        """
        why = []
        for nm in self.frozen_now():
            if self._fz_run[nm] >= samples:
                why.append(f"newtonmeter {nm} frozen (bit-identical readings) for "
                           f"{self._fz_run[nm] * self.h:.1f} s")
        for nm, upto in sorted(self._last_flag.items()):
            if upto == self.n and upto - self._flag_since[nm] >= samples:
                kinds = self.flagged[nm]
                why.append(f"newtonmeter {nm} flagged {', '.join(sorted(kinds))} for "
                           f"{(upto - self._flag_since[nm]) * self.h:.1f} s")
        return "; ".join(why) or None

    def newtonmeter_health(self) -> list[dict]:
        """Per newtonmeter ``status``, ``degraded`` and ``reason`` (the batch's health).

        ``status``: valid, invalid (bad at the newest sample), no data, initialising.
        """
        out = []
        n = self.n
        for nm in range(NEWTONMETERS):
            kinds = self.flagged.get(nm, {})
            reasons = [f"{c} samples flagged {k}" for k, c in sorted(kinds.items())]
            last_bad = self._last_flag.get(nm) == n
            for first, count in self.frozen[nm]:
                reasons.append(f"frozen (bit-identical readings) at samples {first}.."
                               f"{first + count - 1}")
                last_bad = last_bad or first + count == n
            if self.first is None or n - self.first < 2 * self.s + 1:
                status = "initialising"
            elif not self._seen:
                status = "no data"
            elif last_bad:
                status = "invalid"
            else:
                status = "valid"
            if reasons:
                reasons.append("those samples are missing measurements, bridged")
            out.append({"status": status, "degraded": bool(reasons),
                        "reason": "; ".join(reasons)})
        return out

    def health(self) -> dict:
        """What was missing and what was done about it (both navigators' health)."""
        return {
            "lost_samples": self.lost,
            "gap_count": self.runs.count,
            "gaps": self.runs.listing(),
            "missing_by_kind": dict(self.missing_kinds),
            "corrupted_samples": list(self.corrupted),
            "splits": [{"first": s.first, "count": s.count, "reason": s.reason}
                       for s in self.splits],
            "split_count": self.split_count,
        }


def events_to(target, events) -> None:
    """Feed a receiver's events (samples, gaps, idle ``None``) to a navigator.

    ``target`` has ``push_sample(k, readings)`` and ``push_gap(count, reason,
    newtonmeters, first=k)`` (both navigators). A sample with any reading flagged
    invalid or saturated is a missing sample, with the newtonmeters flagged named.
    """
    for ev in events:
        if ev is None:
            continue
        if isinstance(ev, Gap):
            target.push_gap(ev.count, "lost", first=ev.first_index)
            continue
        status = ev.status
        if status.any():
            status = np.asarray(status)
            inv = np.any(status & Status.INVALID, axis=1)
            sat = np.any(status & Status.SATURATED, axis=1)
            kind = "invalid" if inv.any() else "saturated"
            target.push_gap(1, kind, np.flatnonzero(inv | sat), first=ev.index)
            continue
        target.push_sample(ev.index, ev.specific_force)
