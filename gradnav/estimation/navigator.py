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
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from gradnav.estimation.matching import Prior, Problem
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
from gradnav.estimation.timeline import (
    FROZEN_RUN,
    MAX_BRIDGE_WIDTH,
    MAX_LISTED,
    Chunk,
    Split,
    Timeline,
    events_to,
    initial_rate,
)
from gradnav.exceptions import ConfigError, EstimationRefused, InputError
from gradnav.model.errormodels import ErrorModel
from gradnav.model.quadrature import Bridge, half_width
from gradnav.model.tensor import check_readings, differences, vee

__all__ = ["BATCH_BRIDGE_MAX_ERROR", "FROZEN_RUN", "METHODS", "AllRefused", "MethodResult",
           "NavResult", "Navigator", "estimate", "feed_events"]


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
        ``samples`` (indices spanned from ``first_sample``), ``used_samples``,
        ``lost_samples``, ``missing_by_kind`` (lost, invalid, saturated, frozen,
        corrupted), ``corrupted_samples``, ``gaps`` as ``[first_index, count]`` (the
        first :data:`~gradnav.estimation.timeline.MAX_LISTED` and the longest;
        ``gap_count`` all), ``splits`` (``first``, ``count``, ``reason``: the gaps that
        could not be bridged honestly; ``split_count``), ``parts`` (``first``,
        ``samples``, ``after``: the record between them), ``estimated_part`` (the first
        sample of the part the result is of) and ``not_estimated`` (later parts every
        method refused, with why), ``cut_at_end`` (samples after the result's),
        ``bridged`` (count, ``max_samples``, ``max_added_error_s^-1``, ``walk_s^-1`` the
        random walk of omega* over the part, ``long`` the gaps whose added error exceeds
        it as ``[first, count, error]``, ``one_sided``) and ``newtonmeters``: per
        newtonmeter ``status`` (``valid``, ``invalid``, ``no data``, ``initialising``),
        ``degraded`` and ``reason``; with a receiver's counters merged in
        (:meth:`add_receiver`).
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
    last_index: int | None = None
    """The sample index of the attitude's sample (``n_samples - 1`` if omitted)."""
    first_index: int = 0
    """The sample index of the first sample of the part estimated (Delta omega0 is the
    rate error there)."""
    omega_start: NDArray[np.float64] | None = None
    """omega* at ``first_index`` (the told rate at sample 0, else the one found from the
    data), s^-1."""

    def __post_init__(self) -> None:
        if self.last_index is None:
            self.last_index = self.n_samples - 1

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
            true_dw0 = np.asarray(truth["delta_omega0"])
            if self.first_index != 0 and self.omega_start is not None:
                true_dw0 = self.omega_start - np.asarray(truth["omega"])[self.first_index]
            e: dict = {"delta_omega0": m.delta_omega0 - true_dw0}
            c = m.match.theta[3:3 + n_c]
            e.update(self.model.errors(c, truth))
            e["coefficient_max_error"] = float(np.abs(self.model.coefficient_errors(c, truth))
                                               .max())
            c_end = mat_true[self.last_index]
            e["vertical_arcsec"] = float(vertical_error_arcsec(m.mat_je, c_end))
            e["azimuth_arcmin"] = float(azimuth_error_arcmin(m.mat_je, c_end))
            e["attitude_error_enu"] = attitude_error_enu(m.mat_je, c_end)
            if m.sigma is not None and "attitude_cov_enu" in m.sigma:
                e.update(attitude_nees(e["attitude_error_enu"], m.sigma["attitude_cov_enu"]))
            if len(m.epoch_t):
                idx = np.rint((m.epoch_t - self.t0) / self.h).astype(int)  # sample indices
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


BATCH_BRIDGE_MAX_ERROR = 1e-10
"""Largest estimated error of omega* (s^-1) a bridge may add for the batch methods.

Their models carry a bridge's error only as the smoothed fit's walk, and none of them
integrates the attitude with the walk: a step of e in omega* turns it by e t after the
gap. At 1e-10 s^-1 (the noise's own random walk of omega* over 150 s) that is ~1e-8 rad
over 150 s, what the walk itself is neglected for (:mod:`gradnav.estimation.smoother`);
a gap that needs more splits the record (a 30-sample gap on the §7 scenario adds 2e-11,
a 100-sample one 5e-8)."""


@dataclass
class _Part:
    """One part of the record: its samples (released by the timeline) and bridges."""

    index: int
    start: int
    after: str = ""  # why the split before it happened
    f: list[NDArray] = field(default_factory=list)
    y: list[NDArray] = field(default_factory=list)
    p: list[NDArray] = field(default_factory=list)
    bridges: list[Bridge] = field(default_factory=list)
    n: int = 0
    omega_start: NDArray | None = None  # omega* at its first sample (once estimated)

    def add(self, chunk: Chunk) -> None:
        self.f.append(chunk.f)
        self.y.append(chunk.y)
        self.p.append(chunk.present)
        self.n += len(chunk.f)

    def arrays(self) -> tuple[NDArray, NDArray, NDArray]:
        """Readings, integrals, present (one buffer each, kept for the next call)."""
        out = []
        for name in ("f", "y", "p"):
            parts = getattr(self, name)
            if len(parts) > 1:
                parts[:] = [np.concatenate(parts)]
            out.append(parts[0])
        return out[0], out[1], out[2]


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
        self.problem = Problem(self.model, config.t_j_invariants, config.extra_unknowns)
        # every method asked for and what it requires, in dependency order
        self._runners: dict[str, Method] = {
            cls.name: cls(config, self.problem) for cls in resolve(self.methods)}
        self.timeline = Timeline(config, self.model, BATCH_BRIDGE_MAX_ERROR)
        self.parts: list[_Part] = []
        self._pending_bridges: list[Bridge] = []  # made, their samples not yet released
        self._after = ""  # why the last split happened, for the part after it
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
        return self.timeline.n

    @property
    def lost_samples(self) -> int:
        """Missing samples so far (lost, invalid, saturated, frozen or corrupted)."""
        tl = self.timeline
        p = tl._p[tl.certain - tl.base:tl.n - tl.base]
        return tl.lost + int(np.count_nonzero(~p))

    @property
    def bridges(self) -> list[Bridge]:
        """The gaps bridged so far, every part's."""
        return [b for part in self.parts for b in part.bridges]

    def push(self, t: float, specific_force: ArrayLike) -> None:
        """Add one sample: time (s) and readings (4, 3) m/s^2."""
        self.push_many(np.atleast_1d(np.asarray(t, dtype=float)),
                       np.asarray(specific_force, dtype=float)[None])

    def push_many(self, t: ArrayLike, specific_force: ArrayLike) -> None:
        """Add samples: times (n,) s and readings (n, 4, 3) m/s^2, consecutive, in order.

        The first sample may have any time on the sample grid ``t0 + k h``; missing
        samples are reported with :meth:`push_gap`.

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
        if len(t):
            self._push(sample_indices(self.cfg, t, self.timeline.next_index()), f)

    def push_sample(self, index: int, specific_force: ArrayLike) -> None:
        """Add the sample of index k (readings (4, 3) m/s^2); samples skipped are lost."""
        self._push(int(index), check_readings(np.asarray(specific_force)[None]))

    def _push(self, first: int, f: NDArray) -> None:
        for a in range(0, len(f), MAX_BRIDGE_WIDTH):
            self.timeline.push(f[a:a + MAX_BRIDGE_WIDTH], first + a)
            self._take(self.timeline.advance())

    def push_gap(self, count: int = 1, reason: str = "lost",
                 newtonmeters: Sequence[int] = (), first: int | None = None) -> None:
        """Report ``count`` missing samples from index ``first`` (default: the next).

        Parameters
        ----------
        count : int
            Samples missing.
        reason : str
            ``lost`` (not received), ``invalid`` or ``saturated`` (flagged), for health.
        newtonmeters : sequence of int
            The newtonmeters whose readings were flagged (for ``invalid``/``saturated``).
        first : int, optional
            The index of the first missing sample.
        """
        self.timeline.push_gap(count, reason, newtonmeters, first)
        self._take(self.timeline.advance())

    def _take(self, events: list) -> None:
        """The timeline's events: bridges and chunks into their parts, splits begin one."""
        for ev in events:
            if isinstance(ev, Split):
                self._after = ev.reason
            elif isinstance(ev, Bridge):
                self._pending_bridges.append(ev)
            elif isinstance(ev, Chunk):
                if not self.parts or self.parts[-1].index != ev.part:
                    self.parts.append(_Part(ev.part, ev.start, self._after))
                    self._after = ""
                part = self.parts[-1]
                part.bridges.extend(self._pending_bridges)
                self._pending_bridges = []
                rel = ev.start - part.start
                part.add(ev)
                if part.index == 0 and part.start == 0:
                    self._feed_online(ev, rel)

    def _feed_online(self, chunk: Chunk, rel: int) -> None:
        online = [m for m in self._runners.values() if m.wants_epochs()]
        if not online:
            return
        k = rel + np.arange(len(chunk.f))
        sel = (k % self.epoch_every == 0) & chunk.present
        if sel.any():
            idx = np.flatnonzero(sel)
            ep = make_epochs(self.cfg, self.model, chunk.f, chunk.y, idx, chunk.start)
            for m in online:
                m.feed(ep)

    # -- output ------------------------------------------------------------------------
    def _closed(self) -> Navigator:
        nav = copy.deepcopy(self)
        nav._take(nav.timeline.advance(closing=True))
        return nav

    def record(self) -> tuple[NDArray, NDArray, NDArray]:
        """The last part of the record as the methods see it, gaps bridged (on a copy).

        Returns
        -------
        f : ndarray, shape (n, 4, 3)
            Readings, m/s^2, bridged where missing.
        y : ndarray, shape (n, 3 + 3 m)
            omega* (s^-1) and the r_j, integrated across the bridges.
        present : ndarray of bool, shape (n,)
            Samples measured.
        """
        nav = self._closed()
        if not nav.parts:
            return np.empty((0, 4, 3)), np.empty((0, nav.timeline.ny)), np.empty(0, bool)
        f, y, p = nav.parts[-1].arrays()
        return f.copy(), y.copy(), p.copy()

    def result(self) -> NavResult:
        """Estimate from the samples so far (the whole record when called at its end).

        Gaps still waiting for samples after them are bridged with those there are, on
        a copy: the navigator goes on as if this had not been called. Every part of the
        record (:mod:`gradnav.estimation.timeline`) is estimated in turn, each from what
        the one before told of the constants (:class:`~gradnav.estimation.matching.Prior`);
        the result is the last part's that a method estimates.

        Raises
        ------
        EstimationRefused
            If the record is too short for anything; :class:`AllRefused` if every method
            refused on every part (each one's reason on the last part, the most useful
            first); a method that refuses while another estimates is listed in
            :attr:`NavResult.refused`.
        """
        return self._closed()._result()

    def refusal(self, exc: AllRefused) -> dict:
        """The JSON of a record every method refused (``gradnav estimate --json``).

        ``method`` None, ``refused`` every method's reason, ``lead`` the one the message
        leads with, ``refusals`` per method its kind and, for an unexcited combination,
        ``budget_scale_needed`` and the ``combinations``, and the navigator's
        ``health`` (the timeline's counters and parts); no attitude.
        """
        tl = self._closed().timeline
        first = tl.first if tl.first is not None else 0
        detail = {}
        for name, cause in exc.causes.items():
            d: dict = {"kind": type(cause).__name__, "reason": exc.reasons[name]}
            if isinstance(cause, UnexcitedError):
                d["budget_scale_needed"] = cause.budget_scale_needed
                d["combinations"] = cause.combinations
            detail[name] = d
        health = {"samples": tl.n - first, "first_sample": first, **tl.health(),
                  "newtonmeters": tl.newtonmeter_health(),
                  "parts": [{"first": p.start, "samples": p.n, "after": p.after}
                            for p in self.parts[:MAX_LISTED]]}
        return {"t_s": self.cfg.t0_s + (tl.n - 1) * self.h, "n_samples": tl.n - first,
                "method": None, "error_model": self.model.name, "message": str(exc),
                "lead": exc.lead, "refused": dict(exc.reasons), "refusals": detail,
                "health": health, "methods": {}}

    def _result(self) -> NavResult:
        s = half_width(self.cfg.quadrature_order)
        parts = [p for p in self.parts if p.n >= 2 * s + 1
                 and np.count_nonzero(p.arrays()[2]) >= 2 * s + 1]
        if not parts:
            n_used = sum(int(np.count_nonzero(p.arrays()[2])) for p in self.parts)
            tl = self.timeline
            total = tl.n - (tl.first if tl.first is not None else 0)
            why = f"only {n_used} of the record's {total} samples measured"
            if len(self.parts) > 1:  # the real cause: gaps that cut the record short
                why += (f", cut into {len(self.parts)} parts by gaps too long or with too "
                        f"few samples around them to bridge (the first: "
                        f"{self.parts[1].after or 'a gap'}), the longest "
                        f"{max(p.n for p in self.parts)} samples")
            raise EstimationRefused(f"{why}: too few to estimate anything")
        priors: dict[str, Prior] = {}
        done = []
        for part in parts:
            out, why, causes = self._estimate_part(part, priors)
            done.append((part, out, why, causes))
            for name, r in out.items():
                if r.cov_theta is not None and self.fixed_theta is None:
                    known = np.ones(len(r.match.theta), dtype=bool)
                    known[:3] = False  # Delta omega0: the next part's rate is its own
                    priors[name] = Prior.from_posterior(r.match.theta, r.cov_theta, known)
        best = next((d for d in reversed(done) if d[1]), None)
        if best is None:  # every method refused on every part: the last part's reasons
            _, _, why, causes = done[-1]
            raise AllRefused(why, causes, next(iter(causes.values()), None))
        part, out, why, _ = best
        later = [(p, w) for p, o, w, _ in done if p.start > part.start]
        return self._make_result(part, out, why, later)

    def _estimate_part(self, part: _Part, priors: dict[str, Prior]
                       ) -> tuple[dict[str, MethodResult], dict[str, str],
                                  dict[str, EstimationRefused]]:
        f, y, present = part.arrays()
        y = y.copy()
        if part.start != 0:  # omega* from zero: the rate at its start from the data
            c = next((priors[m].mean for m in ("smoothed", "whole_record") if m in priors),
                     None)
            nc = self.model.n_params
            y[:, :3] += initial_rate(self.cfg, self.model, f, y, present,
                                     None if c is None else c[3:3 + nc])
        part.omega_start = y[0, :3].copy()
        ctx = MethodContext(self.cfg, self.problem, f, y, self.fixed_theta, present=present,
                            bridges=[dataclasses.replace(b, first=b.first - part.start)
                                     for b in part.bridges], start=part.start,
                            fed=part.index == 0 and part.start == 0, priors=dict(priors))
        where = ""
        if len(self.parts) > 1:
            where = (f"on the part from sample {part.start} ({part.n * self.h:.1f} s"
                     + (f", after {part.after}" if part.after else "") + "): ")
        why: dict[str, str] = {}
        causes: dict[str, EstimationRefused] = {}  # each method's own refusal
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
                why[name] = where + str(exc).splitlines()[0]
                causes[name] = exc
        out = {name: ctx.results[name] for name in self.methods if name in ctx.results}
        return out, {name: why[name] for name in self.methods if name in why}, causes

    def _make_result(self, part: _Part, out: dict[str, MethodResult], refused: dict[str, str],
                     later: list[tuple[_Part, dict[str, str]]]) -> NavResult:
        f, y, present = part.arrays()
        n = len(f)
        last = part.start + n - 1
        tl = self.timeline
        first = tl.first if tl.first is not None else 0
        health = {
            "samples": tl.n - first,
            "first_sample": first,
            "used_samples": int(sum(np.count_nonzero(p.arrays()[2]) for p in self.parts)),
            **tl.health(),
            "cut_at_end": tl.n - 1 - last,
            "bridged": self._bridged(part, f, present),
            "newtonmeters": tl.newtonmeter_health(),
            "parts": [{"first": p.start, "samples": p.n, "after": p.after}
                      for p in self.parts[:MAX_LISTED]],
            "estimated_part": part.start,
        }
        if later:
            health["not_estimated"] = [{"first": p.start, "samples": p.n, "refused": w}
                                       for p, w in later]
        return NavResult(self.cfg.t0_s + last * self.h, n, out, health, primary(out),
                         self.cfg.t0_s, self.h, refused, self.model, last_index=last,
                         first_index=part.start, omega_start=part.omega_start)

    def _bridged(self, part: _Part, f: NDArray, present: NDArray) -> dict:
        walk = self._walk(f, present)
        bridges = self.bridges
        errs = [float(np.max(b.added_error)) for b in bridges]
        long_gaps = [[b.first, b.count, e] for b, e in zip(bridges, errs, strict=True)
                     if e > walk]
        return {"count": self.timeline.bridges,
                "max_samples": self.timeline.bridged_max[0],
                "max_added_error_s^-1": self.timeline.bridged_max[1],
                "walk_s^-1": walk,
                "long": long_gaps[:MAX_LISTED],
                "one_sided": self.timeline.one_sided}

    def _walk(self, f: NDArray, present: NDArray) -> float:
        """Noise-driven random walk of omega* over a part (largest axis), s^-1.

        The white noise of omega_dot* from its 6th differences over runs of 7 present
        samples (:func:`gradnav.estimation.matching.white_noise_rms`), integrated as the
        quadrature does (:func:`gradnav.estimation.noise.walk_step_factor`): the yardstick
        of a bridge.
        """
        n = len(f)
        r = vee(differences(f) / self.cfg.arms_m)
        ok = np.convolve(present.astype(int), np.ones(7, dtype=int), "valid") == 7
        d6 = np.diff(r, 6, axis=0)[ok]
        if len(d6) < 8:
            return float("nan")
        sigma = np.sqrt(np.mean(d6**2, axis=0) / 924.0)
        return float(self.h * np.max(sigma) * np.sqrt(n * walk_step_factor(
            self.cfg.quadrature_order)))


def sample_indices(cfg: NavConfig, t: NDArray, next_index: int | None) -> int:
    """The sample index of the first of consecutive times ``t`` (n,) s on ``t0 + k h``.

    Raises
    ------
    InputError
        For a time off the grid, times that are not consecutive samples, or a first time
        that is not the next sample's (once there is one).
    """
    h = cfg.sample_step_s
    k0 = int(np.rint((t[0] - cfg.t0_s) / h)) if next_index is None else next_index
    expected = cfg.t0_s + (k0 + np.arange(len(t))) * h
    bad = np.flatnonzero(np.abs(t - expected) > 1e-3 * h)
    if len(bad) or k0 < 0:
        k = int(bad[0]) if len(bad) else 0
        raise InputError(f"sample {k0 + k}: time {float(t[k]):.9g} s is not the next sample "
                         f"time {float(expected[k]):.9g} s (readings out of order, or a gap "
                         "not reported)")
    return k0


def estimate(config: NavConfig, t: ArrayLike, specific_force: ArrayLike,
             methods: Sequence[str] | None = None) -> NavResult:
    """Offline: push a whole record and return :meth:`Navigator.result`."""
    nav = Navigator(config, methods)
    nav.push_many(t, specific_force)
    return nav.result()


def feed_events(nav, events, counters: dict | None = None) -> None:
    """Feed a receiver's events (samples, gaps, idle ``None``) to a navigator.

    Either navigator (:class:`Navigator`, :class:`gradnav.live.online.OnlineNavigator`):
    :func:`gradnav.estimation.timeline.events_to`, the samples by their index. A sample
    with any reading flagged invalid or saturated is a missing sample, with the
    newtonmeters flagged named.

    Parameters
    ----------
    nav : Navigator or OnlineNavigator
        The navigator to feed.
    events : iterable of Sample, Gap or None
        From :meth:`gradnav.bus.receiver.Receiver.iter` or
        :meth:`gradnav.bus.busreader.BusReader.events`.
    counters : dict, optional
        Unused (kept for callers that pass one); the navigator's health says it all.
    """
    del counters
    events_to(nav, events)
