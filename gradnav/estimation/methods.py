"""Estimation methods: the protocol, its context, the registry and two built-ins.

A method turns one record (the readings, the integrated omega* and r_j, what the
navigator is told) into a :class:`MethodResult`. Every method is a :class:`Method`
subclass registered in the entry-point group ``gradnav.methods`` (:data:`METHODS`);
:class:`gradnav.estimation.navigator.Navigator` makes one instance per navigator, feeds the online
ones as epochs become known, and at :meth:`~gradnav.estimation.navigator.Navigator.result` calls
:meth:`Method.estimate` in dependency order (:attr:`Method.requires`) with a
:class:`MethodContext`. A method that cannot estimate raises an
:class:`~gradnav.exceptions.EstimationRefused` (the others still report); the estimate
with the highest :attr:`Method.rank` becomes the navigator's primary one.

A user's package adds a method by declaring an entry point, without editing gradnav::

    [project.entry-points."gradnav.methods"]
    my_method = "my_package.module:MyMethod"

The built-ins:

``paper`` (:class:`Paper`)
    the paper's scheme (§4–§6): equations (4.2) every ``epoch_step_s`` over the
    estimation phase ``[t0, t0 + estimation_s]``, normal equations solved at each
    segment end with corrections applied to omega* and the readings; then at
    ``t* = t0 + estimation_s`` the attitude ``C(t_i) = V'W`` every epoch over
    ``averaging_s``, reduced to ``C*_i = F' C(t_i) Psi'`` and averaged.
``whole_record`` (:class:`WholeRecord`, beyond the paper)
    one nonlinear least-squares fit of (4.2) at every sample of the whole record;
    omega* re-integrated from the corrected prior with the corrected readings; then the
    tensors themselves are averaged in the frames of t0: ``mean Psi_i T_E,i Psi_i'`` and
    ``mean F_i' T_J F_i`` differ exactly by C*, whose V'W is taken once (no per-sample
    eigenvectors, so no bias from their nonlinearity, and every sample counts).
``smoothed`` (:class:`gradnav.estimation.smoother.Smoothed`, beyond the paper)
    from the whole-record fit, one MAP estimate of Delta omega0, c, the attitude C*
    and the random walk of omega* together.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.estimation.matching import (
    Epochs,
    MatchResult,
    PiecewiseSolver,
    Prior,
    Problem,
    chunks,
    solve_lsq,
    white_noise_rms,
)
from gradnav.estimation.navconfig import NavConfig
from gradnav.estimation.noise import (
    rate_noise_covariance,
    tensor_noise_covariance,
    walk_step_factor,
)
from gradnav.estimation.sigma import (
    UnexcitedError,
    anomaly_rotation_cov,
    attitude_budget,
    attitude_sigma,
    averaged_eigen_cov,
    averaged_eigen_sensitivity,
    data_information,
    poorly_observed,
    refuse_unexcited,
    residual_tensor_map,
    theta_cov,
    unexcited_budget,
)
from gradnav.exceptions import EstimationRefused, IllConditionedError, InputError
from gradnav.model.errormodels import ErrorModel, corrected
from gradnav.model.kinematics import integrate_attitude
from gradnav.model.orientation import (
    BranchDecision,
    average_rotations,
    branches,
    earth_increment,
    resolve_branch,
)
from gradnav.model.quadrature import half_width
from gradnav.model.tensor import TRIU, differences, tensor_estimate, vee
from gradnav.registry import Registry


@dataclass
class MethodResult:
    """One method's estimate.

    Attributes
    ----------
    name : str
        The method's registered name.
    match : MatchResult
        Delta omega0, coefficients, condition number.
    coefficients : dict
        The error model's report of c (e.g. ``{"rho": (3,)}`` m or ``{"bias": (4, 3)}``
        m/s^2).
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
    sigma : dict or None
        1 sigma of the estimate (:func:`method_sigma`): ``vertical_arcsec``,
        ``azimuth_arcmin``, ``delta_omega0`` (3,) s^-1 and the coefficients as keyed in
        the error model's errors.
    cov_theta : ndarray, shape (p, p), or None
        Posterior covariance of theta (what a later part of the record starts from).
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
    sigma: dict | None = None
    cov_theta: NDArray[np.float64] | None = None

    @property
    def delta_omega0(self) -> NDArray[np.float64]:
        """Estimated Delta omega0, s^-1."""
        return self.match.theta[:3]


def make_epochs(cfg: NavConfig, model: ErrorModel, f: NDArray, y: NDArray,
                idx: NDArray, start: int = 0) -> Epochs:
    """The matching epochs at rows ``idx`` of a record whose row 0 is sample ``start``.

    Parameters
    ----------
    cfg : NavConfig
        What the navigator is told.
    model : ErrorModel
        The error model (its Q_j).
    f : ndarray, shape (n, 4, 3)
        Readings, m/s^2.
    y : ndarray, shape (n, 3 + 3 m)
        Integrated omega* (s^-1) and r_j, per sample.
    idx : ndarray of int, shape (k,)
        Rows.
    start : int
        The sample index of row 0 (``t = t0 + (start + idx) h``).
    """
    d = differences(f[idx])
    m = model.n_params
    return Epochs(cfg.t0_s + (start + idx) * cfg.sample_step_s, d / cfg.arms_m, y[idx, :3],
                  model.q_from_readings(f[idx]), y[idx, 3:].reshape(len(idx), m, 3))


def method_sigma(cfg: NavConfig, model: ErrorModel, theta: NDArray, cov_th: NDArray,
                 mat_ref: NDArray, cov_body: NDArray, t_ref: float, t_end: float,
                 hidden_u: bool = True, t_anomaly: float | None = None) -> dict:
    """The JSON ``sigma`` of an estimate whose attitude is ``C(t_end) = F C* Psi``.

    Parameters
    ----------
    cfg : NavConfig
        What the navigator is told.
    model : ErrorModel
        The error model whose coefficients' sigma is reported.
    theta, cov_th : ndarray
        The unknowns (p,) and their covariance (p, p).
    mat_ref, cov_body : ndarray
        C* = C(t_ref) and the covariance (3, 3) of its error rotation in body axes, rad.
    t_ref, t_end : float
        Time of C* and of the attitude reported, s.
    hidden_u : bool
        Add the turn of T_J's eigenframe by an anomaly of ``anomaly_sigma`` when U is
        not known (False where the method estimated U itself).
    t_anomaly : float, optional
        When the matched tensors are, on average, s (default ``t_ref``). A hidden U is
        fixed in J, so it turns the attitude matched at time t about J(t)'s axes: the
        attitude propagated to ``t_end`` carries that turn rotated by the Earth's turn
        of J since then (over a 60 s record 15' of J turn 4 deg of azimuth error by
        70" toward the east, which the vertical's covariance must say).
    """
    f_end = earth_increment(np.array([t_end]), t_ref, cfg.earth_rate)[0]
    a = f_end @ mat_ref  # body axes at t_ref to ENU at t_end
    cov_j = a @ cov_body @ a.T
    if hidden_u and cfg.U is None and cfg.anomaly_sigma > 0:
        t_u = t_ref if t_anomaly is None else t_anomaly
        f_u = earth_increment(np.array([t_end]), t_u, cfg.earth_rate)[0]
        cov_j = cov_j + f_u @ anomaly_rotation_cov(cfg.t_j, cfg.anomaly_sigma) @ f_u.T
    m = model.n_params
    out: dict = attitude_sigma(cov_j)
    out["delta_omega0"] = np.sqrt(np.maximum(np.diag(cov_th)[:3], 0.0))
    out.update(model.sigma(theta[3:3 + m], cov_th[3:3 + m, 3:3 + m]))
    return out


def tensor_jacobian6(problem: Problem, ep: Epochs, w_c: NDArray) -> NDArray[np.float64]:
    """dT_c/dtheta on the six TRIU components, shape (k, 6, n_unknowns) (k2, k3: zero).

    :meth:`gradnav.estimation.matching.Problem.tensor_jacobian` a block of epochs at a time
    (:func:`gradnav.estimation.matching.chunks`): its (k, 3 + m, 3, 3) never exists whole.
    """
    out = np.zeros((len(ep), 6, problem.n_unknowns))
    for sl in chunks(len(ep)):
        dt = problem.tensor_jacobian(ep.select(sl), w_c[sl])
        out[sl, :, :dt.shape[1]] = np.swapaxes(dt[:, :, TRIU[0], TRIU[1]], 1, 2)
    return out


@dataclass
class MethodContext:
    """What a method estimates from, with the helpers the built-ins share.

    Attributes
    ----------
    cfg : NavConfig
        What the navigator is told.
    problem : Problem
        The matching problem (its ``model`` is the error model).
    f : ndarray, shape (n, 4, 3)
        Every reading of the record, m/s^2.
    y : ndarray, shape (n, 3 + 3 m)
        omega* integrated from the prior (s^-1) and the r_j (3 per coefficient), per sample.
    fixed_theta : ndarray or None
        When given, the unknowns to use instead of matching (``Navigator(fixed_theta=)``).
    results : dict of MethodResult
        The estimates made so far, among them every method in :attr:`Method.requires`.
    present : ndarray of bool, shape (n,), optional
        Samples measured (False where lost, flagged or frozen: there ``f`` is bridged,
        :mod:`gradnav.estimation.navigator`); no matching equation may use a sample that is not.
        All present if omitted.
    bridges : list of Bridge
        How each gap was bridged (:class:`gradnav.model.quadrature.Bridge`), rows
        relative to ``start``.
    start : int
        The sample index of row 0: the record is one part of a timeline
        (:mod:`gradnav.estimation.timeline`), which a split may have begun.
    fed : bool
        Whether the online methods were fed this part's epochs (:meth:`Method.feed`):
        the navigator feeds the part that begins at sample 0.
    priors : dict of Prior
        Per method, what the parts before this one told of theta (what stays constant
        across a split; :class:`gradnav.estimation.matching.Prior`).
    """

    cfg: NavConfig
    problem: Problem
    f: NDArray[np.float64]
    y: NDArray[np.float64]
    fixed_theta: NDArray[np.float64] | None = None
    results: dict[str, MethodResult] = field(default_factory=dict)
    present: NDArray[np.bool_] | None = None
    bridges: list = field(default_factory=list)
    start: int = 0
    fed: bool = True
    priors: dict[str, Prior] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.present is None:
            self.present = np.ones(len(self.f), dtype=bool)

    @property
    def t_start(self) -> float:
        """Time of row 0, s."""
        return self.cfg.t0_s + self.start * self.h

    @property
    def t_end(self) -> float:
        """Time of the last row, s."""
        return self.cfg.t0_s + (self.start + self.n - 1) * self.h

    def measured(self, idx: NDArray) -> NDArray[np.intp]:
        """The indices among ``idx`` whose samples are present (:attr:`present`)."""
        idx = np.asarray(idx)
        return idx[self.present[idx]]

    @property
    def model(self) -> ErrorModel:
        """The error model."""
        return self.problem.model

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.f)

    @property
    def h(self) -> float:
        """Sample step, s."""
        return self.cfg.sample_step_s

    @property
    def epoch_every(self) -> int:
        """Samples per epoch step (``epoch_step_s / sample_step_s``)."""
        return int(round(self.cfg.epoch_step_s / self.h))

    def epochs(self, idx: NDArray) -> Epochs:
        """The matching epochs at rows ``idx`` (k,)."""
        return make_epochs(self.cfg, self.model, self.f, self.y, np.asarray(idx), self.start)

    def fixed(self, ep: Epochs) -> MatchResult:
        """A :class:`MatchResult` holding :attr:`fixed_theta` (no matching)."""
        rms = np.sqrt(np.mean(self.problem.residuals(ep, self.fixed_theta) ** 2, axis=0))
        return MatchResult(self.fixed_theta.copy(), self.problem.labels, float("nan"), rms,
                           3 * len(ep), "fixed", [self.fixed_theta.copy()])

    def corrected(self, theta: NDArray, start: int = 0) -> tuple[Epochs, NDArray, NDArray]:
        """Epochs from sample ``start`` on, with N (k, 3, 3) s^-2 and omega (k, 3) s^-1.

        Both corrected for the unknowns ``theta`` (exactly, :func:`corrected`).
        """
        ep = self.epochs(np.arange(start, self.n))
        dw0, c, _ = self.problem.split(theta)
        n_c, w_c = corrected(ep.n_star, ep.omega_star, ep.q, ep.r, dw0, c)
        return ep, n_c, w_c

    def psi(self, n_c: NDArray, w_c: NDArray) -> NDArray[np.float64]:
        """Body attitude increments Psi(t_k, t_start) (k, 3, 3).

        Integrated from the corrected N and omega of consecutive samples.
        """
        q = integrate_attitude(vee(n_c), w_c[0], self.h, self.cfg.kinematics_order,
                               self.cfg.kinematics_variant)
        return Rotation.from_quat(q, scalar_first=True).as_matrix()

    def noise(self, theta: NDArray, ep: Epochs | None = None) -> tuple[float, NDArray, NDArray]:
        """Reading noise (m/s^2), a tensor's noise cov (6, 6) and the walk's step cov (3, 3).

        The noise from the white part of the Laplace residual at ``theta``
        (``var e1 = 2 sigma^2 sum 1/rho^2``) over every sample (``ep``: their epochs,
        if the caller has them), the rest from it and the arms (:mod:`gradnav.estimation.noise`);
        the walk's step is one sample's.
        """
        if ep is None:
            ep = self.epochs(np.arange(self.n))
        arms = self.model.effective_arms(self.problem.split(theta)[1])
        if not np.all(np.isfinite(arms) & (arms > 0)):  # a fit the record does not support
            raise IllConditionedError(
                "the fitted arm lengths " + ", ".join(f"{a:.3g}" for a in arms)
                + " m are not positive lengths: the record does not determine them")
        e1 = self.problem.residuals(ep, theta)[:, 0]
        sigma = white_noise_rms(e1) / np.sqrt(2.0 * np.sum(1.0 / arms**2))
        q = (rate_noise_covariance(arms, sigma) * self.h**2
             * walk_step_factor(self.cfg.quadrature_order))
        return float(sigma), tensor_noise_covariance(arms, sigma), q

    def sigma(self, theta: NDArray, cov_th: NDArray, mat_ref: NDArray, cov_body: NDArray,
              t_ref: float, hidden_u: bool = True, t_anomaly: float | None = None) -> dict:
        """The JSON ``sigma`` of an estimate (module :mod:`gradnav.estimation.sigma`).

        Parameters
        ----------
        theta, cov_th : ndarray
            The unknowns (p,) and their covariance (p, p).
        mat_ref, cov_body : ndarray
            C* = C(t_ref) and the covariance (3, 3) of its error rotation in body axes, rad.
        t_ref : float
            Time of C*, s.
        hidden_u : bool
            Add the turn of T_J's eigenframe by an anomaly of ``anomaly_sigma`` when U is
            not known (False where the method estimated U itself).
        t_anomaly : float, optional
            When the matched tensors are on average (:func:`method_sigma`); default the
            middle of the record.
        """
        t_u = 0.5 * (self.t_start + self.t_end) if t_anomaly is None else t_anomaly
        return method_sigma(self.cfg, self.model, theta, cov_th, mat_ref, cov_body, t_ref,
                            self.t_end, hidden_u, t_u)

    def end_axes(self, mat_ref: NDArray, t_ref: float) -> NDArray[np.float64]:
        """Body axes at ``t_ref`` (C* = ``mat_ref``) to ENU at the last sample, (3, 3)."""
        return earth_increment(np.array([self.t_end]), t_ref, self.cfg.earth_rate)[0] @ mat_ref

    def earth(self, t: NDArray) -> NDArray[np.float64]:
        """Earth-rotation increments F(t_k, t_0) (k, 3, 3) since ``t[0]``."""
        return earth_increment(t, t[0], self.cfg.earth_rate)

    def branch(self, cand: NDArray, f_mat: NDArray, psi: NDArray, f0: NDArray,
               n_c: NDArray) -> BranchDecision:
        """Choose among four C* candidates (4, 3, 3), ``C(t_i) = F_i C* Psi_i``.

        :func:`gradnav.model.orientation.resolve_branch`, the configured hint first.
        """
        prop = np.stack([f_mat, psi], axis=1)
        return resolve_branch(cand, prop, f0, n_c, hint=self.cfg.hint_mat_je)


class Method:
    """An estimation method: the protocol every registered method implements.

    The navigator makes one instance per navigator, ``Method(cfg, problem)``.

    Attributes
    ----------
    name : str
        The registered name.
    title : str
        One line for tables (``testbed hil``).
    rank : int
        Preference as the primary estimate: the highest-ranked method that estimated
        fills the top-level fields of the results.
    requires : tuple of str
        Methods whose results :meth:`estimate` starts from (``context.results``);
        computed first, and if one refuses this method refuses too.
    default : bool
        Computed when no methods are named (the built-ins).
    """

    name: ClassVar[str]
    title: ClassVar[str] = ""
    rank: ClassVar[int] = 0
    requires: ClassVar[tuple[str, ...]] = ()
    default: ClassVar[bool] = False

    def __init__(self, cfg: NavConfig, problem: Problem) -> None:
        self.cfg, self.problem = cfg, problem

    def wants_epochs(self) -> bool:
        """Whether :meth:`feed` still wants the epochs as they become known (online)."""
        return False

    def feed(self, epochs: Epochs) -> None:
        """New epochs (every ``epoch_step_s``), in time order, while :meth:`wants_epochs`."""

    @property
    def latest_theta(self) -> NDArray[np.float64] | None:
        """The unknowns estimated online so far, or None."""
        return None

    def estimate(self, context: MethodContext) -> MethodResult:
        """Estimate from the record of ``context``.

        Raises
        ------
        EstimationRefused
            When this method cannot estimate from this record (the others still do).
        """
        raise NotImplementedError


METHODS: Registry[type[Method]] = Registry("gradnav.methods", "estimation method")
"""The estimation methods, by name: :class:`Method` subclasses (entry points)."""


def default_methods() -> tuple[str, ...]:
    """Names of the methods computed when none are named (:attr:`Method.default`).

    In ascending :attr:`Method.rank`, the primary last.
    """
    out = []
    for name in METHODS.names():
        try:
            cls = METHODS.get(name)
        except InputError:  # a third party's broken entry is not a default one
            continue
        if cls.default:
            out.append(cls)
    return tuple(cls.name for cls in sorted(out, key=lambda cls: cls.rank))


def resolve(names: Iterable[str]) -> list[type[Method]]:
    """The method classes for ``names`` and what they require, in dependency order.

    Raises
    ------
    UnknownNameError
        For a name no method is registered as.
    InputError
        For no names, or methods that require each other.
    """
    names = list(names)
    if not names:
        raise InputError("no estimation method given: registered are "
                         + ", ".join(METHODS.names()))
    order: list[type[Method]] = []
    visiting: list[str] = []

    def visit(name: str) -> None:
        if any(m.name == name for m in order):
            return
        if name in visiting:
            raise InputError("estimation methods require each other: "
                             + " -> ".join([*visiting, name]))
        cls = METHODS.get(name)
        visiting.append(name)
        for req in cls.requires:
            visit(req)
        visiting.pop()
        order.append(cls)

    for name in names:
        visit(name)
    return order


# -- the built-ins ------------------------------------------------------------------------


class Paper(Method):
    """The paper's piecewise scheme and epoch-averaged attitude (module docstring)."""

    name = "paper"
    title = "paper's method (§4–§6)"
    rank = 10
    default = True

    def __init__(self, cfg: NavConfig, problem: Problem) -> None:
        super().__init__(cfg, problem)
        self._solver = self._new_solver(cfg.t0_s)

    def _new_solver(self, t0: float) -> PiecewiseSolver:
        cfg = self.cfg
        return PiecewiseSolver(self.problem, cfg.segments_s, t0, cfg.max_condition,
                               cfg.complete_linearization, accumulate=cfg.accumulate_segments)

    def wants_epochs(self) -> bool:
        """Until the last segment of the estimation phase is solved."""
        return not self._solver.done

    def feed(self, epochs: Epochs) -> None:
        """Online: the segment solver sees each epoch as it comes."""
        self._solver.add(epochs)

    @property
    def latest_theta(self) -> NDArray[np.float64] | None:
        """The unknowns after the last solved segment, or None yet."""
        return self._solver.theta.copy() if self._solver.history else None

    def estimate(self, context: MethodContext) -> MethodResult:
        """Finish the piecewise solution, then average C*_i over ``averaging_s`` after t*."""
        cx, cfg = context, self.cfg
        n, every = cx.n, cx.epoch_every
        est_end = int(round(cfg.estimation_s / cx.h))
        # epochs that fall in a gap are skipped
        ep_est = cx.epochs(cx.measured(np.arange(0, min(est_end, n - 1) + 1, every)))
        if cx.fixed_theta is not None:
            match = cx.fixed(ep_est)
        else:
            if cx.fed:  # fed online as the epochs came
                solver = copy.deepcopy(self._solver)
            else:  # a part a split began: the paper's phases from its start
                solver = self._new_solver(cx.t_start)
                solver.add(ep_est)
            try:
                match = solver.finish(ep_est)
            except IllConditionedError as exc:
                if (type(exc) is not IllConditionedError  # not converged, too short: other
                        or "condition number" not in str(exc)):  # causes
                    raise
                raise self._unexcited(cx, ep_est, exc) from None
        # t*: the last epoch of the estimation phase that is also a kinematics step end
        s_k = half_width(cfg.kinematics_order)
        step = np.lcm(every, 2 * s_k)
        i_star = (min(est_end, n - 1) // step) * step
        n_avg = int(round(cfg.averaging_s / cx.h))
        if i_star + 2 * s_k >= n:
            raise EstimationRefused(f"the record ends at sample {cx.start + n - 1}, before the "
                                    f"attitude phase after t* (sample {cx.start + i_star}): "
                                    "shorten estimation_s")
        ep, n_c, w_c = cx.corrected(match.theta, i_star)
        psi = cx.psi(n_c, w_c)
        t = ep.t
        rel = np.arange(0, min(n_avg, n - 1 - i_star) + 1, every)
        rel = rel[cx.present[i_star + rel]]
        if not len(rel):
            raise EstimationRefused(f"every epoch of the attitude phase after t* (sample "
                                    f"{cx.start + i_star}) is missing")
        t_c = tensor_estimate(n_c[rel], w_c[rel])
        cand_t = branches(cfg.t_j, t_c)  # (k, 4, 3, 3) C(t_i)
        f_mat = cx.earth(t[rel])
        ft = np.swapaxes(f_mat, -1, -2)[:, None]
        pt = np.swapaxes(psi[rel], -1, -2)[:, None]
        cstar = ft @ cand_t @ pt  # C*_i candidates
        # align every epoch's (arbitrary) eigenvector signs with epoch 0's branches
        score = np.einsum("kbij,cij->kcb", cstar, cstar[0])
        pick = np.argmax(score, axis=2)  # (k, 4): epoch k's branch nearest ref branch c
        aligned = np.take_along_axis(cstar, pick[:, :, None, None], axis=1)
        cand = np.array([average_rotations(aligned[:, b]) for b in range(4)])
        br = cx.branch(cand, f_mat, psi[rel], cx.f[i_star + rel, 0], n_c[rel])
        c_star = cand[br.index]
        f_end = earth_increment(t[-1:], t[0], cfg.earth_rate)[0]
        epoch_c = np.take_along_axis(cand_t, pick[:, br.index][:, None, None, None], axis=1)[:, 0]
        coef = cx.model.report(self.problem.split(match.theta)[1])
        sig = self._sigma(cx, match, ep_est, ep.select(rel), t_c, w_c[rel], psi[rel],
                          i_star, c_star)
        return MethodResult(self.name, match, coef, f_end @ c_star @ psi[-1], float(t[0]),
                            c_star, br, t[rel], epoch_c, aligned[:, br.index],
                            np.linalg.eigvalsh(t_c), sig, sig.pop("cov_theta"))

    def _unexcited(self, cx: MethodContext, ep: Epochs,
                   exc: IllConditionedError) -> IllConditionedError:
        """The refusal naming the combinations the motion does not excite, if any.

        The segments are solved without the error model's budget, so where a model has
        one and a combination is unexcited (:func:`poorly_observed` over the estimation
        phase, at the last solved segment's unknowns) the refusal names it.
        """
        prob = self.problem
        if not np.any(prob.prior_precision > 0):
            return exc
        theta = self._solver.theta if cx.fed else np.zeros(prob.n_unknowns)
        _, sigma6, q = cx.noise(theta, ep)
        info = data_information(prob.jacobian(ep, theta),
                                residual_tensor_map(prob.tensor(ep, theta)[0], prob.norm),
                                sigma6, q * cx.epoch_every)
        weak = poorly_observed(info, prob.labels, prob.tolerance)
        if not weak:
            return exc
        return UnexcitedError(f"{exc}: the motion does not excite {len(weak)} coefficient "
                              f"combination(s), worst [{weak[0]['combination']}], which "
                              "the paper's segments solve without the error budget", weak)

    def _sigma(self, cx: MethodContext, match: MatchResult, ep_est: Epochs, ep_avg: Epochs,
               t_c: NDArray, w_c: NDArray, psi: NDArray, i_star: int,
               c_star: NDArray) -> dict:
        """The sandwich of theta over the last segment; the average of the epochs' V'W."""
        prob = self.problem
        _, sigma6, q = cx.noise(match.theta)
        ends = self.cfg.t0_s + np.asarray(self.cfg.segments_s)
        before = ends[ends < ep_est.t[-1] - 1e-9]
        last = ep_est.select(ep_est.t > (before[-1] if len(before) else -np.inf))
        t_last = prob.tensor(last, match.theta)[0]
        cov_th = theta_cov(prob.jacobian(last, match.theta),
                           residual_tensor_map(t_last, prob.norm), sigma6,
                           q * cx.epoch_every, prob.prior_precision)
        lam, vec = np.linalg.eigh(t_c)
        dt6 = tensor_jacobian6(prob, ep_avg, w_c)
        cov_b = averaged_eigen_cov(np.swapaxes(vec, -1, -2), lam.mean(axis=0), psi @ vec,
                                   dt6, cov_th, sigma6, q * cx.epoch_every, q * i_star)
        sig = cx.sigma(match.theta, cov_th, c_star, cov_b, float(ep_avg.t[0]),
                       t_anomaly=float(np.mean(ep_avg.t)))
        sig["cov_theta"] = cov_th
        return sig


class WholeRecord(Method):
    """One least-squares fit of every sample, V'W of the averaged tensors (docstring)."""

    name = "whole_record"
    title = "whole record (V'W of averaged tensors)"
    rank = 20
    default = True

    def estimate(self, context: MethodContext) -> MethodResult:
        """Fit (4.2) at every sample in stages, then one V'W of the averaged tensors."""
        cx, cfg = context, self.cfg
        ep_all = cx.epochs(np.arange(cx.n))
        used = cx.present  # the equations at missing samples are absent
        ep_fit = ep_all if np.all(used) else ep_all.select(used)  # (a copy only if needed)
        prior = cx.priors.get(self.name)
        if cx.fixed_theta is not None:
            match = cx.fixed(ep_fit)
        else:
            match = solve_lsq(self.problem, ep_fit, cfg.max_condition,
                              stages=cfg.segments_s, stage_step=cx.epoch_every, prior=prior)
        dw0, c, _ = self.problem.split(match.theta)
        n_c, w_c = corrected(ep_all.n_star, ep_all.omega_star, ep_all.q, ep_all.r, dw0, c)
        psi = cx.psi(n_c, w_c)
        t_c = tensor_estimate(n_c, w_c)
        f_mat = cx.earth(ep_all.t)
        t_ref = float(ep_all.t[0])
        t_e_mean = np.mean((psi @ t_c @ np.swapaxes(psi, -1, -2))[used], axis=0)
        t_j_mean = np.mean((np.swapaxes(f_mat, -1, -2) @ cfg.t_j @ f_mat)[used], axis=0)
        cand = branches(t_j_mean, t_e_mean)
        # sigma: theta from the fit's sandwich, C* from the averaged tensor's eigenframe;
        # first, as an unexcited combination makes the branch rule fail too, so the
        # refusal names the cause. Each per-sample array is dropped once used (1 h: 26 MB
        # per 3x3).
        lam, vec = np.linalg.eigh(t_e_mean)
        rot = vec.T @ psi
        _, sigma6, q = cx.noise(match.theta, ep_all)
        dt6 = tensor_jacobian6(self.problem, ep_all, w_c)
        jac = self.problem.jacobian(ep_all, match.theta)
        del ep_all, ep_fit, w_c
        g = residual_tensor_map(t_c, self.problem.norm)
        del t_c
        # what is known besides the data: the error budget, or what the parts before a
        # split told (then also the yardstick of what this part leaves unexcited)
        tol, pp = self.problem.tolerance, self.problem.prior_precision
        if prior is not None:
            tol = np.where(np.diag(prior.info) > 0, prior.sd, tol)
            pp = 1.0 / tol**2
        cov_th = theta_cov(jac, g, sigma6, q, self.problem.prior_precision if prior is None
                           else prior.info)
        info = data_information(jac, g, sigma6, q)
        del jac, g
        to_body = np.broadcast_to(vec, (cx.n, 3, 3))
        # the branches differ by half turns about T's eigenaxes: the tilt and the azimuth
        # of an error rotation are the same on each (to the eigenaxes' tilt)
        sens = cx.end_axes(cand[0], t_ref) @ averaged_eigen_sensitivity(rot, lam, to_body,
                                                                         dt6)
        weak = poorly_observed(info, self.problem.labels, tol, sensitivity=sens)
        pp = pp.copy()
        m = cx.model.n_params
        pp[3:3 + m][~cx.model.budget_scaled] = 0.0  # what a calibration does not scale
        budget = (unexcited_budget(weak) if cx.model.measured_prior
                  else attitude_budget(pp, sens))
        # as nav.toml's budget_scale: a factor on the model's own budget, not the current
        budget["budget_scale_needed"] *= cx.model.budget_scale
        refuse_unexcited(weak, budget, "whole record")
        sub = cx.measured(np.arange(0, cx.n, cx.epoch_every))
        br = cx.branch(cand, f_mat[sub], psi[sub], cx.f[sub, 0], n_c[sub])
        c_star = cand[br.index]
        mat_end = f_mat[-1] @ c_star @ psi[-1]
        del n_c, f_mat, psi
        cov_b = averaged_eigen_cov(rot, lam, to_body, dt6, cov_th, sigma6, q)
        sig = cx.sigma(match.theta, cov_th, c_star, cov_b, t_ref)
        sig["poorly_observed"] = weak
        sig["budget_scale_needed"] = budget["budget_scale_needed"]
        return MethodResult(self.name, match, cx.model.report(c), mat_end, t_ref, c_star, br,
                            sigma=sig, cov_theta=cov_th)


def primary(results: Sequence[str]) -> str:
    """The highest-ranked of the named methods (:attr:`Method.rank`)."""
    return max(results, key=lambda name: METHODS.get(name).rank)
