"""The end-to-end estimator: readings -> omega* -> T_E* -> matching -> attitude.

One :class:`Navigator` serves offline records and online streams through the same code:
:meth:`Navigator.push` (one sample) and :meth:`Navigator.push_many` (a block) both feed
the online quadrature of omega* and the error model's r_j, and the paper's piecewise
solver as its epochs (every 0.12 s) become known; :meth:`Navigator.result` runs the rest.

Three estimates are made of every record:

``paper``
    the paper's scheme (§4–§6): equations (4.2) every ``epoch_step_s`` over the
    estimation phase ``[t0, t0 + estimation_s]``, normal equations solved at each
    segment end with corrections applied to omega* and the readings; then at
    ``t* = t0 + estimation_s`` the attitude ``C(t_i) = V'W`` every epoch over
    ``averaging_s``, reduced to ``C*_i = F' C(t_i) Psi'`` and averaged.
``whole_record`` (beyond the paper)
    one nonlinear least-squares fit of (4.2) at every sample of the whole record;
    omega* re-integrated from the corrected prior with the corrected readings; then the
    tensors themselves are averaged in the frames of t0: ``mean Psi_i T_E,i Psi_i'`` and
    ``mean F_i' T_J F_i`` differ exactly by C*, whose V'W is taken once (no per-sample
    eigenvectors, so no bias from their nonlinearity, and every sample counts).
``smoothed`` (beyond the paper, :mod:`gradnav.smoother`)
    from the whole-record fit, one MAP estimate of Delta omega0, c, the attitude C*
    and the random walk of omega* together, matching the whole tensor at every
    sample, weighted by its noise covariance (newtonmeter 0 enters every difference).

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
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from .attitude import azimuth_error_arcmin, euler_from_mat_je, vertical_error_arcsec
from .errormodels import ErrorModel, corrected
from .exceptions import EstimationRefused, GapError
from .kinematics import integrate_attitude
from .matching import (
    ConvergenceError,
    Epochs,
    IllConditionedError,
    MatchResult,
    PiecewiseSolver,
    Problem,
    fit_quality,
    solve_lsq,
)
from .navconfig import NavConfig
from .orientation import (
    BranchDecision,
    average_rotations,
    branches,
    earth_increment,
    resolve_branch,
)
from .quadrature import OnlineIntegrator, half_width
from .smoother import smooth
from .tensor import check_readings, differences, tensor_estimate, vee

METHODS = ("paper", "whole_record", "smoothed")


@dataclass
class MethodResult:
    """One method's estimate.

    Attributes
    ----------
    name : str
        ``"paper"``, ``"whole_record"`` or ``"smoothed"``.
    match : MatchResult
        Delta omega0, coefficients, condition number.
    coefficients : dict
        ``{"rho": (3,)}`` m or ``{"bias": (4, 3)}`` m/s^2.
    mat_je : ndarray, shape (3, 3)
        Attitude at the last sample.
    t_ref : float
        Time of C*, s.
    mat_je_ref : ndarray, shape (3, 3)
        C* = C(t_ref).
    branch : BranchDecision
    epoch_t : ndarray, shape (k,)
        Times of the single-epoch attitudes (paper method), s.
    epoch_mat_je : ndarray, shape (k, 3, 3)
        Single-epoch C(t_i) = V'W on the chosen branch.
    epoch_cstar : ndarray, shape (k, 3, 3)
        C*_i = F(t_i)' C(t_i) Psi(t_i)', each an estimate of C(t_ref).
    epoch_eigenvalues : ndarray, shape (k, 3)
        Ascending eigenvalues of the corrected T_E* at the epochs, s^-2.
    """

    name: str
    match: MatchResult
    coefficients: dict[str, NDArray]
    mat_je: NDArray[np.float64]
    t_ref: float
    mat_je_ref: NDArray[np.float64]
    branch: BranchDecision
    epoch_t: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    epoch_mat_je: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 3, 3)))
    epoch_cstar: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 3, 3)))
    epoch_eigenvalues: NDArray[np.float64] = field(default_factory=lambda: np.empty((0, 3)))

    @property
    def delta_omega0(self) -> NDArray[np.float64]:
        """Estimated Delta omega0, s^-1."""
        return self.match.theta[:3]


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
    """

    t: float
    n_samples: int
    methods: dict[str, MethodResult]
    health: dict
    primary: str = "whole_record"
    t0: float = 0.0
    h: float = 0.01
    refused: dict[str, str] = field(default_factory=dict)

    def errors(self, truth: dict) -> dict[str, dict]:
        """Errors of each method against the world's truth (``truth.npz`` as a dict).

        Returns
        -------
        dict
            Per method: ``delta_omega0`` (3,) s^-1, ``rho_m`` (3,) m or ``bias`` (4, 3)
            m/s^2 (differences to newtonmeter 0), ``vertical_arcsec``,
            ``azimuth_arcmin`` at the last sample; for the paper method also the RMS of
            the single-epoch errors.
        """
        out = {}
        mat_true = np.asarray(truth["mat_je"])
        for name, m in self.methods.items():
            e: dict = {"delta_omega0": m.delta_omega0 - np.asarray(truth["delta_omega0"])}
            if "rho" in m.coefficients:
                e["rho_m"] = m.coefficients["rho"] - np.asarray(truth["rho"])
            else:
                b = np.asarray(truth["bias"])
                e["bias"] = m.coefficients["bias"] - (b - b[0])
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
    methods : sequence of str
        Which of ``"paper"``, ``"whole_record"``, ``"smoothed"`` :meth:`result` computes.
    fixed_theta : array_like, optional
        Skip the matching and use these unknowns (Delta omega0, c[, k2, k3]); zeros
        give the *uncompensated* navigator of the paper's sensitivity cases.
    """

    def __init__(self, config: NavConfig, methods=METHODS,
                 fixed_theta: ArrayLike | None = None) -> None:
        bad = [m for m in methods if m not in METHODS]
        if bad or not methods:
            raise ValueError(f"methods must be among {', '.join(METHODS)}, got {methods!r}")
        self.cfg = config
        self.methods = tuple(methods)
        self.h = config.sample_step_s
        self.model = ErrorModel(config.error_model, config.arms_m)
        ratio = config.epoch_step_s / self.h
        self.epoch_every = int(round(ratio))
        if abs(ratio - self.epoch_every) > 1e-6 or self.epoch_every < 1:
            raise ValueError(f"epoch_step_s ({config.epoch_step_s}) must be a whole number of "
                             f"sample steps ({self.h})")
        m = self.model.n_params
        self._integ = OnlineIntegrator(np.concatenate([config.omega0, np.zeros(3 * m)]), self.h,
                                       config.quadrature_order)
        self.problem = Problem(self.model, config.t_j_invariants, config.extra_unknowns)
        self._paper = PiecewiseSolver(self.problem, config.segments_s, config.t0_s,
                                      config.max_condition, config.complete_linearization)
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
        """The paper solver's unknowns after its last solved segment, or None yet."""
        return self._paper.theta.copy() if self._paper.history else None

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
            raise ValueError(f"sample time {t[k]!r} is not the next sample time "
                             f"{expected[k]!r}; report a gap with push_gap()")
        d = differences(f)
        rates = np.concatenate(
            [vee(d / self.cfg.arms_m), self.model.q_skew_rates(d).reshape(len(f), -1)], axis=1)
        self._f.append(f)
        self._n += len(f)
        vals = self._integ.push_many(rates)
        if len(vals):
            self._y.append(vals)
            self._feed_paper(self._n_released, len(vals))
            self._n_released += len(vals)

    def push_gap(self, reason: str = "gap") -> None:
        """Report missing samples: closes the record (see the module docstring)."""
        if self._gap is None:
            self._gap = f"{reason} after sample {self._n}"
            self.gaps += 1

    def _feed_paper(self, start: int, count: int) -> None:
        if "paper" not in self.methods or self._paper.done:
            return
        k = np.arange(start, start + count)
        k = k[k % self.epoch_every == 0]
        if len(k):
            self._paper.add(self._epochs(k))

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
        d = differences(f[idx])
        m = self.model.n_params
        return Epochs(self.cfg.t0_s + idx * self.h, d / self.cfg.arms_m, y[idx, :3],
                      self.model.q_matrices(d), y[idx, 3:].reshape(len(idx), m, 3))

    # -- output ------------------------------------------------------------------------
    def result(self) -> NavResult:
        """Estimate from the samples so far (the whole record when called at its end).

        Raises
        ------
        ValueError
            If the record is too short for the configured phases.
        IllConditionedError, BranchError
            If every method refused (the reason of the first); a method that refuses
            while another estimates is listed in :attr:`NavResult.refused`.
        """
        s = half_width(self.cfg.quadrature_order)
        if self._n < 2 * s + 1:
            raise EstimationRefused(f"only {self._n} samples: too few to estimate anything")
        f, y = self._arrays()
        n = len(f)
        out: dict[str, MethodResult] = {}
        refused: dict[str, str] = {}
        first_error: EstimationRefused | None = None
        runners = {"paper": self._paper_method, "whole_record": self._whole_record,
                   "smoothed": lambda f, y: self._smoothed(f, y, out.get("whole_record"))}
        for name in self.methods:
            # One method's refusal (its system ill-conditioned or in a wrong minimum, or
            # its branch undecided) must not throw away another's estimate; only when all
            # refuse is it an error.
            try:
                out[name] = runners[name](f, y)
            except EstimationRefused as exc:
                refused[name] = str(exc).splitlines()[0]
                first_error = first_error or exc
        if not out:
            raise first_error
        health = {"samples": n, "gaps": self.gaps, "closed_by_gap": self._gap}
        # smoothed first: over seeds 0-9 of the 150 s scenario it beat whole_record on
        # every seed, in azimuth and vertical alike (tests/test_smoother.py)
        primary = next(m for m in ("smoothed", "whole_record", "paper") if m in out)
        return NavResult(self.cfg.t0_s + (n - 1) * self.h, n, out, health, primary,
                         self.cfg.t0_s, self.h, refused)

    def _fixed(self, ep: Epochs) -> MatchResult:
        rms = np.sqrt(np.mean(self.problem.residuals(ep, self.fixed_theta) ** 2, axis=0))
        return MatchResult(self.fixed_theta.copy(), self.problem.labels, float("nan"), rms,
                           3 * len(ep), "fixed", [self.fixed_theta.copy()])

    def _corrected(self, f: NDArray, y: NDArray, theta: NDArray, start: int = 0):
        idx = np.arange(start, len(f))
        ep = self._epochs(idx, f, y)
        dw0, c, _ = self.problem.split(theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        return ep, n_c, w_c

    def _psi(self, n_c: NDArray, w_c: NDArray) -> NDArray:
        q = integrate_attitude(vee(n_c), w_c[0], self.h, self.cfg.kinematics_order,
                               self.cfg.kinematics_variant)
        return Rotation.from_quat(q, scalar_first=True).as_matrix()

    def _branch(self, cand, f_mat, psi, f0, n_c) -> BranchDecision:
        prop = np.stack([f_mat, psi], axis=1)
        return resolve_branch(cand, prop, f0, n_c, hint=self.cfg.hint_mat_je)

    def _paper_method(self, f: NDArray, y: NDArray) -> MethodResult:
        n = len(f)
        est_end = int(round(self.cfg.estimation_s / self.h))
        ep_est = self._epochs(np.arange(0, min(est_end, n - 1) + 1, self.epoch_every), f, y)
        if self.fixed_theta is not None:
            match = self._fixed(ep_est)
        else:
            match = copy.deepcopy(self._paper).finish(ep_est)
        # t*: the last epoch of the estimation phase that is also a kinematics step end
        s_k = half_width(self.cfg.kinematics_order)
        step = np.lcm(self.epoch_every, 2 * s_k)
        i_star = (min(est_end, n - 1) // step) * step
        n_avg = int(round(self.cfg.averaging_s / self.h))
        if i_star + 2 * s_k >= n:
            raise EstimationRefused(f"the record ends at sample {n - 1}, before the attitude phase "
                             f"after t* (sample {i_star}): shorten estimation_s")
        ep, n_c, w_c = self._corrected(f, y, match.theta, i_star)
        psi = self._psi(n_c, w_c)
        t = ep.t
        rel = np.arange(0, min(n_avg, n - 1 - i_star) + 1, self.epoch_every)
        t_c = tensor_estimate(n_c[rel], w_c[rel])
        cand_t = branches(self.cfg.t_j, t_c)  # (k, 4, 3, 3) C(t_i)
        f_mat = earth_increment(t[rel], t[0], self.cfg.earth_rate)
        ft = np.swapaxes(f_mat, -1, -2)[:, None]
        pt = np.swapaxes(psi[rel], -1, -2)[:, None]
        cstar = ft @ cand_t @ pt  # C*_i candidates
        # align every epoch's (arbitrary) eigenvector signs with epoch 0's branches
        score = np.einsum("kbij,cij->kcb", cstar, cstar[0])
        pick = np.argmax(score, axis=2)  # (k, 4): epoch k's branch nearest ref branch c
        aligned = np.take_along_axis(cstar, pick[:, :, None, None], axis=1)
        cand = np.array([average_rotations(aligned[:, b]) for b in range(4)])
        br = self._branch(cand, f_mat, psi[rel], f[i_star + rel, 0], n_c[rel])
        c_star = cand[br.index]
        f_end = earth_increment(t[-1:], t[0], self.cfg.earth_rate)[0]
        epoch_c = np.take_along_axis(cand_t, pick[:, br.index][:, None, None, None], axis=1)[:, 0]
        coef = self.model.report(match.theta[3:3 + self.model.n_params])
        return MethodResult("paper", match, coef, f_end @ c_star @ psi[-1], float(t[0]), c_star,
                            br, t[rel], epoch_c, aligned[:, br.index],
                            np.linalg.eigvalsh(t_c))

    def _whole_record(self, f: NDArray, y: NDArray) -> MethodResult:
        n = len(f)
        ep_all = self._epochs(np.arange(n), f, y)
        if self.fixed_theta is not None:
            match = self._fixed(ep_all)
        else:
            match = solve_lsq(self.problem, ep_all, self.cfg.max_condition,
                              stages=self.cfg.segments_s, stage_step=self.epoch_every)
        dw0, c, _ = self.problem.split(match.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        psi = self._psi(n_c, w_c)
        t = ep_all.t
        t_c = tensor_estimate(n_c, w_c)
        f_mat = earth_increment(t, t[0], self.cfg.earth_rate)
        t_e_mean = np.mean(psi @ t_c @ np.swapaxes(psi, -1, -2), axis=0)
        t_j_mean = np.mean(np.swapaxes(f_mat, -1, -2) @ self.cfg.t_j @ f_mat, axis=0)
        cand = branches(t_j_mean, t_e_mean)
        sub = np.arange(0, n, self.epoch_every)
        br = self._branch(cand, f_mat[sub], psi[sub], f[sub, 0], n_c[sub])
        c_star = cand[br.index]
        return MethodResult("whole_record", match,
                            self.model.report(c), f_mat[-1] @ c_star @ psi[-1], float(t[0]),
                            c_star, br)

    def _smoothed(self, f: NDArray, y: NDArray, start: MethodResult | None) -> MethodResult:
        # Starts from the whole-record fit and its branch (computed here if not asked for).
        start = start if start is not None else self._whole_record(f, y)
        n = len(f)
        ep_all = self._epochs(np.arange(n), f, y)
        dw0, c, _ = self.problem.split(start.match.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        psi = self._psi(n_c, w_c)
        f_mat = earth_increment(ep_all.t, ep_all.t[0], self.cfg.earth_rate)
        try:
            sm = smooth(self.problem, ep_all, start.match.theta, start.mat_je_ref, psi,
                        np.swapaxes(f_mat, -1, -2) @ self.cfg.t_j @ f_mat,
                        self.cfg.quadrature_order, fixed_theta=self.fixed_theta is not None)
        except np.linalg.LinAlgError as exc:  # a singular block: refuse this method only
            raise IllConditionedError(f"smoothed fit: singular system ({exc})") from None
        if not sm.converged:
            raise ConvergenceError(f"smoothed fit did not converge in {sm.iterations} "
                                   "Gauss-Newton steps")
        dw0, c, _ = self.problem.split(sm.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        psi_end = self._psi(n_c, w_c)[-1]  # the walk's share of Psi is < 0.003" (smoother)
        ep_w = Epochs(ep_all.t, ep_all.n_star, ep_all.omega_star - sm.walk, ep_all.q, ep_all.r)
        nc = 3 + self.model.n_params
        sd = np.sqrt(np.diag(sm.cov)[:nc])
        cond = float("nan")  # of the constants' normal matrix (their unit-diagonal cov)
        if np.all(sd > 0):
            ev = np.linalg.eigvalsh(sm.cov[:nc, :nc] / np.outer(sd, sd))
            cond = float(np.sqrt(ev[-1] / ev[0]))
        rms = np.sqrt(np.mean(self.problem.residuals(ep_w, sm.theta) ** 2, axis=0))
        e1_rms, e1_white = fit_quality(self.problem, ep_w, sm.theta)
        match = MatchResult(sm.theta, self.problem.labels, cond, rms, 6 * n, "smoothed",
                            [start.match.theta, sm.theta], noise_ratio=e1_rms / e1_white)
        return MethodResult("smoothed", match, self.model.report(c),
                            f_mat[-1] @ sm.mat_ref @ psi_end, float(ep_all.t[0]), sm.mat_ref,
                            start.branch)


def estimate(config: NavConfig, t: ArrayLike, specific_force: ArrayLike,
             methods=METHODS) -> NavResult:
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
