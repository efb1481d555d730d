"""The end-to-end estimator: readings -> omega* -> T_E* -> matching -> attitude.

One :class:`Navigator` serves offline records and online streams through the same code:
:meth:`Navigator.push` (one sample) and :meth:`Navigator.push_many` (a block) both feed
the online quadrature of omega* and the error model's r_j, and the paper's piecewise
solver as its epochs (every 0.12 s) become known; :meth:`Navigator.result` runs the rest.

The estimation methods are a registry (:mod:`gradnav.methods`: the paper's scheme,
``whole_record`` and ``smoothed`` built in, others from entry points); the error model
is another (:mod:`gradnav.errormodels`). This module only feeds them and collects their
results.

Gaps
----
omega* is an integral over every sample interval; a missing sample cannot be
integrated as if it were there, and there is no prior for omega after a gap. So
:meth:`Navigator.push_gap` *closes* the record: the result is computed from the samples
before the gap, and later pushes raise :class:`GapError` (start a new Navigator with a
prior at the resume time). A push whose time is not the next sample time, without a
``push_gap`` before it, raises ``ValueError``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from .errormodels import ErrorModel, error_model
from .exceptions import ConfigError, EstimationRefused, GapError, InputError
from .matching import Epochs, Problem
from .methods import (
    METHODS,
    Method,
    MethodContext,
    MethodResult,
    default_methods,
    make_epochs,
    primary,
    resolve,
)
from .navconfig import NavConfig
from .quadrature import OnlineIntegrator, half_width
from .tensor import check_readings, differences, vee

__all__ = ["METHODS", "GapError", "MethodResult", "NavResult", "Navigator", "estimate",
           "feed_events"]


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
        The navigator's counters (samples, gaps).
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
            :meth:`~gradnav.errormodels.ErrorModel.errors` (``rho_m`` (3,) m, or ``bias``
            (4, 3) m/s^2 as differences to newtonmeter 0, ...) and their largest absolute
            value ``coefficient_max_error``, ``vertical_arcsec``, ``azimuth_arcmin`` at
            the last sample; for the paper method also the RMS of the single-epoch errors.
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


class Navigator:
    """Gravi-inertial navigator by tensor matching, online or offline.

    Parameters
    ----------
    config : NavConfig
        What the navigator is told (``nav.toml``).
    methods : sequence of str, optional
        Registered estimation methods (:data:`gradnav.methods.METHODS`) that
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
        self.model = error_model(config.error_model, config.arms_m)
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
        self._f: list[NDArray] = []
        self._y: list[NDArray] = []
        self._n = 0
        self._n_released = 0
        self._gap: str | None = None
        self.gaps = 0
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
        """Samples accepted so far."""
        return self._n

    def push(self, t: float, specific_force: ArrayLike) -> None:
        """Add one sample: time (s) and readings (4, 3) m/s^2."""
        self.push_many(np.atleast_1d(np.asarray(t, dtype=float)),
                       np.asarray(specific_force, dtype=float)[None])

    def push_many(self, t: ArrayLike, specific_force: ArrayLike) -> None:
        """Add samples: times (n,) s and readings (n, 4, 3) m/s^2, in order, no gaps.

        Raises
        ------
        GapError
            After :meth:`push_gap`.
        ValueError
            For malformed readings or a time that is not the next sample time.
        """
        if self._gap is not None:
            raise GapError(f"the record was closed by a gap ({self._gap}); start a new "
                           "Navigator with a prior at the resume time")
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
        d = differences(f)
        rates = np.concatenate(
            [vee(d / self.cfg.arms_m), vee(self.model.q_from_readings(f)).reshape(len(f), -1)],
            axis=1)
        self._f.append(f)
        self._n += len(f)
        vals = self._integ.push_many(rates)
        if len(vals):
            self._y.append(vals)
            self._feed_online(self._n_released, len(vals))
            self._n_released += len(vals)

    def push_gap(self, reason: str = "gap") -> None:
        """Report missing samples: closes the record (see the module docstring)."""
        if self._gap is None:
            self._gap = f"{reason} after sample {self._n}"
            self.gaps += 1

    def _feed_online(self, start: int, count: int) -> None:
        online = [m for m in self._runners.values() if m.wants_epochs()]
        if not online:
            return
        k = np.arange(start, start + count)
        k = k[k % self.epoch_every == 0]
        if len(k):
            ep = self._epochs(k)
            for m in online:
                m.feed(ep)

    # -- state -------------------------------------------------------------------------
    def _arrays(self) -> tuple[NDArray, NDArray]:
        f = np.concatenate(self._f) if self._f else np.empty((0, 4, 3))
        integ = copy.deepcopy(self._integ)
        tail = integ.flush()
        y = np.concatenate(self._y + ([tail] if len(tail) else []))
        self._f = [f]
        return f, y

    def _epochs(self, idx: NDArray, f: NDArray | None = None, y: NDArray | None = None) -> Epochs:
        if f is None:
            f = np.concatenate(self._f)
            self._f = [f]
        if y is None:
            y = np.concatenate(self._y)
            self._y = [y]
        return make_epochs(self.cfg, self.model, f, y, idx)

    # -- output ------------------------------------------------------------------------
    def result(self) -> NavResult:
        """Estimate from the samples so far (the whole record when called at its end).

        Raises
        ------
        ValueError
            If the record is too short for the configured phases.
        EstimationRefused
            If every method refused (the reason of the first); a method that refuses
            while another estimates is listed in :attr:`NavResult.refused`.
        """
        s = half_width(self.cfg.quadrature_order)
        if self._n < 2 * s + 1:
            raise EstimationRefused(f"only {self._n} samples: too few to estimate anything")
        f, y = self._arrays()
        n = len(f)
        ctx = MethodContext(self.cfg, self.problem, f, y, self.fixed_theta)
        why: dict[str, str] = {}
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
                first_error = first_error or exc
        out = {name: ctx.results[name] for name in self.methods if name in ctx.results}
        if not out:
            raise first_error
        refused = {name: why[name] for name in self.methods if name in why}
        health = {"samples": n, "gaps": self.gaps, "closed_by_gap": self._gap}
        return NavResult(self.cfg.t0_s + (n - 1) * self.h, n, out, health, primary(out),
                         self.cfg.t0_s, self.h, refused, self.model)


def estimate(config: NavConfig, t: ArrayLike, specific_force: ArrayLike,
             methods: Sequence[str] | None = None) -> NavResult:
    """Offline: push a whole record and return :meth:`Navigator.result`."""
    nav = Navigator(config, methods)
    nav.push_many(t, specific_force)
    return nav.result()


def feed_events(nav: Navigator, events, counters: dict) -> None:
    """Feed a receiver's events (samples, gaps, idle ``None``) to a navigator.

    A gap, or a sample flagged invalid or saturated, closes the record (see the module
    docstring); samples after it are counted in ``counters["samples_after_gap"]``.

    Parameters
    ----------
    nav : Navigator
        The navigator to feed.
    events : iterable of Sample, Gap or None
        From :meth:`gradnav.receiver.Receiver.iter` or
        :meth:`gradnav.receiver.BusReader.events`.
    counters : dict
        Updated in place.
    """
    from .receiver import Gap

    counters.setdefault("samples_after_gap", 0)
    for ev in events:
        if ev is None:
            continue
        if isinstance(ev, Gap):
            nav.push_gap(f"{ev.count} samples lost at index {ev.first_index}")
            continue
        if np.any(ev.status):
            nav.push_gap(f"invalid or saturated sample {ev.index}")
        try:
            nav.push(ev.t, ev.specific_force)
        except GapError:
            counters["samples_after_gap"] += 1
