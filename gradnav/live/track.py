"""The online estimate over one part of the timeline: linearized blocks through the SRIF.

A :class:`Track` is what the online navigator runs between two starts (the record's, or
a re-initialisation after a split or a fault): the smoothed fit's model, unchanged (at
every measured sample the six whitened tensor components,
:func:`gradnav.estimation.smoother.tensor_rows`, and the rate walk ``W(t_(k+1)) = W(t_k)
+ d_k``, ``d_k ~ N(0, Q)``), over the state ``x = (W_k, Delta omega0, c, delta, u)``:
the walk at the current sample, the constants, the rotation vector of the correction of
C* = C(t_ref) (body axes at t_ref, the part's first sample) and the anomaly coordinates,
in a :class:`~gradnav.live.srif.WalkSRIF`.

It starts from a :class:`StartPoint` (:func:`start_point`: the batch ``whole_record``
and ``smoothed`` methods on the part's first seconds, which give the branch, the reading
noise and a linearization point) and, after a split, from what the part before told of
the constants (:class:`Carry`: c and u with their information, as the filter's prior).

Nonlinearity: every block of samples is linearized at the estimate so far, and after
each block the reference moves to the new estimate (``x_ref <- x_ref + R^-1 z``,
``z <- 0``; the attitude increment is absorbed into C*, first order in the chart).
Samples already absorbed keep the Jacobians of the point they were linearized at: the
neglected second-order terms are those of the start-up error (a few arcmin of azimuth
at 10 s) squared, ~1e-6 rad (0.2"), well below the end-of-record azimuth sigma.

Psi(t_k, t_ref) is integrated with the same kinematics, a block at a time
(:func:`~gradnav.model.kinematics.integrate_attitude_steps`), from the rates corrected
with the estimate current at the block's start, the walk included: a bridged gap's
error of omega* (up to :data:`gradnav.estimation.timeline.BRIDGE_MAX_ERROR`) is a step
of the walk, which the tensor sees within a block and the attitude from the next one.
Across a bridged gap the walk's steps take the bridge's estimated error of omega* as
extra variance (:func:`~gradnav.estimation.noise.bridge_step_var`), and the attitude
state the bridge's error of the attitude increment
(:func:`~gradnav.estimation.timeline.gap_attitude_sd`, as process noise of delta:
:meth:`~gradnav.live.srif.WalkSRIF.add_noise`). A sample whose tensor rows add more
than :data:`RESIDUAL_LIMIT` times their noise to the fit's cost stops the track
(:meth:`Track.filter_block` says why): what it told is then not used.

A reading that steps (a bias the frames cannot show) is a constant error of the measured
tensor in the body axes, below that limit sample by sample: the whitened residuals summed
over windows (:data:`OFFSET_WINDOWS_S`, :data:`OFFSET_LIMIT`) find it, and it becomes six
constants of the filter from then on (:meth:`WalkSRIF.add_constants`); found again and
again (:data:`OFFSET_REPEAT`), the track stops.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.estimation.matching import Epochs, Prior, Problem
from gradnav.estimation.methods import MethodContext, WholeRecord, method_sigma
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.noise import estimate_reading_noise, noise_model
from gradnav.estimation.smoother import ATT_SCALE, W_SCALE, Smoothed, tensor_rows, unknown_scales
from gradnav.estimation.timeline import gap_attitude_sd
from gradnav.exceptions import EstimationRefused
from gradnav.live.srif import WalkSRIF
from gradnav.model.errormodels import corrected
from gradnav.model.kinematics import integrate_attitude_steps
from gradnav.model.orientation import BranchDecision, earth_increment
from gradnav.model.quadrature import Bridge, half_width
from gradnav.model.tensor import differences, vee

__all__ = ["RESIDUAL_LIMIT", "Carry", "StartPoint", "Track", "start_point"]

RESIDUAL_LIMIT = 1000.0
"""Largest cost a sample may add per whitened tensor row (:meth:`WalkSRIF.update`; ~1
where the model holds: chi-square with 6 degrees of freedom over 6); above it the track
stops. Measured, the largest of a sample over 60 s: at most 5.3 on each scenario of
``models/`` that navigates (seed 0); on §7 seed 5, 4.5 with 12 % of the samples missing
and 7.4 with an anomaly of 3e-10 s^-2 not told. A one-sample spike of 1e-8 m/s^2 on one
reading: 605, 1e-7: 6e4; the timeline removes those before omega* (its corruption test),
so what reaches this test is a corruption it cannot see (a step that persists)."""


OFFSET_WINDOWS_S = (0.1, 1.0)
"""Lengths of the windows over which the whitened tensor residuals are summed to look for
a constant error of the measured tensor (:meth:`Track.filter_block`), s: the short one
finds a large error before the filter has taken much of it in, the long one a small one."""
OFFSET_LIMIT = 48.36
"""The windows' test: ``sum' S^-1 sum`` of the summed whitened residuals (6 components)
above this is a constant error of the tensor in the body axes: chi-square with 6
degrees of freedom where the model holds, so 48.36 is its 1e-8 upper quantile
(tests/test_recovery.py checks it against scipy); 11 windows a second: one false alarm in
~1e7 s of data. Measured over 1 s windows, the largest of a 60 s run on each scenario of
``models/`` that navigates (seeds 0-2): 11.8 to 24.0, and no find at either length over
40 s of each (seeds 0-2); a bias step of 1e-10 m/s^2 (the noise's size) on one reading: 58
in the first second after it, 32-95 in those that follow; of 1e-9, 630-660 in 0.1 s."""
OFFSET_REPEAT = 3
"""Finds of the windowed test within the longest window's length that stop the track: an
error found again and again as soon as its estimate is tested is not a constant of the
body axes (or too large for the linearized filter); what it moved cannot be vouched for.
A step of 1e-9 m/s^2 on one reading: found at most twice (both lengths) where the offset
takes it in, at every block from 2 s on where it does not."""
OFFSET_SETTLE_S = 2.0
"""After a bridged gap the windows start again as long after its end as the gap lasted, at
most this, s: the walk's and the attitude's added uncertainty, which grow with the gap,
make the residuals larger than their noise while the filter settles (a 1.5 s outage,
bridged: a false find 0.8 s after it, without this). A reading the timeline removed (one
sample bridged) leaves the test at once: a step of 3e-9 m/s^2 is also such a spike at its
first sample, and 2 s untested then cost 16-20 answers over 5 sigma."""
OFFSET_PRIOR = 10.0
"""The prior sigma of a constant tensor error once found: this many times the RMS of the
mean raw residual of the window that found it (the filter had absorbed part of it)."""


@dataclass
class _Window:
    """One length of the windowed residual test.

    ``n`` rows a window, the sum ``total`` of the ``count`` rows so far of the current one.
    """

    n: int
    total: NDArray = field(default_factory=lambda: np.zeros(6))
    count: int = 0

    def restart(self) -> None:
        """An empty window from the next row on."""
        self.total, self.count = np.zeros(6), 0


@dataclass
class StartPoint:
    """The start-up fit: where a part's filter is first linearized.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        Delta omega0 (s^-1, at the part's first sample), c[, k2, k3].
    mat : ndarray, shape (3, 3)
        C* = C(t_ref), the attitude at the part's first sample.
    branch : BranchDecision
    basis : ndarray, shape (u, 3, 3)
        The anomaly coordinates' basis; ``u_sd`` (u,) their prior sigma, s^-2.
    reading_noise : float
        m/s^2.
    """

    theta: NDArray[np.float64]
    mat: NDArray[np.float64]
    branch: BranchDecision
    basis: NDArray[np.float64]
    u_sd: NDArray[np.float64]
    reading_noise: float
    noise_samples: int = 0


def start_point(cfg: NavConfig, problem: Problem, f: NDArray, y: NDArray, present: NDArray,
                bridges: list[Bridge], start: int, prior: Prior | None = None) -> StartPoint:
    """The batch ``whole_record`` and ``smoothed`` fits of a part's first samples.

    ``bridges`` rows relative to ``start`` (the sample index of row 0); ``prior``: what
    the part before told of theta. The smoothed fit where it estimates, else the whole
    record's.

    Raises
    ------
    EstimationRefused
        When the whole-record fit refuses (its reason).
    """
    priors = {} if prior is None else {"whole_record": prior, "smoothed": prior}
    ctx = MethodContext(cfg, problem, f, y, present=present, bridges=bridges, start=start,
                        fed=False, priors=priors)
    ctx.results["whole_record"] = start = WholeRecord(cfg, problem).estimate(ctx)
    sm = Smoothed(cfg, problem)
    try:
        start = sm.estimate(ctx)
    except EstimationRefused:
        pass  # the whole-record fit is a linearization point too
    basis, u_sd = sm.anomaly_unknowns()
    ep = ctx.epochs(np.flatnonzero(present))
    noise = float(estimate_reading_noise(problem, ep, start.match.theta))
    return StartPoint(start.match.theta.copy(), start.mat_je_ref.copy(), start.branch, basis,
                      u_sd, noise, int(np.count_nonzero(present)))


@dataclass
class Carry:
    """What stays constant across a split: c and u, as a track estimated them.

    Attributes
    ----------
    theta : ndarray, shape (p,)
        The track's theta (Delta omega0 is not carried: the next part's rate is its own).
    u : ndarray, shape (u,)
        Anomaly coordinates, s^-2.
    info : ndarray, shape (nc + 3 + u, nc + 3 + u)
        The information of (Delta omega0, c, attitude, u), physical units; zero where
        nothing is carried (Delta omega0, the attitude).
    """

    theta: NDArray[np.float64]
    u: NDArray[np.float64]
    info: NDArray[np.float64]
    reading_noise: float | None = None
    noise_samples: int = 0

    def pooled_noise(self, noise: float, samples: int) -> tuple[float, int]:
        """The reading noise pooled with a new part's estimate from ``samples`` samples.

        The sensors' noise is one of the constants: its variance estimates, weighted
        by the samples they are from (a 3 s re-initialisation alone estimates it from
        a third of a cold start's samples, and every sigma scales with it).
        """
        if self.reading_noise is None or self.noise_samples <= 0:
            return noise, samples
        n = self.noise_samples + samples
        var = (self.noise_samples * self.reading_noise**2 + samples * noise**2) / n
        return float(np.sqrt(var)), n

    def prior(self, problem: Problem) -> Prior:
        """The prior it gives the start-up fit's theta (c only)."""
        p, nc = problem.n_unknowns, 3 + problem.model.n_params
        info = np.zeros((p, p))
        info[:nc, :nc] = self.info[:nc, :nc]
        return Prior(self.theta.copy(), info)


class Track:
    """The filter over one part (module docstring).

    Parameters
    ----------
    config : NavConfig
    problem : Problem
    point : StartPoint
        The start-up fit of the part's first samples.
    start : int
        The part's first sample index (C* is the attitude there).
    carry : Carry, optional
        What the part before told of the constants: the filter's prior on c and u.
    """

    def __init__(self, config: NavConfig, problem: Problem, point: StartPoint, start: int,
                 carry: Carry | None = None) -> None:
        cfg = self.cfg = config
        self.problem, self.model = problem, problem.model
        self.h = cfg.sample_step_s
        self.step = 2 * half_width(cfg.kinematics_order)
        self.start = start
        self.t_ref = cfg.t0_s + start * self.h
        self._t_j, self._u_j = cfg.t_j, cfg.earth_rate
        self.branch = point.branch
        self.reading_noise = point.reading_noise
        self.noise_samples = point.noise_samples
        self._theta = point.theta.copy()
        self._mat = point.mat.copy()
        self._basis, self._u = point.basis, np.zeros(len(point.basis))
        self.hidden_u = len(point.basis) < 5
        self.nc = nc = 3 + self.model.n_params
        self._free = np.arange(nc)
        self._sc, budget = unknown_scales(problem, self._free, point.u_sd)
        prior, mean = np.diag(budget), np.zeros(len(self._sc))
        if carry is not None and len(carry.info) == len(self._sc):
            told = np.diag(carry.info) > 0
            both = np.outer(told, told)
            prior = np.where(both, carry.info * np.outer(self._sc, self._sc),
                             prior * np.outer(~told, ~told))
            phys = np.concatenate([carry.theta[:nc], np.zeros(3), carry.u])
            mean = np.where(told, phys / self._sc, 0.0)
        self._lw, self._qstep = noise_model(problem, self._theta, self.reading_noise,
                                            self.h, cfg.quadrature_order)
        self._s_step = np.linalg.cholesky(np.linalg.inv(self._qstep / W_SCALE**2)).T
        now = np.concatenate([self._theta[self._free], np.zeros(3), self._u]) / self._sc
        self.filter = WalkSRIF(len(self._sc), prior, now, mean)
        self._w = np.zeros(3)
        self._psi_q = np.array([1.0, 0.0, 0.0, 0.0])
        self._extra: dict[int, NDArray] = {}  # walk step index -> extra variance (3,)
        self._att: dict[int, NDArray] = {}  # sample after a gap -> attitude sd (3,) rad
        self.k = -1  # the last filtered sample
        self._last: tuple | None = None
        self.tail: tuple | None = None  # the last whole kinematics step: (f, y, p, q)
        self.residual: float | None = None
        self.residual_max: float | None = None
        self.residual_at: int | None = None
        self._saved: tuple | None = None
        # a constant error of the measured tensor in the body axes (a sensor bias step
        # the frames cannot show): found by the windowed residual test, then 6 constants
        # of the filter after u, from the block after it was found
        self._windows = [_Window(max(1, int(round(w / self.h)))) for w in OFFSET_WINDOWS_S]
        self._rows = 0  # tensor rows tested so far
        self._settle_to = 0  # the first sample the windows may test (OFFSET_SETTLE_S)
        # (rows before it, C*, theta) at each block's start over the last two long windows:
        # what the samples since moved the estimate by bounds what an error found later
        # had put in it
        self._history: list[tuple[int, NDArray, NDArray]] = []
        self._o = np.zeros(0)  # its current value (raw TRIU components), s^-2
        self._o_sc = 1.0  # its unit in the filter, s^-2
        self.offsets_found: list[tuple[int, float]] = []  # (sample, RMS s^-2) per find
        self._o_sd = 0.0  # the prior sigma it was last given, s^-2
        # why the attitude cannot be vouched for since the last find (None: it can): until
        # a short window after it passes the test with the error a state
        self.offset_unsettled: str | None = None
        # stopped by OFFSET_REPEAT: a sensor changed, what it told of the constants is wrong
        self.constants_spoilt = False

    # -- input -------------------------------------------------------------------------
    def add_bridge(self, info: Bridge) -> None:
        """A bridged gap ahead: its cost to the walk's steps and to the attitude."""
        # the walk's steps from the sample before the gap to the one after it
        # (gradnav.estimation.noise.bridge_step_var)
        lo, hi = max(info.first - 1, 0), info.first + info.count
        var = np.asarray(info.added_error[:3]) ** 2 / (hi - lo)
        for j in range(lo, hi):
            self._extra[j] = self._extra.get(j, 0.0) + var
        self._att[hi] = gap_attitude_sd(info, self.h)
        settle = min(info.count, int(round(OFFSET_SETTLE_S / self.h)))
        self._settle_to = max(self._settle_to, hi + settle)

    def filter_block(self, f: NDArray, y: NDArray, p: NDArray, first: int,
                     new_from: int = 1, shift: bool = True) -> str | None:
        """Samples ``first ..``: rows from ``new_from`` on are new; Psi from row 0's.

        Row 0 is a kinematics step end whose Psi is the track's; the rows before
        ``new_from`` are there for the kinematics only (filtered already). Returns None,
        or why the track cannot go on (a sample failed the residual test: the block is
        then undone).
        """
        cfg, m = self.cfg, self.model.n_params
        n = len(f)
        k = first + np.arange(n)
        t = cfg.t0_s + k * self.h
        ep = Epochs(t, differences(f) / cfg.arms_m, y[:, :3], self.model.q_from_readings(f),
                    y[:, 3:].reshape(n, m, 3))
        dw0, c, _ = self.problem.split(self._theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        q = integrate_attitude_steps(vee(n_c), w_c[0] - self._w, self.h, cfg.kinematics_order,
                                     cfg.kinematics_variant, q0=self._psi_q)
        # the last whole step, for the record's tail (OnlineNavigator.finish)
        last = (n - 1) // self.step * self.step
        lo = last - self.step
        if lo >= 0:
            self.tail = (f[lo:last + 1].copy(), y[lo:last + 1].copy(), p[lo:last + 1].copy(),
                         q[lo], int(k[lo]))
        new = slice(new_from, n)
        psi = Rotation.from_quat(q[new], scalar_first=True).as_matrix()
        ep = ep.select(new)
        fm = earth_increment(ep.t, self.t_ref, self._u_j)
        ft = np.swapaxes(fm, -1, -2)
        ub = ft[:, None] @ self._basis @ fm[:, None]
        epw = Epochs(ep.t, ep.n_star, ep.omega_star - self._w, ep.q, ep.r)
        _, rw, jw, jt = tensor_rows(self.problem, epw, self._theta, self._free, self._sc,
                                    self._mat, psi, ft @ self._t_j @ fm, self._lw, ub, self._u)
        present = p[new]
        if len(self._o):  # r - o: rw = -r lw, so rw + o lw; d(rw)/d(o) = -lw'
            rw = rw + self._o @ self._lw
            jo = np.broadcast_to(-self._o_sc * self._lw.T, (len(rw), 6, 6))
            rows = np.concatenate([jw, jt, jo, rw[:, :, None]], axis=2)
        else:
            rows = np.concatenate([jw, jt, rw[:, :, None]], axis=2)
        saved = self.filter.state()
        upd = self.filter.update
        cost = np.zeros(len(present))
        att_cols = len(self._free) + np.arange(3)
        for i, kk in enumerate(k[new].tolist()):
            s_step = self._s_step
            if self._extra:
                extra = self._extra.pop(kk - 1, None)
                if extra is not None:
                    s_step = np.linalg.cholesky(np.linalg.inv(
                        (self._qstep + extra[:, None] * np.eye(3)) / W_SCALE**2)).T
            if self._att:
                sd = self._att.pop(kk, None)
                if sd is not None and self.filter.n > 1:
                    cov = psi[i] @ np.diag(sd**2) @ psi[i].T / ATT_SCALE**2
                    self.filter.add_noise(att_cols, cov + 1e-30 * np.eye(3))
            cost[i] = upd(rows[i] if present[i] else None, s_step)
        if present.any():
            cost /= rows.shape[1]  # per whitened row: ~1 where the model holds
            worst = int(np.argmax(cost))
            if cost[worst] > RESIDUAL_LIMIT:
                self.filter.restore(saved)
                return (f"sample {int(k[new][worst])}: its tensor residual is "
                        f"{cost[worst]:.3g} times its noise: a reading corrupted past the "
                        "frames' and the timeline's checks, or a world the error model does "
                        "not describe")
            self.residual = float(cost[present].mean())
            if self.residual_max is None or cost[worst] > self.residual_max:
                self.residual_max, self.residual_at = float(cost[worst]), int(k[new][worst])
        why = self._test_offset(rw[present], k[new][present], int(k[-1]))
        if why is not None:
            self.filter.restore(saved)
            return why
        self._psi_q = q[-1]
        self.k = int(k[-1])
        self._last = (ep.t[-1], psi[-1], fm[-1], ep.omega_star[-1], ep.r[-1])
        if shift:
            self.shift()
        return None

    def _test_offset(self, rw: NDArray, ks: NDArray, k: int) -> str | None:
        """The windowed residual test (:data:`OFFSET_LIMIT`) over the samples just filtered.

        Where the model holds, each whitened residual is N(0, I) about the estimate the
        block was linearized at, so the sum over a window of n is N(0, S), S = n I plus
        n^2 Jo P_o Jo' once the offset is a state (its uncertainty). A constant error of
        the tensor (a reading biased by a step) adds n times it to the sum: found, it
        becomes (or, found again, resets) 6 constants of the filter, which the samples
        that follow estimate with the rest; the attitude sigma then carries it. ``ks``:
        the rows' samples; ``k``: the block's last. Returns why the track cannot go on
        (:data:`OFFSET_REPEAT`), or None.
        """
        if len(ks) and ks[0] < self._settle_to:  # a bridge settling: start again after it
            rw = rw[ks >= self._settle_to]
            for v in self._windows:
                v.restart()
        rows0, n_rows = self._rows, len(rw)
        self._rows += n_rows
        if n_rows == 0:
            return None
        old = [i for i, h in enumerate(self._history) if h[0] <= rows0 - 2 * self._windows[-1].n]
        del self._history[:old[-1] if old else 0]
        self._history.append((rows0, self._mat.copy(), self._theta.copy()))
        cov_o, known = None, True  # the offset's covariance, once for both lengths
        if len(self._o):
            try:
                cov_o = self.filter.covariance()[-6:, -6:]
            except np.linalg.LinAlgError:
                known = False  # S not known yet: the windows go on, untested
        for w, win in enumerate(self._windows):
            first = win.n - win.count  # rows of this block that end the current window
            if n_rows < first:
                win.total += rw.sum(axis=0)
                win.count += n_rows
                continue
            ends = np.arange(first, n_rows + 1, win.n)
            part = np.add.reduceat(rw[:ends[-1]], np.concatenate([[0], ends[:-1]]), axis=0)
            part[0] += win.total
            rest = n_rows - ends[-1]
            win.total = rw[ends[-1]:].sum(axis=0) if rest else np.zeros(6)
            win.count = rest
            if not known:
                continue
            stat = self._window_stats(win.n, part, cov_o)
            over = np.flatnonzero(stat > OFFSET_LIMIT)
            if not len(over):
                if w == 0:
                    self.offset_unsettled = None
                continue
            i = int(over[0])
            recent = [kk for kk, _ in self.offsets_found if k - kk < self._windows[-1].n]
            if len(recent) + 1 >= OFFSET_REPEAT:
                self.constants_spoilt = True
                return (f"sample {k}: a constant error of the tensor found "
                        f"{len(recent) + 1} times in {OFFSET_WINDOWS_S[-1]:g} s (its "
                        f"windows' test {stat[i]:.3g} > {OFFSET_LIMIT:g}): a reading "
                        "corrupted past the frames' and the timeline's checks, changing "
                        "or too large to be estimated")
            # from the start of the window before the one that found it
            since = rows0 + int(ends[i]) - 2 * win.n
            _, mat0, theta0 = next((h for h in reversed(self._history) if h[0] <= since),
                                   self._history[0])
            self._take_offset(part[i] / win.n, (mat0, theta0), k, w == 0)
            for v in self._windows:
                v.restart()
            return None
        return None

    def _window_stats(self, n: int, sums: NDArray, cov_o: NDArray | None) -> NDArray:
        """``sum' S^-1 sum`` of full windows of ``n`` rows, their sums ``sums`` (m, 6).

        ``cov_o``: the offset's covariance (6, 6) once it is a state, else None.
        """
        s = n * np.eye(6)
        if cov_o is not None:
            jo = -self._o_sc * self._lw.T
            s = s + n**2 * jo @ cov_o @ jo.T
        return np.einsum("ij,ji->i", sums, np.linalg.solve(s, sums.T))

    def _take_offset(self, mean_rw: NDArray, since: tuple[NDArray, NDArray], k: int,
                     hold: bool) -> None:
        """Take in the constant error a window found.

        Its mean whitened residual ``mean_rw`` (6,) sizes it: it becomes a state, or its
        state is reset; what it moved ``since`` (C*, theta) gets process noise.

        ``hold``: the short window found it, an error that shows within 0.1 s (~10 times
        the noise or more), whose pull on the samples before it the cover may not bound;
        the attitude is not vouched for until a short window passes with it a state (at
        1e-9 and 1e-8 m/s^2: 8 answers over 5 sigma in 3 runs of 3 without this). A long
        window's find (under the noise per sample) moved the estimate slowly: no hold.
        """
        mean_r = -np.linalg.solve(self._lw.T, mean_rw)  # rw = -r lw
        found = float(np.sqrt(np.mean(mean_r**2)))
        self.offsets_found.append((k, found))
        # found again: it was larger than its last prior said (the filter had taken
        # part of it into the rest), so the prior does not shrink
        sd = self._o_sd = max(OFFSET_PRIOR * found, self._o_sd)
        if len(self._o):
            cols = np.arange(self.filter.p - 6, self.filter.p)
            self.filter.add_noise(cols, (sd / self._o_sc) ** 2 * np.eye(6))
        else:
            self._o, self._o_sc = np.zeros(6), sd
            self.filter.add_constants(np.ones(6))
        self._cover_what_it_moved(since)
        if hold:
            self.offset_unsettled = (f"a constant error of the tensor ({found:.2g} s^-2 RMS) "
                                     f"found at sample {k}: the attitude it moved is "
                                     "being re-estimated")

    def _cover_what_it_moved(self, since: tuple[NDArray, NDArray]) -> None:
        """Process noise on the attitude and c: what the samples moved them by.

        ``since``: C*, theta at the start of the window before the one that found the
        error (which was in the samples since, unmodelled).
        """
        mat0, theta0 = since
        nf = len(self._free)
        try:  # the estimate now: the point plus what the filter holds beyond it
            xs = self.filter.estimate()[1][:nf + 3] * self._sc[:nf + 3]
        except np.linalg.LinAlgError:
            xs = np.zeros(nf + 3)
        mat = self._mat @ Rotation.from_rotvec(xs[nf:]).as_matrix()
        moved = np.linalg.norm(Rotation.from_matrix(mat0.T @ mat).as_rotvec())
        var = np.full(3, (moved / ATT_SCALE) ** 2 + 1e-30)
        self.filter.add_noise(nf + np.arange(3), np.diag(var))
        theta = self._theta[self._free] + xs[:nf]
        dc = np.abs(theta - theta0[self._free]) / self._sc[:nf]
        cols = np.flatnonzero(dc > 0)
        if len(cols):
            self.filter.add_noise(cols, np.diag(dc[cols] ** 2))

    def shift(self) -> None:
        """Move the linearization point to the estimate (module docstring)."""
        try:
            w, x = self.filter.shift()
        except np.linalg.LinAlgError:
            return  # too little information yet: keep the point
        nf, ns = len(self._free), len(self._sc)
        xs = x[:ns] * self._sc
        self._w = self._w + w * W_SCALE
        self._theta[self._free] += xs[:nf]
        self._mat = self._mat @ Rotation.from_rotvec(xs[nf:nf + 3]).as_matrix()
        self._u = self._u + xs[nf + 3:]
        if len(self._o):
            self._o = self._o + x[ns:] * self._o_sc

    def set_psi(self, q: NDArray) -> None:
        """Psi at the row 0 of the next block (the record's tail re-runs a step)."""
        self._psi_q = q

    # -- output ------------------------------------------------------------------------
    @property
    def theta(self) -> NDArray[np.float64]:
        """Delta omega0 (s^-1), c[, k2, k3] at the last filtered sample."""
        return self._theta.copy()

    @property
    def mat_ref(self) -> NDArray[np.float64]:
        """C* = C(t_ref), mat_je."""
        return self._mat.copy()

    @property
    def walk(self) -> NDArray[np.float64]:
        """W at the last filtered sample, s^-1."""
        return self._w.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Covariance of (Delta omega0, c, attitude, u), as ``SmoothResult.cov``."""
        ns = len(self._sc)  # the tensor's offset, if any, is after them
        cov = self.filter.covariance()[3:3 + ns, 3:3 + ns]
        return cov * np.outer(self._sc, self._sc)

    @property
    def mat_je(self) -> NDArray[np.float64]:
        """The attitude at the last filtered sample, ``C = F C* Psi`` (3, 3)."""
        _, psi, fm, _, _ = self._last
        return fm @ self._mat @ psi

    @property
    def rate(self) -> NDArray[np.float64]:
        """Omega (s^-1) at the last filtered sample: ``omega* - Delta omega0 - r_j c_j - W``."""
        _, _, _, w_star, r = self._last
        dw0, c, _ = self.problem.split(self._theta)
        return w_star - dw0 - c @ r - self._w

    def sigma(self) -> dict:
        """1 sigma of the current answer, as the methods' ``sigma`` (``method_sigma``)."""
        nc = self.nc
        cov = self.covariance
        p = self.problem.n_unknowns
        cov_th = np.zeros((p, p))
        cov_th[:nc, :nc] = cov[:nc, :nc]
        t_end = self.cfg.t0_s + self.k * self.h
        sig = method_sigma(self.cfg, self.model, self._theta, cov_th, self._mat,
                           cov[nc:nc + 3, nc:nc + 3], self.t_ref, t_end, self.hidden_u)
        if len(self._u):
            sig["anomaly"] = self._u.tolist()
            sig["anomaly_sigma"] = np.sqrt(np.diag(cov)[nc + 3:]).tolist()
        return sig

    def carry(self) -> Carry | None:
        """What this track tells the next part of the constants (None: nothing yet)."""
        try:
            cov = self.covariance
        except np.linalg.LinAlgError:
            return None
        nc = self.nc
        keep = np.ones(len(cov), dtype=bool)
        keep[:3] = False  # Delta omega0
        keep[nc:nc + 3] = False  # the attitude
        idx = np.flatnonzero(keep & (np.diag(cov) > 0))
        info = np.zeros_like(cov)
        if len(idx):
            sub = cov[np.ix_(idx, idx)]
            d = np.sqrt(np.diag(sub))
            info[np.ix_(idx, idx)] = np.linalg.pinv(sub / np.outer(d, d),
                                                    hermitian=True) / np.outer(d, d)
        return Carry(self._theta.copy(), self._u.copy(), 0.5 * (info + info.T),
                     self.reading_noise, self.noise_samples)
