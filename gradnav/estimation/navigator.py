"""The end-to-end estimator: readings -> omega* -> T_E* -> matching -> attitude.

One :class:`Navigator` serves offline records and online streams through the same code:
:meth:`Navigator.push` (one sample) and :meth:`Navigator.push_many` (a block) both feed
the online quadrature of omega* and the error model's r_j, and the paper's piecewise
solver as its epochs (every 0.12 s) become known; :meth:`Navigator.result` runs the rest.

The estimation methods are a registry (:mod:`gradnav.estimation.methods`: the paper's scheme,
``whole_record`` and ``smoothed`` built in, others from entry points); the error model
is another (:mod:`gradnav.model.errormodels`). This module only feeds them and collects their
results.

Gaps
----
A lost sample is a missing measurement, not the end of the record. The navigator keeps
one timeline of sample indices; :meth:`Navigator.push_gap` adds missing ones (a
receiver's :class:`~gradnav.samples.Gap`, or a sample flagged invalid or saturated,
:func:`feed_events`). omega* and the r_j are integrals over every interval, so across a
gap the readings are *bridged*: predicted at the missing indices by a least-squares
polynomial through the present samples around the gap
(:func:`gradnav.model.quadrature.bridge`: its order, the error it adds and how that is
estimated), and the quadrature integrates the filled sequence. Nothing else uses a
filled sample: the matching equations, the paper's epochs and the smoothed fit's
per-sample terms are absent there (:attr:`gradnav.estimation.methods.MethodContext.present`), and
the smoothed fit's rate walk takes the bridge's estimated error as extra variance of its
steps across the gap, so a poorly bridged (long) gap becomes a step it estimates. A gap
whose estimated added error exceeds the noise-driven random walk of omega* over the
record is listed as ``long`` in :attr:`NavResult.health` (and on the console): still
bridged, but the ``paper`` and ``whole_record`` estimates, which have no walk, then
carry that error. Samples missing at the end of the record are cut off.

A gap waits for ``bridge_nodes`` samples after it (2 s of samples for a 1 s gap) before it
is bridged, and every sample is held back :data:`FROZEN_RUN` samples, so online
results lag by that much.

A frozen newtonmeter (its three readings bit-identical to its previous sample's for
:data:`FROZEN_RUN` samples while another newtonmeter's change: white reading noise
of 1e-10 m/s^2 on a 1e-12 LSB repeats one reading with probability ~3e-3, all three
~3e-8) is excluded from the first repeated sample until it changes again; its samples
are missing measurements, and :attr:`NavResult.health` names it.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from gradnav.estimation.matching import Epochs, Problem
from gradnav.estimation.methods import (
    METHODS,
    Method,
    MethodContext,
    MethodResult,
    default_methods,
    make_epochs,
    primary,
    resolve,
)
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.noise import walk_step_factor
from gradnav.estimation.sigma import UnexcitedError, attitude_error_enu, attitude_nees
from gradnav.exceptions import ConfigError, EstimationRefused, InputError
from gradnav.model.errormodels import ErrorModel
from gradnav.model.quadrature import Bridge, OnlineIntegrator, bridge, bridge_nodes, half_width
from gradnav.model.tensor import check_readings, differences, vee
from gradnav.samples import Gap, Status

__all__ = ["FROZEN_RUN", "METHODS", "AllRefused", "MethodResult", "NavResult", "Navigator",
           "estimate", "feed_events"]


@dataclass
class NavResult:
    """The navigator's output for a record.

    Attributes
    ----------
    t : float
        Time of the last sample used, s.
    n_samples : int
    methods : dict of MethodResult
    health : dict
        What was lost and what the navigator did (:meth:`Navigator.result`):
        ``samples`` (indices spanned), ``used_samples``, ``lost_samples``,
        ``missing_by_kind`` (lost, invalid, saturated, frozen), ``gaps`` as
        ``[first_index, count]`` (the first :data:`MAX_GAPS_LISTED` and the longest;
        ``gap_count`` all), ``cut_at_end``, ``bridged`` (count, ``max_samples``,
        ``max_added_error_s^-1``, ``walk_s^-1`` the random walk of omega* over the
        record, ``long`` the gaps whose added error exceeds it as
        ``[first, count, error]``) and ``newtonmeters``: per newtonmeter ``status``
        (``valid``, ``invalid``, ``no data``, ``initialising``), ``degraded`` and
        ``reason``; with a receiver's counters merged in (:meth:`add_receiver`).
    primary : str
        Which method fills the top-level fields of :meth:`to_dict`.
    refused : dict of str
        Methods that refused to estimate, with the reason (ill-conditioned system,
        wrong minimum); the others are still reported.
    t0, h : float
        First sample time and sample step, s.
    model : ErrorModel
        The error model whose coefficients were estimated.
    """

    t: float
    n_samples: int
    methods: dict[str, MethodResult]
    health: dict
    primary: str
    t0: float = 0.0
    h: float = 0.01
    refused: dict[str, str] = field(default_factory=dict)
    model: ErrorModel | None = None

    def errors(self, truth: dict) -> dict[str, dict]:
        """Errors of each method against the world's truth (``truth.npz`` as a dict).

        Returns
        -------
        dict
            Per method: ``delta_omega0`` (3,) s^-1, the error model's
            :meth:`~gradnav.model.errormodels.ErrorModel.errors` (``rho_m`` (3,) m, or ``bias``
            (4, 3) m/s^2 as differences to newtonmeter 0, ...) and their largest absolute
            value ``coefficient_max_error``, ``vertical_arcsec``, ``azimuth_arcmin`` at
            the last sample, the error rotation ``attitude_error_enu`` (3,) rad and, where
            the method reports its covariance, its NEES (``nees``, ``nees_vertical``,
            ``nees_azimuth``: :func:`gradnav.estimation.sigma.attitude_nees`); for the
            paper method also the RMS of the single-epoch errors.
        """
        out = {}
        mat_true = np.asarray(truth["mat_je"])
        n_c = self.model.n_params
        for name, m in self.methods.items():
            e: dict = {"delta_omega0": m.delta_omega0 - np.asarray(truth["delta_omega0"])}
            c = m.match.theta[3:3 + n_c]
            e.update(self.model.errors(c, truth))
            e["coefficient_max_error"] = float(np.abs(self.model.coefficient_errors(c, truth))
                                               .max())
            c_end = mat_true[self.n_samples - 1]
            e["vertical_arcsec"] = float(vertical_error_arcsec(m.mat_je, c_end))
            e["azimuth_arcmin"] = float(azimuth_error_arcmin(m.mat_je, c_end))
            e["attitude_error_enu"] = attitude_error_enu(m.mat_je, c_end)
            if m.sigma is not None and "attitude_cov_enu" in m.sigma:
                e.update(attitude_nees(e["attitude_error_enu"], m.sigma["attitude_cov_enu"]))
            if len(m.epoch_t):
                idx = np.rint((m.epoch_t - self.t0) / self.h).astype(int)
                e["single_epoch_vertical_rms_arcsec"] = float(np.sqrt(np.mean(
                    vertical_error_arcsec(m.epoch_mat_je, mat_true[idx]) ** 2)))
                e["single_epoch_azimuth_rms_arcmin"] = float(np.sqrt(np.mean(
                    azimuth_error_arcmin(m.epoch_mat_je, mat_true[idx]) ** 2)))
            out[name] = e
        return out

    def history(self) -> dict[str, NDArray]:
        """Time histories of the estimate, for plots (``gradnav estimate --history``).

        Returns
        -------
        dict of ndarray
            Per method ``M`` (``paper``, ``whole_record``): ``M.t_ref`` () s and
            ``M.mat_je_ref`` (3, 3), the attitude C* at ``t_ref``; for the paper method
            also ``M.epoch_t`` (k,) s, ``M.epoch_mat_je`` (k, 3, 3) single-epoch C(t_i),
            ``M.epoch_cstar`` (k, 3, 3) the C*_i that are averaged,
            ``M.epoch_eigenvalues`` (k, 3) s^-2 of T_E*, ``M.steps_t`` (s,) s and
            ``M.steps_theta`` (s, n) the unknowns after each refinement; and
            ``labels`` (n,) the names of the unknowns.
        """
        out: dict[str, NDArray] = {}
        for name, m in self.methods.items():
            out[f"{name}.t_ref"] = np.float64(m.t_ref)
            out[f"{name}.mat_je_ref"] = m.mat_je_ref
            out[f"{name}.theta"] = m.match.theta
            if len(m.epoch_t):
                out[f"{name}.epoch_t"] = m.epoch_t
                out[f"{name}.epoch_mat_je"] = m.epoch_mat_je
                out[f"{name}.epoch_cstar"] = m.epoch_cstar
                out[f"{name}.epoch_eigenvalues"] = m.epoch_eigenvalues
            if m.match.steps:
                out[f"{name}.steps_t"] = np.array([t for t, _ in m.match.steps])
                out[f"{name}.steps_theta"] = np.array([th for _, th in m.match.steps])
            out["labels"] = np.array(m.match.labels)
        return out

    def add_receiver(self, stats: dict) -> None:
        """Merge a receiver's counters (:meth:`ReceiverStats.to_dict`) into :attr:`health`.

        The navigator's ``samples``, ``gaps`` and per-newtonmeter status keep their
        names (the receiver's become ``received_samples`` and ``receiver_gaps``); a
        newtonmeter whose frames were missing in more lost samples than another's is
        named as silent.
        """
        rx = dict(stats)
        h = self.health
        h["received_samples"] = rx.pop("samples", None)
        h["receiver_gaps"] = rx.pop("gaps", None)
        nms = rx.pop("newtonmeters", None)
        for k, v in rx.items():
            h.setdefault(k, v)
        if nms:
            lost = [int(nm.get("missing_samples", 0)) for nm in nms]
            for i, nm in enumerate(nms):
                mine = h["newtonmeters"][i]
                merged = {**nm, **mine}
                if lost[i] > min(lost):
                    merged["degraded"] = True
                    why = (f"silent: its frames were missing in {lost[i]} lost samples "
                           f"(another's in {min(lost)}); those samples are missing "
                           "measurements, bridged")
                    merged["reason"] = "; ".join(r for r in (mine["reason"], why) if r)
                    if not nm.get("used"):
                        merged["status"] = "no data"
                h["newtonmeters"][i] = merged

    def to_dict(self, truth: dict | None = None) -> dict:
        """The JSON contract of ``gradnav estimate --json`` (plain lists and floats)."""
        p = self.methods[self.primary]
        az, pitch, roll = euler_from_mat_je(p.mat_je)
        d: dict = {
            "t_s": self.t,
            "n_samples": self.n_samples,
            "delta_omega0": p.delta_omega0.tolist(),
            **{k: v.tolist() for k, v in p.coefficients.items()},
            "mat_je": p.mat_je.tolist(),
            "roll_deg": float(roll),
            "pitch_deg": float(pitch),
            "azimuth_deg": float(az),
            "branch_rule": p.branch.rule,
            "branch_detail": p.branch.detail,
            "condition_number": p.match.condition_number,
            "method": self.primary,
            "error_model": self.model.name,
            "refused": dict(self.refused),
            "health": self.health,
            "methods": {},
        }
        for name, m in self.methods.items():
            az, pitch, roll = euler_from_mat_je(m.mat_je)
            d["methods"][name] = {
                "delta_omega0": m.delta_omega0.tolist(),
                **{k: v.tolist() for k, v in m.coefficients.items()},
                "extra_unknowns": m.match.theta[-2:].tolist() if "k2" in m.match.labels
                else None,
                "mat_je": m.mat_je.tolist(),
                "roll_deg": float(roll), "pitch_deg": float(pitch), "azimuth_deg": float(az),
                "branch_rule": m.branch.rule,
                "condition_number": m.match.condition_number,
                "n_equations": m.match.n_equations,
                "sigma": None if m.sigma is None else {
                    k: (np.asarray(v).tolist() if np.ndim(v) else float(v))
                    for k, v in m.sigma.items()},
            }
        if truth is not None:
            d["errors"] = {
                name: {k: (np.asarray(v).tolist() if np.ndim(v) else float(v))
                       for k, v in e.items()}
                for name, e in self.errors(truth).items()
            }
        return d


class AllRefused(EstimationRefused):
    """Every method refused: the message leads with the cause that says what to do.

    The refusals are ranked (:meth:`lead`): one that names the calibration the data need
    (an :class:`~gradnav.estimation.sigma.UnexcitedError` with ``budget_scale_needed``:
    hull_waves' whole-record fit) before one that only names the unexcited combinations
    (the paper's segments, solved without the budget), before any other; among equals,
    the highest-ranked method's (:attr:`gradnav.estimation.methods.Method.rank`). A
    method that refused because what it starts from did is never the lead: its reason
    repeats the other's.

    Attributes
    ----------
    reasons : dict of str
        Every method's one-line reason, in the navigator's order (the JSON's
        ``refused``).
    causes : dict of EstimationRefused
        The methods' own refusals (not those inherited from a required method).
    lead : str
        The method whose reason the message leads with.
    """

    def __init__(self, reasons: dict[str, str], causes: dict[str, EstimationRefused],
                 first: EstimationRefused | None = None) -> None:
        self.reasons, self.causes = dict(reasons), dict(causes)
        self.lead = self.rank(causes)[0] if causes else next(iter(reasons), "")
        head = reasons.get(self.lead) or (str(first) if first is not None else "no method")
        others = [n for n in reasons if n != self.lead]
        tail = (f" (every method refused; also {', '.join(others)}: see the JSON's "
                "refused)") if others else ""
        super().__init__(f"[{self.lead}] {head}{tail}" if self.lead else head + tail)

    @staticmethod
    def rank(causes: dict[str, EstimationRefused]) -> list[str]:
        """The methods by how useful their refusal is to the user, most useful first."""
        def key(name: str) -> tuple:
            exc = causes[name]
            named = isinstance(exc, UnexcitedError)
            actionable = named and exc.budget_scale_needed is not None
            try:
                rank = METHODS.get(name).rank
            except InputError:
                rank = 0
            return (not actionable, not named, -rank)
        return sorted(causes, key=key)


FROZEN_RUN = 10
"""Samples of bit-identical readings after which a newtonmeter counts as frozen."""

MAX_GAPS_LISTED = 50
"""Gaps listed one by one in :attr:`NavResult.health` (the first ones, and the longest)."""

NEWTONMETERS = 4


class Navigator:
    """Gravi-inertial navigator by tensor matching, online or offline.

    Parameters
    ----------
    config : NavConfig
        What the navigator is told (``nav.toml``).
    methods : sequence of str, optional
        Registered estimation methods (:data:`gradnav.estimation.methods.METHODS`) that
        :meth:`result` computes; default the built-ins (``paper``, ``whole_record``,
        ``smoothed``). What they require is computed too, first.
    fixed_theta : array_like, optional
        Skip the matching and use these unknowns (Delta omega0, c[, k2, k3]); zeros
        give the *uncompensated* navigator of the paper's sensitivity cases.

    Raises
    ------
    UnknownNameError
        For a method or error model nobody registered (the message lists the names).
    """

    def __init__(self, config: NavConfig, methods: Sequence[str] | None = None,
                 fixed_theta: ArrayLike | None = None) -> None:
        self.cfg = config
        self.methods = tuple(default_methods() if methods is None else methods)
        self.h = config.sample_step_s
        self.model = config.build_error_model()
        ratio = config.epoch_step_s / self.h
        self.epoch_every = int(round(ratio))
        if abs(ratio - self.epoch_every) > 1e-6 or self.epoch_every < 1:
            raise ConfigError(f"{config.source}: [estimate] epoch_step_s: {config.epoch_step_s} "
                              f"must be a whole number of sample steps ({self.h})")
        m = self.model.n_params
        self._integ = OnlineIntegrator(np.concatenate([config.omega0, np.zeros(3 * m)]), self.h,
                                       config.quadrature_order)
        self.problem = Problem(self.model, config.t_j_invariants, config.extra_unknowns)
        # every method asked for and what it requires, in dependency order
        self._runners: dict[str, Method] = {
            cls.name: cls(config, self.problem) for cls in resolve(self.methods)}
        # The timeline: readings (bridged where missing), present (measured and used),
        # filled (present or bridged), for every sample index so far.
        self._fb = np.empty((0, 4, 3))
        self._pb = np.empty(0, dtype=bool)
        self._ok = np.empty(0, dtype=bool)
        self._n = 0
        self._released = 0  # samples handed to the integrator
        self._y: list[NDArray] = []
        self._n_y = 0
        self.bridges: list[Bridge] = []
        # why samples are missing: (first, count, kind, newtonmeters)
        self._missing: list[tuple[int, int, str, tuple[int, ...]]] = []
        # frozen detection: per newtonmeter the last present reading, its run of repeats
        self._last = np.full((4, 3), np.nan)
        self._run = np.zeros(4, dtype=int)
        self._frozen: list[list[int]] = [[] for _ in range(4)]  # [first, count] per freeze
        self.fixed_theta = None
        if fixed_theta is not None:
            self.fixed_theta = np.asarray(fixed_theta, dtype=float)
            if self.fixed_theta.shape != (self.problem.n_unknowns,):
                raise ValueError(f"fixed_theta must have {self.problem.n_unknowns} values, got "
                                 f"shape {self.fixed_theta.shape}")

    # -- input -------------------------------------------------------------------------
    @property
    def latest_theta(self) -> NDArray[np.float64] | None:
        """The unknowns of the best-ranked online method so far, or None yet."""
        for name in sorted(self._runners, key=lambda k: -type(self._runners[k]).rank):
            theta = self._runners[name].latest_theta
            if theta is not None:
                return theta
        return None

    @property
    def n_samples(self) -> int:
        """Sample indices so far, present or missing (the next sample's index)."""
        return self._n

    @property
    def lost_samples(self) -> int:
        """Missing samples so far (lost, invalid, saturated or frozen)."""
        return int(self._n - np.count_nonzero(self._pb[:self._n]))

    def push(self, t: float, specific_force: ArrayLike) -> None:
        """Add one sample: time (s) and readings (4, 3) m/s^2."""
        self.push_many(np.atleast_1d(np.asarray(t, dtype=float)),
                       np.asarray(specific_force, dtype=float)[None])

    def push_many(self, t: ArrayLike, specific_force: ArrayLike) -> None:
        """Add samples: times (n,) s and readings (n, 4, 3) m/s^2, consecutive, in order.

        Missing samples before them are reported with :meth:`push_gap`.

        Raises
        ------
        InputError
            For a time that is not the next sample time (out of order, or a gap not
            reported).
        ValueError
            For malformed readings.
        """
        t = np.asarray(t, dtype=float).ravel()
        f = check_readings(specific_force)
        if len(t) != len(f):
            raise ValueError(f"{len(t)} times for {len(f)} readings")
        if not len(t):
            return
        expected = self.cfg.t0_s + (self._n + np.arange(len(t))) * self.h
        bad = np.flatnonzero(np.abs(t - expected) > 1e-3 * self.h)
        if len(bad):
            k = bad[0]
            raise InputError(f"sample {self._n + k}: time {float(t[k]):.9g} s is not the next "
                             f"sample time {float(expected[k]):.9g} s (readings out of order, "
                             "or a gap not reported)")
        start = self._grow(len(f))
        # a calibration is applied to the readings; a frozen newtonmeter is found in the
        # raw ones (its corrected readings move with newtonmeter 0's)
        self._fb[start:self._n] = self.model.correct(f)
        self._pb[start:self._n] = True
        self._ok[start:self._n] = True
        self._check_frozen(start, f)
        self._advance()

    def push_gap(self, count: int = 1, reason: str = "lost",
                 newtonmeters: Sequence[int] = ()) -> None:
        """Report ``count`` missing samples at the next indices.

        Parameters
        ----------
        count : int
            Samples missing.
        reason : str
            ``lost`` (not received), ``invalid`` or ``saturated`` (flagged), for health.
        newtonmeters : sequence of int
            The newtonmeters whose readings were flagged (for ``invalid``/``saturated``).
        """
        count = int(count)
        if count < 1:
            raise ValueError(f"a gap must have at least 1 sample, got {count}")
        start = self._grow(count)
        self._fb[start:self._n] = np.nan
        self._pb[start:self._n] = False
        self._ok[start:self._n] = False
        self._missing.append((start, count, reason, tuple(int(k) for k in newtonmeters)))
        self._advance()

    def _grow(self, count: int) -> int:
        start, self._n = self._n, self._n + count
        if self._n > len(self._pb):
            cap = max(self._n, 2 * len(self._pb), 1024)
            for name, fillv in (("_fb", np.nan), ("_pb", False), ("_ok", False)):
                old = getattr(self, name)
                new = np.full((cap,) + old.shape[1:], fillv, dtype=old.dtype)
                new[:start] = old[:start]
                setattr(self, name, new)
        return start

    def _check_frozen(self, start: int, f: NDArray) -> None:
        """Mark the samples of a newtonmeter whose readings repeat bit for bit."""
        prev = np.concatenate([self._last[None], f[:-1]])
        same = np.all(f == prev, axis=2)  # (n, 4)
        if not np.any(same):
            self._run[:] = 0
            self._last = f[-1].copy()
            return
        for i in range(len(f)):
            row = same[i]
            if row.all():  # the world, not one sensor, stands still: tells nothing
                continue
            self._run = np.where(row, self._run + 1, 0)
            k = start + i
            for nm in np.flatnonzero(self._run >= FROZEN_RUN):
                fr = self._frozen[nm]
                if self._run[nm] == FROZEN_RUN:  # detected: from its first repeat on
                    fr.append([k - FROZEN_RUN + 1, 0])
                fr[-1][1] = k + 1 - fr[-1][0]
                lo = fr[-1][0]
                self._pb[lo:k + 1] = False
                self._ok[lo:k + 1] = False
                self._fb[lo:k + 1] = np.nan
        self._last = f[-1].copy()

    def _advance(self, closing: bool = False) -> None:
        """Bridge the gaps whose windows are complete, release what is known."""
        s = self._integ.s
        # samples within FROZEN_RUN of the end may still turn out frozen
        certain = self._n if closing else self._n - FROZEN_RUN
        pos = self._released
        while True:
            miss = np.flatnonzero(~self._ok[pos:certain])
            if not len(miss):
                break
            first = pos + int(miss[0])
            nxt = np.flatnonzero(self._ok[first:certain])
            if not len(nxt):  # the gap may still grow
                break
            count = int(nxt[0])
            end = first + count
            width = bridge_nodes(s, count)
            if end + width > certain and not closing:
                break
            if not self._bridge(first, count, width, certain):
                break
            pos = end
        if closing:
            # trailing missing samples have nothing after them: cut off (result())
            frontier = self._n
            while frontier > 0 and not self._ok[frontier - 1]:
                frontier -= 1
        else:
            bad = np.flatnonzero(~self._ok[self._released:certain])
            frontier = self._released + int(bad[0]) if len(bad) else max(certain,
                                                                            self._released)
        if frontier <= self._released:
            return
        gap = np.flatnonzero(~self._ok[self._released:frontier])
        if len(gap):  # a gap too few samples around it could bridge (only when closing)
            k = self._released + int(gap[0])
            present = int(np.count_nonzero(self._pb[:self._n]))
            raise EstimationRefused(
                f"sample {k} (t = {k * self.h:.2f} s): too few samples around its gap to "
                f"bridge it ({present} of {self._n} samples present): the record is too "
                "damaged to estimate from")
        f = self._fb[self._released:frontier]
        d = differences(f)
        rates = np.concatenate(
            [vee(d / self.cfg.arms_m), vee(self.model.q_from_readings(f)).reshape(len(f), -1)],
            axis=1)
        self._released = frontier
        vals = self._integ.push_many(rates)
        if len(vals):
            self._y.append(vals)
            self._feed_online(self._n_y, len(vals))
            self._n_y += len(vals)

    def _bridge(self, first: int, count: int, width: int, limit: int) -> bool:
        """Fill samples ``first .. first + count - 1`` from the present ones around."""
        order = self.cfg.quadrature_order
        end = first + count
        for _ in range(4):  # widen the window where too few samples in it are present
            lo, hi = max(0, first - width), min(limit, end + width)
            idx = np.arange(lo, hi)
            known = idx[self._pb[lo:hi]]
            if len(known) >= order + 2 or (lo == 0 and hi == limit):
                break
            width *= 2
        if len(known) < order + 2:
            return False
        f = self._fb[known]
        d = differences(f)
        rates = vee(d / self.cfg.arms_m)
        filled, info = bridge(known, rates, np.arange(first, end), self.h, order,
                              fill=f.reshape(len(f), 12))
        self._fb[first:end] = filled.reshape(count, 4, 3)
        self._ok[first:end] = True
        self.bridges.append(info)
        return True

    def _feed_online(self, start: int, count: int) -> None:
        online = [m for m in self._runners.values() if m.wants_epochs()]
        if not online:
            return
        k = np.arange(start, start + count)
        k = k[(k % self.epoch_every == 0) & self._pb[k]]
        if len(k):
            ep = self._epochs(k)
            for m in online:
                m.feed(ep)

    # -- state -------------------------------------------------------------------------
    def _arrays(self) -> tuple[NDArray, NDArray]:
        """Readings and integrals of every released sample (after :meth:`_advance`)."""
        f = self._fb[:self._released]
        integ = copy.deepcopy(self._integ)
        tail = integ.flush()
        y = np.concatenate(self._y + ([tail] if len(tail) else []))
        self._y = [y[:self._n_y]]  # one buffer, not the pieces and their concatenation
        return f, y

    def _epochs(self, idx: NDArray) -> Epochs:
        y = np.concatenate(self._y)
        self._y = [y]
        return make_epochs(self.cfg, self.model, self._fb[:len(y)], y, idx)

    # -- output ------------------------------------------------------------------------
    def record(self) -> tuple[NDArray, NDArray, NDArray]:
        """The record as the methods see it, gaps bridged (on a copy, like :meth:`result`).

        Returns
        -------
        f : ndarray, shape (n, 4, 3)
            Readings, m/s^2, bridged where missing.
        y : ndarray, shape (n, 3 + 3 m)
            omega* (s^-1) and the r_j, integrated across the bridges.
        present : ndarray of bool, shape (n,)
            Samples measured.
        """
        nav = copy.deepcopy(self)
        nav._advance(closing=True)
        f, y = nav._arrays()
        return f.copy(), y, nav._pb[:len(f)].copy()

    def result(self) -> NavResult:
        """Estimate from the samples so far (the whole record when called at its end).

        Gaps still waiting for samples after them are bridged with those there are, on
        a copy: the navigator goes on as if this had not been called.

        Raises
        ------
        EstimationRefused
            If the record is too short for anything; :class:`AllRefused` if every method
            refused (each one's reason, the most useful first); a method that refuses
            while another estimates is listed in :attr:`NavResult.refused`.
        """
        nav = copy.deepcopy(self)
        nav._advance(closing=True)
        return nav._result(self._n)

    def refusal(self, exc: AllRefused) -> dict:
        """The JSON of a record every method refused (``gradnav estimate --json``).

        ``method`` None, ``refused`` every method's reason, ``lead`` the one the message
        leads with, ``refusals`` per method its kind and, for an unexcited combination,
        ``budget_scale_needed`` and the ``combinations``, and the navigator's
        ``health``; no attitude.
        """
        nav = copy.deepcopy(self)
        nav._advance(closing=True)
        f, y = nav._arrays()
        detail = {}
        for name, cause in exc.causes.items():
            d: dict = {"kind": type(cause).__name__, "reason": exc.reasons[name]}
            if isinstance(cause, UnexcitedError):
                d["budget_scale_needed"] = cause.budget_scale_needed
                d["combinations"] = cause.combinations
            detail[name] = d
        return {"t_s": self.cfg.t0_s + (len(f) - 1) * self.h, "n_samples": len(f),
                "method": None, "error_model": self.model.name, "message": str(exc),
                "lead": exc.lead, "refused": dict(exc.reasons), "refusals": detail,
                "health": nav._health(len(f), self._n, y), "methods": {}}

    def _result(self, n_timeline: int) -> NavResult:
        s = half_width(self.cfg.quadrature_order)
        n_used = int(np.count_nonzero(self._pb[:self._released]))
        if n_used < 2 * s + 1 or self._released < 2 * s + 1:
            raise EstimationRefused(f"only {n_used} samples: too few to estimate anything")
        f, y = self._arrays()
        n = len(f)
        present = self._pb[:n].copy()
        ctx = MethodContext(self.cfg, self.problem, f, y, self.fixed_theta,
                            present=present, bridges=list(self.bridges))
        why: dict[str, str] = {}
        causes: dict[str, EstimationRefused] = {}  # each method's own refusal
        first_error: EstimationRefused | None = None
        for name, method in self._runners.items():  # dependency order
            # One method's refusal (its system ill-conditioned or in a wrong minimum, or
            # its branch undecided) must not throw away another's estimate; only when all
            # refuse is it an error.
            missing = [r for r in type(method).requires if r in why]
            if missing:
                why[name] = f"{missing[0]} (which it starts from) refused: {why[missing[0]]}"
                continue
            try:
                ctx.results[name] = method.estimate(ctx)
            except EstimationRefused as exc:
                why[name] = str(exc).splitlines()[0]
                causes[name] = exc
                first_error = first_error or exc
        out = {name: ctx.results[name] for name in self.methods if name in ctx.results}
        if not out:
            raise AllRefused({name: why[name] for name in self.methods if name in why},
                             causes, first_error)
        refused = {name: why[name] for name in self.methods if name in why}
        health = self._health(n, n_timeline, y)
        return NavResult(self.cfg.t0_s + (n - 1) * self.h, n, out, health, primary(out),
                         self.cfg.t0_s, self.h, refused, self.model)

    def _health(self, n: int, n_timeline: int, y: NDArray) -> dict:
        """Counters, gaps, bridges and per-newtonmeter status (:attr:`NavResult.health`)."""
        present = self._pb[:n_timeline]
        miss = ~present
        edges = np.flatnonzero(np.diff(np.concatenate([[0], miss.view(np.int8), [0]])))
        gaps = [(int(a), int(b - a)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
        listed = gaps[:MAX_GAPS_LISTED]
        longest = max(gaps, key=lambda g: g[1]) if gaps else None
        if longest is not None and longest not in listed:
            listed.append(longest)
        walk = self._walk(n)
        errs = [float(np.max(b.added_error)) for b in self.bridges]
        long_gaps = [[b.first, b.count, e] for b, e in zip(self.bridges, errs, strict=True)
                     if e > walk]
        kinds: dict[str, int] = {}
        for _, c, kind, _ in self._missing:
            kinds[kind] = kinds.get(kind, 0) + c
        frozen = sum(c for fr in self._frozen for _, c in fr)
        if frozen:
            kinds["frozen"] = frozen
        return {
            "samples": n_timeline,
            "used_samples": int(np.count_nonzero(present)),
            "lost_samples": int(np.count_nonzero(miss)),
            "missing_by_kind": kinds,
            "gaps": [list(g) for g in listed],
            "gap_count": len(gaps),
            "gaps_listed": (f"first {MAX_GAPS_LISTED} and the longest of {len(gaps)}"
                            if len(gaps) > MAX_GAPS_LISTED else "all"),
            "cut_at_end": n_timeline - n,
            "bridged": {
                "count": len(self.bridges),
                "max_samples": max((b.count for b in self.bridges), default=0),
                "max_added_error_s^-1": max(errs, default=0.0),
                "walk_s^-1": walk,
                "long": long_gaps[:MAX_GAPS_LISTED],
                "one_sided": sum(b.one_sided for b in self.bridges),
            },
            "newtonmeters": self._newtonmeter_health(n_timeline),
        }

    def _walk(self, n: int) -> float:
        """Noise-driven random walk of omega* over ``n`` samples (largest axis), s^-1.

        The white noise of omega_dot* from its 6th differences over runs of 7 present
        samples (:func:`gradnav.estimation.matching.white_noise_rms`), integrated as the quadrature
        does (:func:`gradnav.estimation.noise.walk_step_factor`): the yardstick of a bridge.
        """
        r = vee(differences(self._fb[:n]) / self.cfg.arms_m)
        ok = np.convolve(self._pb[:n].astype(int), np.ones(7, dtype=int), "valid") == 7
        d6 = np.diff(r, 6, axis=0)[ok]
        if len(d6) < 8:
            return float("nan")
        sigma = np.sqrt(np.mean(d6**2, axis=0) / 924.0)
        return float(self.h * np.max(sigma) * np.sqrt(n * walk_step_factor(
            self.cfg.quadrature_order)))

    def _newtonmeter_health(self, n: int) -> list[dict]:
        out = []
        for nm in range(NEWTONMETERS):
            flagged: dict[str, int] = {}
            last_bad = False
            for first, count, kind, nms in self._missing:
                if nm in nms:
                    flagged[kind] = flagged.get(kind, 0) + count
                    last_bad = last_bad or first + count == n
            reasons = [f"{c} samples flagged {k}" for k, c in sorted(flagged.items())]
            for first, count in self._frozen[nm]:
                reasons.append(f"frozen (bit-identical readings) at samples {first}.."
                               f"{first + count - 1}")
                last_bad = last_bad or first + count == n
            if n < 2 * self._integ.s + 1:
                status = "initialising"
            elif not np.any(self._pb[:n]):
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


def estimate(config: NavConfig, t: ArrayLike, specific_force: ArrayLike,
             methods: Sequence[str] | None = None) -> NavResult:
    """Offline: push a whole record and return :meth:`Navigator.result`."""
    nav = Navigator(config, methods)
    nav.push_many(t, specific_force)
    return nav.result()


def feed_events(nav: Navigator, events, counters: dict | None = None) -> None:
    """Feed a receiver's events (samples, gaps, idle ``None``) to a navigator.

    A gap is a run of missing samples; a sample with any reading flagged invalid or
    saturated is a missing sample too, with the newtonmeters flagged named
    (module docstring).

    Parameters
    ----------
    nav : Navigator
        The navigator to feed.
    events : iterable of Sample, Gap or None
        From :meth:`gradnav.bus.receiver.Receiver.iter` or
        :meth:`gradnav.bus.busreader.BusReader.events`.
    counters : dict, optional
        Unused (kept for callers that pass one); the navigator's health says it all.
    """
    del counters
    for ev in events:
        if ev is None:
            continue
        if isinstance(ev, Gap):
            nav.push_gap(ev.count, "lost")
            continue
        status = np.asarray(ev.status)
        if np.any(status):
            inv = np.any(status & Status.INVALID, axis=1)
            sat = np.any(status & Status.SATURATED, axis=1)
            kind = "invalid" if inv.any() else "saturated"
            nav.push_gap(1, kind, np.flatnonzero(inv | sat))
            continue
        nav.push(ev.t, ev.specific_force)
