"""The online navigator: the smoothed fit as a square-root information filter.

:class:`OnlineNavigator` answers at every sample with memory constant in the record's
length, and at the end of a record gives the ``smoothed`` method's estimate
(:mod:`gradnav.estimation.smoother`) to a small fraction of its sigma.

The model is the smoothed fit's, unchanged: at every measured sample k the six
whitened tensor components (:func:`gradnav.estimation.smoother.tensor_rows`, the same whitening,
Jacobians and priors), and the rate walk ``W(t_(k+1)) = W(t_k) + d_k``,
``d_k ~ N(0, Q)`` (Q from :func:`~gradnav.estimation.noise.noise_model`, plus a bridge's
estimated error spread over the steps across its gap, as
:func:`~gradnav.estimation.noise.bridge_step_var` does), with the smoothed fit's full
model of Psi (issue 19): Psi_k as integrated here turns by ``G_k theta - H_k + e_k``
(t0 body axes), ``G_k = int Psi [I, r_j] dt``, ``H_k = int Psi [I, r_j] theta_used dt``
(the constants each kinematics step was integrated with) and ``e_k = int Psi W dt``.
The state is ``x = (W_k, e_k, Delta omega0, c, delta, u)``: the walk at the current
sample, its attitude integral, the constants, the rotation vector of the correction of
C* = C(t0) in body axes at t0, and the anomaly coordinates the smoothed fit would
estimate. Its information is kept as an upper-triangular ``[R | z]``
(:class:`gradnav.estimation.walkattitude.WalkAttitudeSRIF`, Bierman's SRIF; e follows W
by the trapezoid rule, substituted exactly): each sample is one Householder QR of R,
the walk's step rows and the sample's six rows, which eliminates ``W_(k-1)``, so R
stays (6 + p) x (6 + p). The answer is ``F C* exp(-Phi(G theta - H + e)) Psi`` and its
sigma that of ``delta - e - G theta`` (over 1 h the walk's integral alone is ~0.4"
here, 26 sigma, when left out). For a linear problem the constants and
``W_n`` this gives at the last sample *are* the batch smoother's
(:func:`gradnav.estimation.linear.solve_linear`; tests/test_online.py checks it to rounding):
the filter's marginal of a constant after the last sample is the smoother's.

Start-up (status INITIALISING): the first ``init_s`` seconds are buffered and the batch
``whole_record`` and ``smoothed`` methods run on them (a
:class:`~gradnav.estimation.methods.MethodContext` over the buffer), which gives the
branch, the reading noise and a linearization point (Delta omega0, c, C*, the 10-s MAP).
If they refuse, the buffer grows (x2) up to ``max_init_s``; then the status is FAULT
with the reason. The buffered samples then go
through the filter, linearized at that point, and the buffer is dropped.

Nonlinearity: after the start-up every block of ``block`` samples is linearized at the
estimate so far, and after each block the reference moves to the new estimate
(``x_ref <- x_ref + R^-1 z``, ``z <- 0``; the attitude increment is absorbed into
C*, first order in the chart). Samples already absorbed keep the Jacobians of the
point they were linearized at: the neglected second-order terms are those of the
start-up error (a few arcmin of azimuth at 10 s) squared, ~1e-6 rad (0.2"), well below
the end-of-record azimuth sigma (~0.25' = 15").

omega* and r_j are integrated online (:class:`~gradnav.model.quadrature.OnlineIntegrator`,
the navigator's own rates); gaps are bridged as :class:`~gradnav.estimation.navigator.Navigator`
does (:func:`~gradnav.model.quadrature.bridge` over at most :data:`MAX_BRIDGE_WIDTH` samples
each side, kept in a bounded look-back buffer); a run of missing samples longer than
:data:`MAX_GAP` is a FAULT, and so is a sample whose tensor rows add more than
:data:`RESIDUAL_LIMIT` times their noise to the fit's cost (a reading corrupted past the
frames' checks: the answer would no longer be within its sigma). A frozen newtonmeter
is found as the batch navigator finds it (:data:`gradnav.estimation.navigator.FROZEN_RUN`
bit-identical readings while another's change):
its samples are missing measurements from its first repeat, bridged, and the status
DEGRADED; so every sample is held back FROZEN_RUN samples before it is integrated.
:attr:`OnlineNavigator.health` counts what was missing, by the reason given to
:meth:`~OnlineNavigator.push_gap`, the frozen newtonmeters, the bridges and the fault.

Psi(t_k, t0) is integrated with the same kinematics, a few steps a call
(:func:`~gradnav.model.kinematics.integrate_attitude_steps`: the numbers of
:func:`~gradnav.model.kinematics.integrate_attitude` to rounding at a small fixed cost),
from the rates corrected
with the estimate current when the step is integrated (the batch corrects them with
one estimate for the whole record): the difference is the change of Delta omega0 over
the record times its length, ~2e-10 s^-1 x 150 s = 3e-8 rad (0.006"), which G and H
carry (over 1 h it is ~0.07", beyond the sigma).

Not done online: the noise level after the start-up (it scales every row alike, so
only the reported sigma would change), and the paper's k2, k3 (held at the start-up
values, as the batch fit does).

Cost: a block has a fixed cost (the kinematics, the rows, the shift: ~1 ms) besides
its per-sample one (the SRIF's QR, ~15 us), so samples pushed one at a time are taken
in ``block`` at a time (the default, 32 samples: pushed one at a time and answering
at 10 Hz, ~110x real time of CPU, the answer 0.26 s behind on average;
benchmarks/bench_online.py measures it).

The answer lags the newest sample by FROZEN_RUN, the quadrature's block (2s samples), the
kinematics' step and ``block``; :attr:`NavSolution.sample` says which sample it is.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dgeqrf, dtrtri, dtrtrs
from scipy.spatial.transform import Rotation

from gradnav.estimation.matching import Epochs, Problem
from gradnav.estimation.methods import MethodContext, WholeRecord, method_sigma
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.navigator import FROZEN_RUN
from gradnav.estimation.noise import estimate_reading_noise, noise_model
from gradnav.estimation.smoother import ATT_SCALE, Smoothed, tensor_rows, unknown_scales
from gradnav.estimation.walkattitude import W_SCALE, WalkAttitudeSRIF
from gradnav.exceptions import EstimationRefused, InputError
from gradnav.model.errormodels import corrected
from gradnav.model.kinematics import integrate_attitude_steps
from gradnav.model.orientation import earth_increment
from gradnav.model.quadrature import Bridge, OnlineIntegrator, bridge, bridge_nodes, half_width
from gradnav.model.tensor import check_readings, differences, vee
from gradnav.solution import NavSolution, NavStatus

__all__ = ["MAX_BRIDGE_WIDTH", "MAX_GAP", "RESIDUAL_LIMIT", "OnlineNavigator",
           "WalkSRIF"]

MAX_BRIDGE_WIDTH = 1000
"""Present samples a bridge looks at on each side of a gap, at most (10 s at 100 Hz)."""
MAX_GAP = 1000
"""Longest gap bridged, samples; a longer one is a FAULT (nothing to bridge it with)."""

RESIDUAL_LIMIT = 1000.0
"""Largest cost a sample may add per whitened tensor row (:meth:`WalkSRIF.update`; ~1
where the model holds: chi-square with 6 degrees of freedom over 6); above it
the status is FAULT. Measured, the largest of a sample over 60 s: at most 5.3 on each
scenario of ``models/`` that navigates (seed 0); on §7 seed 5, 4.5 with 12 % of the
samples missing and 7.4 with an anomaly of 3e-10 s^-2 not told. With a one-sample spike
on one reading (a corruption past the frames' checks: P01's CRC-8 misses 0.5 % of 3-bit
flips; §7, seed 0) of 1e-8 m/s^2: 605 (the answer moves by 0.2 sigma); 2e-8: 2.4e3;
1e-7: 6e4 (the answer would end 3.6 sigma off). A spike is integrated into omega* for
good and the filter does not re-initialise, so the FAULT stays."""
_LOOKBACK = 2 * MAX_BRIDGE_WIDTH  # readings kept behind the integrator, for bridges


class WalkSRIF:
    """Square-root information filter of :func:`~gradnav.estimation.linear.solve_linear`.

    Minimizes ``sum_k |r_k - Jw_k w_k - Jt_k theta|^2 + sum_k |w_(k+1) - w_k - m_k|^2_(Q_k^-1)
    + sum_i P_i (theta_now_i + theta_i)^2`` with ``w_0 = 0``, one sample at a time:
    ``|R x - z|^2`` over ``x = (w_k, theta)`` holds everything seen so far.

    Parameters
    ----------
    p : int
        Number of constants theta.
    prior_precision : array_like, shape (p,), optional
        P (0: none).
    theta_now : array_like, shape (p,), optional
        The constants' current values (zero if omitted).
    """

    def __init__(self, p: int, prior_precision: ArrayLike | None = None,
                 theta_now: ArrayLike | None = None) -> None:
        self.p = int(p)
        sp = np.sqrt(np.zeros(p) if prior_precision is None
                     else np.asarray(prior_precision, dtype=float))
        now = np.zeros(p) if theta_now is None else np.asarray(theta_now, dtype=float)
        # Before the first step w = w_0 = 0 is known: only theta's rows are kept.
        self._r = np.diag(sp)
        self._z = -sp * now
        self.n = 0  # samples seen
        np_ = 3 + self.p
        # the general update's matrix, columns (w_(k-1), w_k, theta, z); the R part of a
        # QR result is upper-triangular below its garbage (Householder vectors)
        self._a = np.zeros((np_ + 9, np_ + 4), order="F")
        self._up = np.triu(np.ones((np_, np_ + 1)))
        self._s_last: NDArray | None = None

    def update(self, rows: NDArray | None, s_step: NDArray | None = None,
               m: NDArray | None = None) -> float:
        """The next sample: the walk's step to it (not before sample 0), then its rows.

        Parameters
        ----------
        rows : ndarray, shape (e, 3 + p + 1), or None
            The sample's rows ``[Jw_k, Jt_k, r_k]`` (None: a missing sample, no rows).
        s_step : ndarray, shape (3, 3)
            Upper square root of the step's information, ``S'S = Q^-1`` (ignored at
            sample 0).
        m : ndarray, shape (3,), optional
            The step's prior mean.

        Returns
        -------
        float
            What the sample adds to the least-squares cost ``|R x - z|^2`` at the new
            optimum (the QR's last diagonal entry, squared): on whitened rows of a model
            that holds, about the number of rows on average.
        """
        p, e = self.p, 0 if rows is None else len(rows)
        np_ = 3 + p
        if self.n == 0:  # w_0 = 0: the rows on theta alone
            if e:
                t = _qr_r(np.vstack([np.column_stack([self._r, self._z]), rows[:, 3:]]))
                self._r, self._z = np.triu(t[:p, :p]), t[:p, p].copy()
            self.n = 1
            return float(t[p, p]) ** 2 if e else 0.0
        sm = np.zeros(3) if m is None else s_step @ m
        if self.n == 1:  # the first step: w_1 = d_0, columns (w_1, theta, z)
            blocks = [np.column_stack([np.zeros((p, 3)), self._r, self._z]),
                      np.column_stack([s_step, np.zeros((3, p)), sm])]
            if e:
                blocks.append(rows)
            t = _qr_r(np.vstack(blocks))
            self._rz = t[:np_, :np_ + 1] * self._up
            self.n = 2
            return float(t[np_, np_]) ** 2 if e else 0.0
        # eliminating w_(k-1) keeps R (3 + p) square
        a = self._a
        a[:np_, :3] = self._rz[:, :3]
        a[:np_, 6:] = self._rz[:, 3:]
        if s_step is not self._s_last:
            a[np_:np_ + 3, :3] = -s_step
            a[np_:np_ + 3, 3:6] = s_step
            self._s_last = s_step
        a[np_:np_ + 3, -1] = sm
        if e:
            a[np_ + 3:np_ + 3 + e, 3:] = rows
            t = _qr_r(a[:np_ + 3 + e])
        else:
            t = _qr_r(a[:np_ + 3])
        self._rz = t[3:3 + np_, 3:] * self._up
        self.n += 1
        return float(t[np_ + 3, np_ + 3]) ** 2 if e else 0.0

    @property
    def _rr(self) -> tuple[NDArray, NDArray]:
        if self.n <= 1:
            return self._r, self._z
        return self._rz[:, :-1], self._rz[:, -1]

    def estimate(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The least-squares (w_k, theta) of everything so far: (3,), (p,).

        Raises
        ------
        numpy.linalg.LinAlgError
            If the information is singular (too little seen yet).
        """
        r, z = self._rr
        x = _tri_solve(r, z)
        if self.n <= 1:
            return np.zeros(3), x
        return x[:3], x[3:]

    def covariance(self) -> NDArray[np.float64]:
        """Covariance of (w_k, theta), (3 + p, 3 + p) (w rows zero at sample 0)."""
        r, _ = self._rr
        rinv = _tri_solve(r)
        cov = rinv @ rinv.T
        if self.n <= 1:
            out = np.zeros((3 + self.p, 3 + self.p))
            out[3:, 3:] = cov
            return out
        return cov

    def shift(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Move the origin to the estimate: returns it (as :meth:`estimate`), then z = 0."""
        w, th = self.estimate()
        if self.n <= 1:
            self._z = np.zeros_like(self._z)
        else:
            self._rz[:, -1] = 0.0
        return w, th


def _qr_r(a: NDArray) -> NDArray[np.float64]:
    """The triangular factor of a's Householder QR (upper part meaningful)."""
    qr, _, _, info = dgeqrf(a)
    if info:
        raise np.linalg.LinAlgError(f"QR failed (LAPACK info {info})")
    return qr


def _tri_solve(r: NDArray, b: NDArray | None = None) -> NDArray[np.float64]:
    """``R^-1 b`` for upper-triangular R, or ``R^-1`` when b is None.

    LAPACK's dtrtrs and dtrtri directly: scipy's solve_triangular with a matrix right-hand
    side goes through a threaded BLAS whose start-up costs milliseconds on a busy host.
    """
    d = np.abs(np.diag(r))
    if not np.all(np.isfinite(r)) or np.min(d) <= 1e-12 * np.max(d):
        raise np.linalg.LinAlgError("singular information (too little data yet)")
    x, info = dtrtri(r) if b is None else dtrtrs(r, b)
    if info:
        raise np.linalg.LinAlgError(f"triangular solve failed (LAPACK info {info})")
    return x


class OnlineNavigator:
    """The navigator's live answer at every sample: a filter form of ``smoothed``.

    Parameters
    ----------
    config : NavConfig
        What the navigator is told (``nav.toml``).
    init_s : float
        Seconds of samples buffered for the start-up fit (module docstring).
    max_init_s : float
        The start-up buffer grows (x2) up to this while the start-up fit refuses.
    align_arcmin : float
        ALIGNING until the azimuth sigma is below this, arcmin; NAVIGATING after.
    degraded_s : float
        DEGRADED for this long after a missing sample, s.
    block, max_block : int
        Samples linearized together, at least and at most (whole kinematics steps): a
        block is filtered as soon as ``block`` new samples are known (the answer's extra
        lag when samples come one by one), and up to ``max_block`` at once when more
        are (push_many of a record: the fixed cost of a block is then shared).
        :meth:`push` holds samples back until ``block`` of them are pending or the
        answer is asked for (any property or :meth:`solution`): the work is done a
        block at a time either way.

    Attributes
    ----------
    status : NavStatus
        INITIALISING, ALIGNING, NAVIGATING or FAULT (DEGRADED is :meth:`solution`'s, for
        a while after a missing sample).
    fault : str or None
        Why the status is FAULT.
    health : dict
        What is missing and what was done about it (:attr:`health`).

    Raises
    ------
    InputError
        For a configuration the online navigator cannot run (``fixed_theta`` aside,
        which it does not take).
    """

    def __init__(self, config: NavConfig, init_s: float = 10.0, max_init_s: float = 40.0,
                 align_arcmin: float = 1.0, degraded_s: float = 5.0, block: int = 32,
                 max_block: int = 512) -> None:
        self.cfg = config
        self.h = config.sample_step_s
        self.model = config.build_error_model()
        self.problem = Problem(self.model, config.t_j_invariants, config.extra_unknowns)
        self.align_arcmin = float(align_arcmin)
        self.max_init_s = float(max_init_s)
        if not 0 < init_s <= max_init_s:
            raise InputError(f"init_s: {init_s} must be in (0, max_init_s = {max_init_s}]")
        self._init_n = int(round(init_s / self.h)) + 1
        self._degraded_n = int(round(degraded_s / self.h))
        m = self.model.n_params
        self._ny = 3 + 3 * m
        self._integ = OnlineIntegrator(np.concatenate([config.omega0, np.zeros(3 * m)]),
                                       self.h, config.quadrature_order)
        self._s = self._integ.s
        self._step = step = 2 * half_width(config.kinematics_order)
        self._block = step * max(1, -(-int(block) // step))
        self._max_block = max(self._block, step * (int(max_block) // step))
        self._closed = False
        self._t_j, self._u_j = config.t_j, config.earth_rate  # computed properties
        # the timeline: readings (bridged where missing) of samples [_base, _n)
        cap = 2 * _LOOKBACK + 2 * MAX_BRIDGE_WIDTH + 4 * MAX_GAP
        self._f = np.full((cap, 4, 3), np.nan)
        self._p = np.zeros(cap, dtype=bool)  # measured
        self._ok = np.zeros(cap, dtype=bool)  # measured or bridged
        self._base = 0
        self._n = 0
        self._fed = 0  # samples handed to the integrator
        self._released = 0  # samples whose integrals are known
        self._last_missing = -1  # the last missing sample's index
        self._extra: dict[int, NDArray] = {}  # walk step index -> extra variance (3,)
        self._bridges_made = 0
        # push()'s samples not yet taken in (at most a block)
        self._pend_f = np.empty((self._block, 4, 3))
        self._pend = 0
        # health: missing samples by reason (frozen ones counted as found), the runs of
        # missing samples among the certain ones, the newtonmeters flagged or frozen
        self._missing_kinds: dict[str, int] = {}
        self._certain = 0  # samples whose presence is final (FROZEN_RUN behind the newest)
        self._lost = 0  # missing among them
        self._gaps = 0  # runs of missing samples among them
        self._certain_last_ok = True  # whether the last certain sample is present
        self._flagged: set[int] = set()
        # frozen detection (as Navigator._check_frozen): the last reading, the repeats
        self._fz_last = np.full((4, 3), np.nan)
        self._fz_run = np.zeros(4, dtype=int)
        self._frozen_nm: set[int] = set()
        # released, not yet filtered: readings, integrals, present (the first row is the
        # last kinematics step end once the filter runs)
        self._qf: list[NDArray] = []
        self._qy: list[NDArray] = []
        self._qp: list[NDArray] = []
        self._q0 = 0  # sample index of the queue's first row
        self._bridges: list[Bridge] = []  # those made during the start-up buffer
        self._status = NavStatus.INITIALISING
        self._fault: str | None = None
        self._filter: WalkAttitudeSRIF | None = None
        self._k = -1  # the last filtered sample
        # the cost a sample adds per whitened row (~1): the last block's mean, the
        # largest of a sample and that sample
        self._residual: float | None = None
        self._residual_max: float | None = None
        self._residual_at: int | None = None
        self._answer: tuple[tuple, NavSolution] | None = None  # solution()'s, by state

    # -- input -------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Sample indices so far, present or missing (the next sample's index)."""
        return self._n + self._pend

    def push(self, t: float, specific_force: ArrayLike) -> None:
        """Add one sample: time (s) and readings (4, 3) m/s^2 (as :meth:`push_many`).

        Checked at once; taken in when a block is pending or the answer is asked for.
        """
        if self._closed:
            raise InputError("the record was finished: no more samples")
        f = np.asarray(specific_force, dtype=float)
        if f.shape != (4, 3):
            raise ValueError(f"readings must have shape (4, 3), got {f.shape}")
        if not np.isfinite(f).all():
            raise ValueError("readings contain NaN or infinite values")
        k = self._n + self._pend
        expected = self.cfg.t0_s + k * self.h
        if not abs(float(t) - expected) <= 1e-3 * self.h:
            raise InputError(f"sample {k}: time {float(t):.9g} s is not the next sample time "
                             f"{expected:.9g} s (readings out of order, or a gap not reported)")
        self._pend_f[self._pend] = f
        self._pend += 1
        if self._pend == len(self._pend_f):
            self._flush()

    def _flush(self) -> None:
        """Take in push()'s pending samples."""
        if self._pend:
            n, self._pend = self._pend, 0
            self._take(self._pend_f[:n])

    def push_many(self, t: ArrayLike, specific_force: ArrayLike) -> None:
        """Add samples: times (n,) s and readings (n, 4, 3) m/s^2, consecutive, in order.

        Raises
        ------
        InputError
            For a time that is not the next sample time (as :meth:`Navigator.push_many`).
        ValueError
            For malformed readings.
        """
        if self._closed:
            raise InputError("the record was finished: no more samples")
        self._flush()
        t = np.asarray(t, dtype=float).ravel()
        f = check_readings(specific_force)
        if len(t) != len(f):
            raise ValueError(f"{len(t)} times for {len(f)} readings")
        expected = self.cfg.t0_s + (self._n + np.arange(len(t))) * self.h
        bad = np.flatnonzero(np.abs(t - expected) > 1e-3 * self.h)
        if len(bad):
            k = bad[0]
            raise InputError(f"sample {self._n + k}: time {float(t[k]):.9g} s is not the "
                             f"next sample time {float(expected[k]):.9g} s (readings out "
                             "of order, or a gap not reported)")
        for a in range(0, len(t), MAX_GAP):  # bounded pieces: the buffer never grows
            self._take(f[a:a + MAX_GAP])

    def _take(self, f: NDArray) -> None:
        """Checked readings (j <= MAX_GAP, 4, 3) of the next samples into the timeline."""
        if self._status == NavStatus.FAULT:
            self._n += len(f)  # counted, nothing more
            return
        i = self._grow(len(f))
        # a calibration is applied to the readings (the frozen check takes the raw ones)
        self._f[i:i + len(f)] = self.model.correct(f)
        self._p[i:i + len(f)] = True
        self._ok[i:i + len(f)] = True
        self._check_frozen(self._n - len(f), f)
        self._advance()

    def push_gap(self, count: int = 1, reason: str = "lost",
                 newtonmeters: Sequence[int] = ()) -> None:
        """Report ``count`` missing samples at the next indices.

        Parameters
        ----------
        count : int
            Samples missing.
        reason : str
            ``lost`` (not received), ``invalid`` or ``saturated`` (flagged): counted by
            reason in :attr:`health`.
        newtonmeters : sequence of int
            The newtonmeters whose readings were flagged (listed in :attr:`health`).
        """
        count = int(count)
        if count < 1:
            raise ValueError(f"a gap must have at least 1 sample, got {count}")
        self._flush()
        self._missing_kinds[reason] = self._missing_kinds.get(reason, 0) + count
        self._flagged.update(int(k) for k in newtonmeters)
        if self._status == NavStatus.FAULT:
            self._n += count
            return
        if count > MAX_GAP:
            self._n += count
            self._fail(f"a gap of {count} samples at sample {self._n - count}: longer than "
                       f"{MAX_GAP}, cannot be bridged")
            return
        i = self._grow(count)
        self._f[i:i + count] = np.nan
        self._p[i:i + count] = False
        self._ok[i:i + count] = False
        self._last_missing = self._n - 1
        self._advance()

    def _check_frozen(self, start: int, f: NDArray) -> None:
        """Samples ``start ..`` (readings f): a frozen newtonmeter's are missing.

        As :meth:`gradnav.estimation.navigator.Navigator._check_frozen`: a newtonmeter whose three
        readings repeat bit for bit for :data:`~gradnav.estimation.navigator.FROZEN_RUN` samples
        while another's change is missing from its first repeat until it changes.
        """
        prev = np.concatenate([self._fz_last[None], f[:-1]])
        same = np.all(f == prev, axis=2)  # (j, 4)
        self._fz_last = f[-1].copy()
        if not same.any():
            self._fz_run[:] = 0
            return
        b0, run = self._base, self._fz_run
        for i in range(len(f)):
            row = same[i]
            if row.all():  # the world, not one sensor, stands still: tells nothing
                continue
            run = np.where(row, run + 1, 0)
            k = start + i
            frozen = np.flatnonzero(run >= FROZEN_RUN)
            if len(frozen):
                lo = k  # from the first repeat of a newly frozen one, else this sample
                for nm in frozen.tolist():
                    first = k - int(run[nm]) + 1  # its first repeat
                    if run[nm] == FROZEN_RUN:
                        self._frozen_nm.add(nm)
                        lo = min(lo, first)
                newly = int(np.count_nonzero(self._p[lo - b0:k + 1 - b0]))
                self._missing_kinds["frozen"] = self._missing_kinds.get("frozen", 0) + newly
                self._p[lo - b0:k + 1 - b0] = False
                self._ok[lo - b0:k + 1 - b0] = False
                self._f[lo - b0:k + 1 - b0] = np.nan
                self._last_missing = max(self._last_missing, k)
        self._fz_run = run

    def _grow(self, count: int) -> int:
        """Room for ``count`` more samples; returns the row of the first."""
        keep = min(self._released, self._fed - _LOOKBACK)
        if self._n + count - self._base > len(self._p) and keep > self._base:
            d, used = keep - self._base, self._n - self._base
            for arr in (self._f, self._p, self._ok):
                arr[:used - d] = arr[d:used]
            self._base = keep
        if self._n + count - self._base > len(self._p):
            raise RuntimeError("online navigator buffer overflow (a bug: bounds broken)")
        row = self._n - self._base
        self._n += count
        return row

    def _advance(self, closing: bool = False) -> None:
        """Bridge the gaps whose windows are complete, integrate what is known.

        ``closing``: the record's end; bridge with the samples there are and flush.
        """
        if self._status == NavStatus.FAULT:
            return
        b0 = self._base
        # samples within FROZEN_RUN of the newest may still turn out frozen
        certain = self._n if closing else max(self._n - FROZEN_RUN, self._certain)
        if certain > self._certain:
            self._count_missing(self._p[self._certain - b0:certain - b0])
            self._certain = certain
        if self._n and not self._ok[self._n - 1 - b0]:
            ok = np.flatnonzero(self._ok[self._fed - b0:self._n - b0])
            run = self._n - (self._fed + int(ok[-1]) + 1 if len(ok) else self._fed)
            if run > MAX_GAP:
                frozen = np.flatnonzero(self._fz_run >= FROZEN_RUN).tolist()
                why = (f"newtonmeter {', '.join(map(str, frozen))} frozen" if frozen
                       else "samples missing")
                self._fail(f"{why} for {run} samples up to sample {self._n - 1}: longer "
                           f"than {MAX_GAP}, cannot be bridged")
                return
        pos = self._fed
        while True:
            miss = np.flatnonzero(~self._ok[pos - b0:certain - b0])
            if not len(miss):
                break
            first = pos + int(miss[0])
            nxt = np.flatnonzero(self._ok[first - b0:certain - b0])
            if not len(nxt):  # the gap may still grow
                break
            count = int(nxt[0])
            width = min(bridge_nodes(self._s, count), MAX_BRIDGE_WIDTH)
            if first + count + width > certain and not closing:
                break
            if not self._bridge(first, count, width, certain):
                self._fail(f"the gap at samples {first}..{first + count - 1} has too few "
                           "measured samples around it to bridge")
                return
            pos = first + count
        bad = np.flatnonzero(~self._ok[self._fed - b0:certain - b0])
        frontier = self._fed + int(bad[0]) if len(bad) else certain
        vals = np.empty((0, self._ny))
        if frontier > self._fed:
            f = self._f[self._fed - b0:frontier - b0]
            rates = np.concatenate(
                [vee(differences(f) / self.cfg.arms_m),
                 vee(self.model.q_from_readings(f)).reshape(len(f), -1)], axis=1)
            vals = self._integ.push_many(rates)
            self._fed = frontier
        if closing and self._fed > 2 * self._s:  # the samples after the last block
            vals = np.concatenate([vals, self._integ.flush()])
        if len(vals):
            lo = self._released - b0
            self._qf.append(self._f[lo:lo + len(vals)].copy())
            self._qy.append(vals)
            self._qp.append(self._p[lo:lo + len(vals)].copy())
            self._released += len(vals)
        if len(vals) or closing:
            self._consume(closing)

    def _count_missing(self, present: NDArray) -> None:
        """Health's counters over newly certain samples (``present`` (j,) bool)."""
        if present.all():
            self._certain_last_ok = True
            return
        miss = ~present
        self._lost += int(np.count_nonzero(miss))
        prev = np.concatenate([[self._certain_last_ok], present[:-1]])
        self._gaps += int(np.count_nonzero(miss & prev))
        self._certain_last_ok = bool(present[-1])

    def _bridge(self, first: int, count: int, width: int, limit: int) -> bool:
        """Fill samples ``first .. first + count - 1`` (as :meth:`Navigator._bridge`)."""
        order, b0 = self.cfg.quadrature_order, self._base
        end = first + count
        for _ in range(4):  # widen where too few samples in the window are present
            lo, hi = max(b0, first - width), min(limit, end + width)
            known = np.arange(lo, hi)[self._p[lo - b0:hi - b0]]
            if len(known) >= order + 2 or (lo == b0 and hi == limit):
                break
            width *= 2
        if len(known) < order + 2:
            return False
        f = self._f[known - b0]
        rates = vee(differences(f) / self.cfg.arms_m)
        filled, info = bridge(known, rates, np.arange(first, end), self.h, order,
                              fill=f.reshape(len(f), 12))
        self._f[first - b0:end - b0] = filled.reshape(count, 4, 3)
        self._ok[first - b0:end - b0] = True
        self._bridges_made += 1
        if self._status == NavStatus.INITIALISING:
            self._bridges.append(info)
        # the walk's steps from the sample before the gap to the one after it
        # (gradnav.estimation.noise.bridge_step_var)
        lo_s, hi_s = max(first - 1, 0), first + count
        var = np.asarray(info.added_error[:3]) ** 2 / (hi_s - lo_s)
        for j in range(lo_s, hi_s):
            self._extra[j] = self._extra.get(j, 0.0) + var
        return True

    def _fail(self, why: str) -> None:
        self._status = NavStatus.FAULT
        self._fault = why
        self._qf, self._qy, self._qp = [], [], []

    # -- the estimator -----------------------------------------------------------------
    def _queue(self) -> tuple[NDArray, NDArray, NDArray]:
        f, y, p = (np.concatenate(q) for q in (self._qf, self._qy, self._qp))
        self._qf, self._qy, self._qp = [f], [y], [p]
        return f, y, p

    def _consume(self, final: bool = False) -> None:
        if self._status == NavStatus.FAULT:
            return
        n_q = sum(len(a) for a in self._qp)
        if self._filter is None:
            if self._q0 + n_q >= self._init_n or (final and n_q):
                self._start(final)
            return
        # whole kinematics steps, at least `block` samples after the queue's first row
        while n_q - 1 >= self._block:
            f, y, p = self._queue()
            b = min(n_q - 1, self._max_block) // self._step * self._step
            self._filter_block(f[:b + 1], y[:b + 1], p[:b + 1])
            if self._status == NavStatus.FAULT:
                return
            self._qf, self._qy, self._qp = [f[b:]], [y[b:]], [p[b:]]
            self._q0 += b
            n_q -= b
        if final and n_q > 1:  # the record's last samples: the kinematics' tail window
            f, y, p = self._queue()
            cf, cy, cp = self._ctx
            self._psi_q = self._ctx_q
            self._q0 -= len(cf) - 1
            self._filter_block(np.concatenate([cf, f[1:]]), np.concatenate([cy, y[1:]]),
                               np.concatenate([cp, p[1:]]), new_from=len(cf))
            self._qf, self._qy, self._qp = [f[-1:]], [y[-1:]], [p[-1:]]
            self._q0 += len(cf) - 1 + n_q - 1

    def finish(self) -> NavSolution:
        """End of the record: bridge what is pending, filter the last samples.

        Gaps at the end are cut off (as :meth:`Navigator.result` does); after this the
        navigator takes no more samples. Returns :meth:`solution`.
        """
        if not self._closed:
            self._flush()
            self._closed = True
            self._advance(closing=True)
        return self.solution()

    def _start(self, final: bool = False) -> None:
        """The start-up fit on the buffer; then the buffer through the filter."""
        f, y, p = self._queue()
        ctx = MethodContext(self.cfg, self.problem, f, y, present=p.copy(),
                            bridges=list(self._bridges))
        try:
            ctx.results["whole_record"] = WholeRecord(self.cfg, self.problem).estimate(ctx)
            start = ctx.results["whole_record"]
            sm = Smoothed(self.cfg, self.problem)
            try:
                start = sm.estimate(ctx)
            except EstimationRefused:
                pass  # the whole-record fit is a linearization point too
        except EstimationRefused as exc:
            n_next = 2 * (self._init_n - 1) + 1
            if final or (n_next - 1) * self.h > self.max_init_s + 1e-9:
                self._fail(f"start-up fit refused on {len(f)} samples: "
                           f"{str(exc).splitlines()[0]}")
            else:
                self._init_n = n_next
            return
        self.branch = start.branch
        self._theta = start.match.theta.copy()
        self._mat = start.mat_je_ref.copy()
        basis, u_sd = sm.anomaly_unknowns()
        self._basis, self._u = basis, np.zeros(len(basis))
        self._hidden_u = len(basis) < 5
        nc = 3 + self.model.n_params
        self._free = np.arange(nc)
        self._sc, prior = unknown_scales(self.problem, self._free, u_sd)
        ep = ctx.epochs(np.flatnonzero(p))
        self.reading_noise = float(estimate_reading_noise(self.problem, ep, self._theta))
        self._lw, self._qstep = noise_model(self.problem, self._theta, self.reading_noise,
                                            self.h, self.cfg.quadrature_order)
        self._s_step = np.linalg.cholesky(np.linalg.inv(self._qstep / W_SCALE**2)).T
        now = np.concatenate([self._theta[self._free], np.zeros(3), self._u]) / self._sc
        # the walk, its attitude integral e and the constants (gradnav.smoother's full
        # model): Psi as integrated here turns by G theta - H + e, G = int Psi [I, r_j],
        # H = int Psi [I, r_j] theta_used (the theta each step was integrated with)
        self._filter = WalkAttitudeSRIF(len(self._sc), prior, now)
        self._w = np.zeros(3)
        self._e_scale = self.h * W_SCALE
        self._g_att = np.zeros((3, nc))
        self._h_att = np.zeros(3)
        self._e_ref = np.zeros(3)  # e's reference at the last filtered sample, rad
        self._prev: tuple[NDArray, NDArray, NDArray] | None = None  # Psi, g, g theta
        self._psi_q = np.array([1.0, 0.0, 0.0, 0.0])
        self._bridges = []
        # the buffer: whole kinematics steps at the start-up point, unshifted
        nb = (len(f) - 1) // self._step * self._step
        if nb < self._step:
            self._fail(f"only {len(f)} samples: too few to estimate anything")
            return
        self._filter_block(f[:nb + 1], y[:nb + 1], p[:nb + 1], new_from=0, shift=False)
        if self._status == NavStatus.FAULT:
            return
        self._qf, self._qy, self._qp = [f[nb:]], [y[nb:]], [p[nb:]]
        self._q0 = nb
        self._status = NavStatus.ALIGNING
        self._shift()
        self._consume(final)

    def _filter_block(self, f: NDArray, y: NDArray, p: NDArray, new_from: int = 1,
                      shift: bool = True) -> None:
        """Samples ``_q0 ..``: rows from ``new_from`` on are new; Psi from row 0's.

        Row 0 is a kinematics step end whose Psi is :attr:`_psi_q`; the rows before
        ``new_from`` are there for the kinematics only (filtered already).
        """
        cfg, m = self.cfg, self.model.n_params
        n = len(f)
        k = self._q0 + np.arange(n)
        t = cfg.t0_s + k * self.h
        ep = Epochs(t, differences(f) / cfg.arms_m, y[:, :3], self.model.q_from_readings(f),
                    y[:, 3:].reshape(n, m, 3))
        dw0, c, _ = self.problem.split(self._theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        q = integrate_attitude_steps(vee(n_c), w_c[0], self.h, cfg.kinematics_order,
                                     cfg.kinematics_variant, q0=self._psi_q)
        # the last whole step, for the record's tail (finish)
        last = (n - 1) // self._step * self._step
        lo = last - self._step
        if lo >= 0:
            self._ctx = (f[lo:last + 1].copy(), y[lo:last + 1].copy(), p[lo:last + 1].copy())
            self._ctx_q = q[lo]
        self._psi_q = q[-1]
        new = slice(new_from, n)
        psi = Rotation.from_quat(q[new], scalar_first=True).as_matrix()
        ep = ep.select(new)
        fm = earth_increment(ep.t, cfg.t0_s, self._u_j)
        ft = np.swapaxes(fm, -1, -2)
        ub = ft[:, None] @ self._basis @ fm[:, None]
        # Psi's turn (trapezoid, continued from the last filtered sample): G, H and
        # e's reference (the walk's reference w integrated)
        nc = 3 + m
        th = self._theta[:nc]
        g = np.concatenate([psi, np.einsum("kab,kjb->kaj", psi, ep.r)], axis=2)
        gth = g @ th
        first = self._prev is None  # sample 0: G, H and e start at 0 there
        if first:
            p_psi, p_g, p_gth = psi[:1], g[:1], gth[:1]
        else:
            p_psi, p_g, p_gth = (a[None] for a in self._prev)
        half = 0.5 * self.h

        def cum(prev, cur, start):
            x = cur if first else np.concatenate([prev, cur])
            out = np.cumsum(half * (x[1:] + x[:-1]), axis=0)
            if first:
                out = np.concatenate([np.zeros_like(x[:1]), out])
            return start + out

        g_k = cum(p_g, g, self._g_att)
        h_k = cum(p_gth, gth, self._h_att)
        e_k = cum(np.einsum("kab,b->ka", p_psi, self._w), np.einsum("kab,b->ka", psi, self._w),
                  self._e_ref)
        psi_m = Rotation.from_rotvec(-(g_k @ th - h_k + e_k)).as_matrix() @ psi
        epw = Epochs(ep.t, ep.n_star, ep.omega_star - self._w, ep.q, ep.r)
        _, rw, jw, jt = tensor_rows(self.problem, epw, self._theta, self._free, self._sc,
                                    self._mat, psi_m, ft @ self._t_j @ fm, self._lw, ub,
                                    self._u)
        nf = len(self._free)
        j_att = jt[:, :, nf:nf + 3]
        jt[:, :, :nf] -= j_att @ (g_k[:, :, self._free] * (self._sc[:nf] / ATT_SCALE))
        rows = np.concatenate([jw, -j_att * (self._e_scale / ATT_SCALE), jt, rw[:, :, None]],
                              axis=2)
        present = p[new]
        upd = self._filter.update
        cost = np.zeros(len(present))
        psi_prev = p_psi[0]
        for i, kk in enumerate(k[new].tolist()):
            s_step = self._s_step
            if self._extra:
                extra = self._extra.pop(kk - 1, None)
                if extra is not None:
                    s_step = np.linalg.cholesky(np.linalg.inv(
                        (self._qstep + extra[:, None] * np.eye(3)) / W_SCALE**2)).T
            cost[i] = upd(rows[i] if present[i] else None, s_step, psi_prev, psi[i])
            psi_prev = psi[i]
        if present.any():
            cost /= rows.shape[1]  # per whitened row: ~1 where the model holds
            worst = int(np.argmax(cost))
            self._residual = float(cost[present].mean())
            if self._residual_max is None or cost[worst] > self._residual_max:
                self._residual_max, self._residual_at = float(cost[worst]), int(k[new][worst])
            if cost[worst] > RESIDUAL_LIMIT:
                self._fail(f"sample {int(k[new][worst])}: its tensor residual is "
                           f"{cost[worst]:.3g} times its noise: a reading corrupted past the "
                           "frames' checks, or a world the error model does not describe "
                           "(the answer would no longer be within its sigma)")
                return
        self._k = int(k[-1])
        self._last = (ep.t[-1], psi[-1], fm[-1], ep.omega_star[-1], ep.r[-1])
        self._g_att, self._h_att, self._e_ref = g_k[-1], h_k[-1], e_k[-1]
        self._prev = (psi[-1], g[-1], gth[-1])
        if shift:
            self._shift()

    def _shift(self) -> None:
        """Move the linearization point to the estimate (module docstring)."""
        try:
            x = self._filter.shift()
        except np.linalg.LinAlgError:
            return  # too little information yet: keep the point
        nf = len(self._free)
        w, e, x = x[:3], x[3:6], x[6:]
        xs = x * self._sc
        self._w = self._w + w * W_SCALE
        self._e_ref = self._e_ref + e * self._e_scale
        self._theta[self._free] += xs[:nf]
        self._mat = self._mat @ Rotation.from_rotvec(xs[nf:nf + 3]).as_matrix()
        self._u = self._u + xs[nf + 3:]

    # -- output ------------------------------------------------------------------------
    @property
    def status(self) -> NavStatus:
        """INITIALISING, ALIGNING, NAVIGATING or FAULT (:meth:`solution` adds DEGRADED)."""
        self._flush()
        if self._status == NavStatus.ALIGNING:
            self.solution()  # the switch to NAVIGATING is the answer's
        return self._status

    @property
    def fault(self) -> str | None:
        """Why the status is FAULT (None otherwise)."""
        self._flush()
        return self._fault

    @property
    def bridges_made(self) -> int:
        """Gaps bridged so far."""
        self._flush()
        return self._bridges_made

    @property
    def health(self) -> dict:
        """What is missing and what was done about it, so far.

        ``lost_samples``: missing samples (lost, flagged or frozen) among those whose
        presence is final (all but the newest :data:`~gradnav.estimation.navigator.FROZEN_RUN`
        before :meth:`finish`); ``gap_count``: runs of them; ``missing_by_kind``: samples
        by the reason :meth:`push_gap` was given, and ``frozen`` (found by the
        navigator); ``bridges``: gaps bridged; ``flagged_newtonmeters``,
        ``frozen_newtonmeters``: indices (0..3) ever flagged by the receiver or found
        frozen; ``frozen_now``: those frozen at the newest sample; ``residual_per_row``:
        the cost the last block's samples added per whitened tensor row (~1 where the
        model holds), ``residual_per_row_max`` and ``residual_max_sample``: the largest
        of one sample so far and that sample (above :data:`RESIDUAL_LIMIT`, a FAULT;
        None before the first filtered sample);
        ``fault``: the FAULT's reason or None.
        """
        self._flush()
        return {
            "lost_samples": self._lost,
            "gap_count": self._gaps,
            "missing_by_kind": dict(self._missing_kinds),
            "bridges": self._bridges_made,
            "flagged_newtonmeters": sorted(self._flagged),
            "frozen_newtonmeters": sorted(self._frozen_nm),
            "frozen_now": np.flatnonzero(self._fz_run >= FROZEN_RUN).tolist(),
            "residual_per_row": self._residual,
            "residual_per_row_max": self._residual_max,
            "residual_max_sample": self._residual_at,
            "fault": self._fault,
        }

    @property
    def sample(self) -> int:
        """The last sample the estimate refers to (-1 before the start-up)."""
        self._flush()
        return self._k

    @property
    def theta(self) -> NDArray[np.float64]:
        """Delta omega0 (s^-1), c[, k2, k3] at the last filtered sample."""
        self._flush()
        return self._theta.copy()

    @property
    def mat_ref(self) -> NDArray[np.float64]:
        """C* = C(t0), mat_je."""
        self._flush()
        return self._mat.copy()

    @property
    def walk(self) -> NDArray[np.float64]:
        """W at the last filtered sample, s^-1."""
        self._flush()
        return self._w.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Covariance of (Delta omega0, c, attitude, u), as ``SmoothResult.cov``."""
        self._flush()
        cov = self._filter.solution()[1][6:, 6:]
        return cov * np.outer(self._sc, self._sc)

    def _turn(self) -> NDArray[np.float64]:
        """Psi's turn at the last filtered sample, ``G theta - H + e`` (t0 body axes), rad."""
        return self._g_att @ self._theta[:3 + self.model.n_params] - self._h_att + self._e_ref

    @property
    def mat_je(self) -> NDArray[np.float64]:
        """The attitude at the last filtered sample, ``C = F C* Psi`` (3, 3)."""
        self._flush()
        _, psi, fm, _, _ = self._last
        return fm @ self._mat @ Rotation.from_rotvec(-self._turn()).as_matrix() @ psi

    @property
    def rate(self) -> NDArray[np.float64]:
        """Omega (s^-1) at the last filtered sample: ``omega* - Delta omega0 - r_j c_j - W``."""
        self._flush()
        _, _, _, w_star, r = self._last
        dw0, c, _ = self.problem.split(self._theta)
        return w_star - dw0 - c @ r - self._w

    def sigma(self) -> dict:
        """1 sigma of the current answer, as the methods' ``sigma`` (``method_sigma``)."""
        nc = 3 + self.model.n_params
        self._flush()
        cov_x = self._filter.solution()[1]
        cov = cov_x[6:, 6:] * np.outer(self._sc, self._sc)
        p = self.problem.n_unknowns
        cov_th = np.zeros((p, p))
        cov_th[:nc, :nc] = cov[:nc, :nc]
        t_end = self.cfg.t0_s + self._k * self.h
        # the answer's error rotation (t0 body axes): delta - e - G theta, as the batch's
        nf = len(self._free)
        lin = np.zeros((3, len(cov_x)))
        lin[:, 3:6] = -self._e_scale * np.eye(3)
        lin[:, 6:6 + nf] = -self._g_att[:, self._free] * self._sc[:nf]
        lin[:, 6 + nf:9 + nf] = np.diag(self._sc[nf:nf + 3])
        cov_end = lin @ cov_x @ lin.T
        sig = method_sigma(self.cfg, self.model, self._theta, cov_th, self._mat,
                           0.5 * (cov_end + cov_end.T), self.cfg.t0_s, t_end,
                           self._hidden_u, 0.5 * (self.cfg.t0_s + t_end))
        if len(self._u):
            sig["anomaly"] = self._u.tolist()
            sig["anomaly_sigma"] = np.sqrt(np.diag(cov)[nc + 3:]).tolist()
        return sig

    def solution(self) -> NavSolution:
        """The current answer (:class:`~gradnav.solution.NavSolution`).

        The same object again while nothing new was filtered (asked at the publishing
        rate, it is computed once a block). In FAULT it names the newest sample taken, so
        that a publisher goes on saying so at its rate.
        """
        self._flush()
        if self._status == NavStatus.FAULT:  # a heartbeat: at the newest sample it has
            return NavSolution(max(self.n_samples - 1, 0), self._status, 0.0, 0.0, 0.0)
        if self._filter is None:
            return NavSolution(max(self._k, self._released - 1), self._status, 0.0, 0.0, 0.0)
        degraded = self._k <= self._last_missing + self._degraded_n
        key = (self._k, self._status, degraded)
        if self._answer is not None and self._answer[0] == key:
            return self._answer[1]
        sig = self.sigma()
        az = sig["azimuth_arcmin"]
        if self._status == NavStatus.ALIGNING and az < self.align_arcmin:
            self._status = NavStatus.NAVIGATING
        status = NavStatus.DEGRADED if degraded else self._status
        sol = NavSolution.from_mat_je(self._k, status, self.mat_je,
                                      sigma_vertical_arcsec=sig["vertical_arcsec"],
                                      sigma_azimuth_arcmin=az, rate=self.rate)
        self._answer = ((self._k, self._status, degraded), sol)
        return sol
