"""Linear error models of the newtonmeter differences (paper (3.1)–(3.5), (7.2)).

A model says how small constant coefficients c_j enter the measured N*:
``N* = N + sum_j Q_j(t) c_j`` with N the error-free matrix of (3.1). Both models here
are *exactly* linear in c, because Q_j is built from the raw readings:

arm lengths (paper §7)
    The estimator divides a_i - a_0 by rho_i* instead of rho_i. With
    ``d_i = 1/rho_i - 1/rho_i*``, ``N = D diag(1/rho*) + D diag(d)`` exactly, where
    ``D = [a1 - a0, a2 - a0, a3 - a0]``; so ``Q_i = -D e_i e_i'`` (column i of D,
    negated) and ``c_i = d_i``.
constant biases
    a_k = a_k(true) + b_k, k = 0..3, so ``N* = N + B`` with
    ``B[:, i] = (b_{i+1} - b_0) / rho_i*``: ``Q_(3i+m) = e_m e_i'``. Only the bias
    *differences* enter N; a common bias of all four newtonmeters is unobservable
    here, and the reported ``bias`` (4, 3) has ``b_0 = 0`` by convention.

Each model is an :class:`ErrorModel` subclass registered in the entry-point group
``gradnav.error_models`` (:data:`ERROR_MODELS`); ``nav.toml``'s ``[estimate] error_model``
names one, and a user's package adds its own without editing gradnav.

Derived consequences (tests/test_errormodels.py checks them against the exact map):

- (3.2)–(3.3): ``omega* = omega + Delta omega0 + sum_j r_j c_j`` with
  ``r_j(t) = int_{t0}^t vee(Q_j) dt`` (``Phi(r_j) = R_j = 1/2 int (Q_j - Q_j') dt``).
- (3.4)–(3.5): with ``X = Phi(Delta omega0) + sum_j R_j c_j`` the error of T_E* is
  ``dT = Phi(omega*) X + X Phi(omega*) - X^2 - sum_j sym(Q_j) c_j`` *exactly*, so the
  first-order form is (3.5) with ``P_j = -sym(Q_j) + Phi(omega*) R_j + R_j Phi(omega*)``.
  The OCR's minus before ``R_j Phi(omega*)`` would make dT non-symmetric.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.exceptions import InputError
from gradnav.model.tensor import check_arms, differences, skew, sym, vee
from gradnav.registry import Registry


class ErrorModel:
    """An error model ``N* = N + sum_j Q_j c_j``: the protocol every model implements.

    A model is a class registered in the entry-point group ``gradnav.error_models``
    (:data:`ERROR_MODELS`) under its :attr:`name`; the navigator makes one instance per
    configuration, ``Model(arms)``, and never asks which model it has. A subclass sets
    the class attributes and implements :meth:`q_matrices`, :meth:`truth`,
    :meth:`report` and :meth:`errors`; the rest has defaults.

    Parameters
    ----------
    arms : array_like, shape (3,)
        rho*, the arm lengths the estimator is told, m.

    Attributes
    ----------
    name : str
        The registered name (``[estimate] error_model`` of ``nav.toml``).
    n_params : int
        Number of coefficients c_j.
    scale : float
        Typical size of a coefficient, used to scale the unknowns (unit of c).
    symbol, unit : str
        Symbol and unit of the physical errors of :meth:`coefficient_errors`, for plots.
    paper_figure : str or None
        Key of the paper's accuracy figure for these coefficients (``testbed.hil.loop``), or
        None when the paper gives none.
    arms : ndarray, shape (3,)
        rho*, m.
    """

    name: ClassVar[str]
    n_params: ClassVar[int]
    scale: ClassVar[float]
    symbol: ClassVar[str] = "c"
    unit: ClassVar[str] = ""
    paper_figure: ClassVar[str | None] = None
    budget_scale: float = 1.0
    """The budget as a multiple of the model's own (``[estimate] budget_scale``): a model
    with a budget scales :attr:`tolerance` where :attr:`budget_scaled` by it."""
    measured_prior: ClassVar[bool] = False
    """Whether the prior is a measurement of these coefficients (a calibration: its mean
    is where the fits start), not a budget around zero: the fits' linear range is then
    judged on what the motion leaves unexcited alone
    (:func:`gradnav.estimation.sigma.unexcited_budget`)."""

    def __init__(self, arms: ArrayLike) -> None:
        self.arms = check_arms(arms)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(arms={self.arms.tolist()})"

    @property
    def labels(self) -> list[str]:
        """Names of the coefficients, for reports (default ``c1 .. cm``)."""
        return [f"c{j + 1}" for j in range(self.n_params)]

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """Q_j(t) from the raw differences.

        Parameters
        ----------
        d : array_like, shape (n, 3, 3)
            D = [a1 - a0, a2 - a0, a3 - a0], m/s^2.

        Returns
        -------
        ndarray, shape (n, m, 3, 3)
            Q_j in s^-2 per unit c_j.
        """
        raise NotImplementedError

    def q_skew_rates(self, d: ArrayLike) -> NDArray[np.float64]:
        """vee(Q_j), whose integral is r_j = vee(R_j) of (3.3); shape (n, m, 3)."""
        return vee(self.q_matrices(d))

    def q_from_readings(self, f: ArrayLike) -> NDArray[np.float64]:
        """Q_j(t) from the raw readings (n, 4, 3) m/s^2; shape (n, m, 3, 3).

        What the navigator calls. Default :meth:`q_matrices` of the differences; a model
        whose Q_j needs newtonmeter 0's own reading (a calibration map) overrides this.
        """
        return self.q_matrices(differences(f))

    def correct(self, f: ArrayLike) -> NDArray[np.float64]:
        """Readings (n, 4, 3) m/s^2 corrected by what the model already knows.

        Identity here; a calibrated model (:class:`Calibrated`) removes its calibration's
        share of the errors, as an instrument's calibration is applied to its outputs.
        The navigators call it on every reading they are given (after their check for a
        frozen newtonmeter, which needs the raw readings).
        """
        return np.asarray(f, dtype=float)

    @property
    def tolerance(self) -> NDArray[np.float64]:
        """A priori size (1 sigma) of every coefficient, c units (m,): the error budget.

        Infinite (no prior) by default. A finite value is a Gaussian prior on c_j: the
        fits then stay determined where the motion excites a combination poorly, and
        that combination's sigma is its tolerance
        (:func:`gradnav.estimation.matching.observability`).
        """
        return np.full(self.n_params, np.inf)

    @property
    def budget_scaled(self) -> NDArray[np.bool_]:
        """Which coefficients a better calibration's budget scales (m,) (every budgeted one).

        The coefficients whose budget alone must keep the attitude in the fits' linear
        range (:func:`gradnav.estimation.sigma.attitude_budget`).
        """
        return np.isfinite(self.tolerance)

    def truth(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        """The true coefficients c from the world's truth (``truth.npz`` as a mapping).

        Returns
        -------
        ndarray, shape (m,)

        Raises
        ------
        ValueError
            If the truth lacks what the model needs, or has the wrong shape.
        """
        raise NotImplementedError

    def report(self, c: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Physical values of the coefficients c (m,), keyed as in the JSON results."""
        raise NotImplementedError

    def errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> dict[str, NDArray]:
        """Errors of the physical values of c against the truth, keyed for the JSON."""
        raise NotImplementedError

    def coefficient_errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> NDArray:
        """The observable physical errors of c, flat (k,), in :attr:`unit`.

        Default: every value of :meth:`errors`, flattened.
        """
        return np.concatenate([np.ravel(v) for v in self.errors(c, truth).values()])

    def sigma(self, c: ArrayLike, cov: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """1 sigma of the physical values, keyed and shaped as :meth:`errors`.

        Default: :meth:`report`'s derivative at c (central differences at 1e-3 of
        :attr:`scale`) carried through the covariance of c (m, m); the keys of
        :meth:`errors` in order.
        """
        c, cov = np.asarray(c, dtype=float), np.asarray(cov, dtype=float)
        base = self.report(c)
        jac = {k: np.zeros((np.size(v), self.n_params)) for k, v in base.items()}
        step = 1e-3 * self.scale
        for j in range(self.n_params):
            e = np.zeros(self.n_params)
            e[j] = step
            hi, lo = self.report(c + e), self.report(c - e)
            for k in base:
                jac[k][:, j] = (np.ravel(hi[k]) - np.ravel(lo[k])) / (2 * step)
        keys = self.error_keys
        return {keys.get(k, k): np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", jm, cov, jm), 0.0))
                .reshape(np.shape(base[k])) for k, jm in jac.items()}

    error_keys: ClassVar[dict[str, str]] = {}
    """:meth:`report` keys whose :meth:`errors` key differs (``{"rho": "rho_m"}``)."""

    def effective_arms(self, c: ArrayLike) -> NDArray[np.float64]:
        """What the readings' differences are divided by in the corrected N, m (3,).

        Default rho*: a model that corrects N additively leaves the division as it is.
        """
        return self.arms.copy()

    def lines(self, report: Mapping[str, ArrayLike]) -> list[str]:
        """Lines of text for a :meth:`report` (``gradnav estimate``'s printout).

        ``report`` may hold more than the model's entries (the whole JSON results).
        """
        keys = self.report(np.zeros(self.n_params))  # which entries are the model's
        return [f"{k} " + " ".join(f"{v:.4e}" for v in np.ravel(report[k])) for k in keys]

    def rows(self, estimate: Mapping, truth: Mapping, errors: Mapping) -> list[tuple]:
        """Table rows for a method's JSON results (``testbed hil``'s closing table).

        Parameters
        ----------
        estimate : mapping
            One method's entry of the ``methods`` table of ``gradnav estimate --json``.
        truth : mapping
            ``truth.npz``.
        errors : mapping
            That method's entry of ``errors``.

        Returns
        -------
        list of (quantity, estimate, truth, error, figure key or None)
            Texts; the figure key names the paper's figure on the row.
        """
        # Default: one row per error value; the keys come from the model, the values
        # from the JSON (the coefficients themselves are not in it).
        keys = self.errors(np.zeros(self.n_params), truth)
        return [(f"{k}[{i}]", "", "", f"{e:.1e}", None)
                for k in keys for i, e in enumerate(np.ravel(errors[k]))]


class ArmLengths(ErrorModel):
    """Arm-length errors (paper §7): c_i = d_i = 1/rho_i - 1/rho_i*.

    The estimator divides a_i - a_0 by rho_i* instead of rho_i; ``N = D diag(1/rho*) +
    D diag(d)`` exactly, so ``Q_i = -D e_i e_i'``.
    """

    name = "arm_lengths"
    n_params = 3
    scale = 1e-3  # m^-1
    symbol, unit, paper_figure = "ρ", "m", "rho"
    error_keys = {"rho": "rho_m"}

    @property
    def labels(self) -> list[str]:
        """``d1 .. d3``."""
        return [f"d{i + 1}" for i in range(3)]

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """Q_i = -D e_i e_i' (column i of D, negated), shape (n, 3, 3, 3), m/s^2 per m^-1."""
        d = np.asarray(d, dtype=float)
        q = np.zeros((d.shape[0], 3, 3, 3))
        for i in range(3):
            q[:, i, :, i] = -d[:, :, i]
        return q

    def truth(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        """``1/rho - 1/rho*`` from the true arms ``truth["rho"]`` (3,) m."""
        if truth.get("rho") is None:
            raise InputError("the arm-length model needs the true arms rho")
        return 1.0 / check_arms(truth["rho"]) - 1.0 / self.arms

    def report(self, c: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """``{"rho": (3,) m}``, ``rho = 1 / (1/rho* + d)``."""
        return {"rho": self.effective_arms(c)}

    def errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> dict[str, NDArray]:
        """``{"rho_m": (3,) m}``."""
        return {"rho_m": self.report(c)["rho"] - np.asarray(truth["rho"], dtype=float)}

    def effective_arms(self, c: ArrayLike) -> NDArray[np.float64]:
        """``N_c = D (1/rho* + d)``: the arms ``1 / (1/rho* + d)``, m."""
        return 1.0 / (1.0 / self.arms + np.asarray(c, dtype=float))

    def lines(self, report: Mapping[str, ArrayLike]) -> list[str]:
        """``rho`` to 0.1 nm."""
        return ["rho " + " ".join(f"{v:.10f}" for v in report["rho"]) + " m"]

    def rows(self, estimate: Mapping, truth: Mapping, errors: Mapping) -> list[tuple]:
        """rho_i: estimate, truth and error."""
        return [(f"ρ{i + 1} [m]", f"{estimate['rho'][i]:.10f}", f"{truth['rho'][i]:.10f}",
                 f"{errors['rho_m'][i]:.1e}", self.paper_figure if i == 0 else None)
                for i in range(3)]


class Biases(ErrorModel):
    """Constant biases a_k = a_k(true) + b_k: ``N* = N + B``, ``B[:, i] = (b_{i+1} - b_0)/rho_i*``.

    ``Q_(3i+m) = e_m e_i'``. Only the bias *differences* enter N; a common bias of all
    four newtonmeters is unobservable, and the reported ``bias`` (4, 3) has ``b_0 = 0``.
    """

    name = "biases"
    n_params = 9
    scale = 1e-6  # s^-2
    symbol, unit, paper_figure = "b", "m/s²", "bias"

    @property
    def labels(self) -> list[str]:
        """``beta1x .. beta3z``."""
        return [f"beta{i + 1}{'xyz'[m]}" for i in range(3) for m in range(3)]

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """Q_(3i+m) = e_m e_i', shape (n, 9, 3, 3), s^-2 per s^-2."""
        d = np.asarray(d, dtype=float)
        q = np.zeros((d.shape[0], 9, 3, 3))
        for i in range(3):
            for m in range(3):
                q[:, 3 * i + m, m, i] = 1.0
        return q

    def _true_bias(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        if truth.get("bias") is None:
            raise InputError("the bias model needs the true biases (4, 3)")
        b = np.asarray(truth["bias"], dtype=float)
        if b.shape != (4, 3):
            raise InputError(f"bias must have shape (4, 3), got {b.shape}")
        return b - b[0]

    def truth(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        """``(b_{i+1} - b_0) / rho_i*`` from ``truth["bias"]`` (4, 3) m/s^2, flat (9,)."""
        return (self._true_bias(truth)[1:] / self.arms[:, None]).ravel()

    def report(self, c: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """``{"bias": (4, 3) m/s^2}`` with ``b_0 = 0``."""
        b = np.zeros((4, 3))
        b[1:] = np.asarray(c, dtype=float).reshape(3, 3) * self.arms[:, None]
        return {"bias": b}

    def errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> dict[str, NDArray]:
        """``{"bias": (4, 3) m/s^2}`` against the true differences to newtonmeter 0."""
        return {"bias": self.report(c)["bias"] - self._true_bias(truth)}

    def coefficient_errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> NDArray:
        """Newtonmeters 1-3 (newtonmeter 0's row is 0 by convention), flat (9,)."""
        return self.errors(c, truth)["bias"][1:].ravel()

    def lines(self, report: Mapping[str, ArrayLike]) -> list[str]:
        """``|b_k - b_0|`` of newtonmeters 1-3."""
        b = np.asarray(report["bias"])
        return ["|b_k - b_0| " + " ".join(f"{v:.4e}" for v in np.linalg.norm(b[1:], axis=1))
                + " m/s^2"]

    def rows(self, estimate: Mapping, truth: Mapping, errors: Mapping) -> list[tuple]:
        """|b_i - b_0|: estimate, truth and the largest component error."""
        b_true = self._true_bias(truth)
        return [(f"|b{i} − b0| [m/s²]", f"{np.linalg.norm(estimate['bias'][i]):.4e}",
                 f"{np.linalg.norm(b_true[i]):.4e}", f"{np.abs(errors['bias'][i]).max():.1e}",
                 self.paper_figure if i == 1 else None) for i in range(1, 4)]


class Calibration(ErrorModel):
    """Gradiometer calibration: per arm a bias, a map of a_0 and a map of the difference.

    Newtonmeter k reads ``(I + E_k) f_k + b_k`` with ``E_k = diag(s_k) - Phi(m_k)``
    (scale factors s_k, small misalignment rotation vectors m_k: testbed.world.sensor_models),
    so the measured difference of arm i is, to first order in E,

        D*_i = D_i + (E_i - E_0) a_0 + E_i D_i + (b_i - b_0),

    and with the arm's length error ``d_i = 1/rho_i - 1/rho_i*`` the exact column of
    ``N* - N = D*/rho* - D/rho`` is ``beta_i + G_i a_0 + H_i D*_i`` with

        beta_i = (b_i - b_0)/rho_i,  G_i = (E_i - E_0)/rho_i,  H_i = E_i/rho_i - d_i I,

    (a_0 and D*_i the *raw* readings: the products of two errors, ~1e-12 relative, are
    below the noise). 21 coefficients per arm, 63 in all, in blocks ``beta`` (arm, axis),
    ``G`` (arm, row, col), ``H`` (arm, row, col); each is linear in c with
    ``Q = e_m e_i' x`` where x is 1, ``a_0[n]`` or ``D*_i[n]``. G is the differential
    scale and misalignment that gradiometer calibration estimates; H holds the arm
    length (its diagonal) and each newtonmeter's own scale and misalignment acting on
    the small difference.

    Where newtonmeter 0's specific force keeps its direction (a hull floating upright:
    ``a_0 ~ g`` along body z), ``G_i[:, z] a_0`` is a constant like ``beta_i``: those
    combinations are not separable, and the fit holds them at the :attr:`tolerance`
    (the error budget) instead; :func:`gradnav.estimation.matching.observability` names them.
    """

    name = "calibration"
    n_params = 63
    scale = 1e-6  # s^-2 (beta), s^-2 / (m/s^2) (G, H)
    symbol, unit = "c", "1"
    BUDGET = {"beta": 1e-6, "G": 2e-6, "H": 2e-6, "H_diag": 2e-3}
    """A priori 1 sigma of the coefficients (c units), the error budget of
    ``models/hull_waves.xml`` at 1 m arms: bias differences ~1e-6 m/s^2, scale factors
    and misalignments of 1e-6 (their differences ~1.4e-6), arm errors ~1e-3 m (on the
    diagonal of H)."""

    def _blocks(self, c: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        c = np.asarray(c, dtype=float)
        return c[:9].reshape(3, 3), c[9:36].reshape(3, 3, 3), c[36:].reshape(3, 3, 3)

    @property
    def labels(self) -> list[str]:
        """``beta1x``, ``G1xy`` (row x, column y of arm 1's G), ``H1xy``, ..."""
        ax = "xyz"
        return ([f"beta{i + 1}{ax[m]}" for i in range(3) for m in range(3)]
                + [f"{b}{i + 1}{ax[m]}{ax[n]}" for b in "GH" for i in range(3)
                   for m in range(3) for n in range(3)])

    # budget_scale: beta, G and H off its diagonal as a multiple of BUDGET (a gradiometer
    # calibrated better than hull_waves' sensors: below 1); the arm lengths keep theirs

    @property
    def tolerance(self) -> NDArray[np.float64]:
        """:attr:`BUDGET` per coefficient (63,), all but ``H_diag`` times :attr:`budget_scale`."""
        k = float(self.budget_scale)
        h = np.full((3, 3, 3), k * self.BUDGET["H"])
        h[:, np.arange(3), np.arange(3)] = self.BUDGET["H_diag"]
        return np.concatenate([np.full(9, k * self.BUDGET["beta"]),
                               np.full(27, k * self.BUDGET["G"]), h.ravel()])

    @property
    def budget_scaled(self) -> NDArray[np.bool_]:
        """All but the diagonal of H (the arm lengths, which a motion excites, as in §7)."""
        keep = np.ones(self.n_params, dtype=bool)
        keep[36 + np.array([9 * i + 4 * m for i in range(3) for m in range(3)])] = False
        return keep

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """Not defined from the differences alone: Q needs a_0 (:meth:`q_from_readings`)."""
        raise TypeError("the calibration model's Q_j need newtonmeter 0's readings: "
                        "call q_from_readings(f)")

    def q_from_readings(self, f: ArrayLike) -> NDArray[np.float64]:
        """Q_j from the readings (n, 4, 3) m/s^2; shape (n, 63, 3, 3)."""
        f = np.asarray(f, dtype=float)
        d = differences(f)
        n = len(f)
        q = np.zeros((n, 3, 7, 3, 3, 3))  # (n, arm, [1, a0 x3, D x3], row m, Q row, Q col)
        for i in range(3):
            for m in range(3):
                q[:, i, 0, m, m, i] = 1.0
                for k in range(3):
                    q[:, i, 1 + k, m, m, i] = f[:, 0, k]
                    q[:, i, 4 + k, m, m, i] = d[:, k, i]
        beta = q[:, :, 0].reshape(n, 9, 3, 3)
        g = np.moveaxis(q[:, :, 1:4], 2, 3).reshape(n, 27, 3, 3)  # (arm, m, n)
        h = np.moveaxis(q[:, :, 4:7], 2, 3).reshape(n, 27, 3, 3)
        return np.concatenate([beta, g, h], axis=1)

    def truth(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        """beta, G, H from the truth's ``rho``, ``bias``, ``scale`` and ``misalignment``.

        Exact, not first order: newtonmeter k reads ``a_k = M_k f_k + b_k`` with
        ``M_k = (I + S_k) R_k'`` (:mod:`testbed.world.sensor_models`), so the true
        difference is ``f_i - f_0 = M_i^-1 D*_i + (M_i^-1 - M_0^-1) a_0 - M_i^-1 b_i +
        M_0^-1 b_0``, affine in the raw readings with constant coefficients: the model's
        form, exactly, with ``beta_i = (M_i^-1 b_i - M_0^-1 b_0) / rho_i``, ``G_i = (M_0^-1
        - M_i^-1) / rho_i`` and ``H_i = I / rho_i* - M_i^-1 / rho_i`` (to first order the
        class docstring's). A calibration's coefficients are therefore the instrument's
        own (at the told arms), whatever the motion: they carry from a calibration run
        to another scenario.
        """
        for k in ("rho", "bias", "scale", "misalignment"):
            if truth.get(k) is None:
                raise InputError(f"the calibration model needs the true {k}")
        rho = check_arms(truth["rho"])
        b = np.asarray(truth["bias"], dtype=float)
        rot = _rotations(np.asarray(truth["misalignment"], dtype=float))  # R_k (4, 3, 3)
        m = (1.0 + np.asarray(truth["scale"], dtype=float))[:, :, None] * np.swapaxes(rot, 1, 2)
        m_inv = np.linalg.inv(m)
        mb = np.einsum("kij,kj->ki", m_inv, b)
        beta = (mb[1:] - mb[0]) / rho[:, None]
        g = (m_inv[0] - m_inv[1:]) / rho[:, None, None]
        h = np.eye(3) / self.arms[:, None, None] - m_inv[1:] / rho[:, None, None]
        return np.concatenate([beta.ravel(), g.ravel(), h.ravel()])

    def report(self, c: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """``bias`` (4, 3) m/s^2 (b_0 = 0), ``differential`` (3, 3, 3) and ``own`` (3, 3, 3).

        Physical values at the told arms: ``rho_i* beta_i``, ``rho_i* G_i``, ``rho_i* H_i``.
        """
        beta, g, h = self._blocks(c)
        b = np.zeros((4, 3))
        b[1:] = beta * self.arms[:, None]
        return {"bias": b, "differential": g * self.arms[:, None, None],
                "own": h * self.arms[:, None, None]}

    def errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> dict[str, NDArray]:
        """:meth:`report` of ``c - truth(c)``: the errors in the same physical units."""
        return self.report(np.asarray(c, dtype=float) - self.truth(truth))

    def coefficient_errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> NDArray:
        """Every coefficient's error at the told arms, flat (63,) (b_0's row left out)."""
        e = self.errors(c, truth)
        return np.concatenate([e["bias"][1:].ravel(), e["differential"].ravel(),
                               e["own"].ravel()])

    def lines(self, report: Mapping[str, ArrayLike]) -> list[str]:
        """|b_k - b_0| and the largest differential and own-scale entry per arm."""
        b = np.asarray(report["bias"])
        g, h = (np.abs(np.asarray(report[k])).reshape(3, -1).max(axis=1)
                for k in ("differential", "own"))
        return ["|b_k - b_0| " + " ".join(f"{v:.4e}" for v in np.linalg.norm(b[1:], axis=1))
                + " m/s^2",
                "max |G_i| " + " ".join(f"{v:.3e}" for v in g),
                "max |H_i| " + " ".join(f"{v:.3e}" for v in h)]


class Calibrated(ErrorModel):
    """An error model whose coefficients a calibration measured: its mean and covariance.

    The calibration (``gradnav calibrate``: mean ``c0`` (m,) and covariance ``P`` (m, m)
    of the base model's coefficients) is applied to the readings (:meth:`correct`: the
    differences lose ``sum_j Q_j c0_j``, exactly the base model's correction), and what
    is left, ``c - c0``, is estimated in the coordinates ``z`` of ``c - c0 = L z``
    (``P = L L'``, Cholesky), whose prior is N(0, I): each ``z_k`` is coefficient k's
    error beyond the calibration given those before it (labels ``<name>'``). A full
    covariance becomes the diagonal prior every fit already takes (the error budget), so
    a combination the motion does not excite keeps the calibration's sigma, and the
    attitude's sigma carries it.

    Parameters
    ----------
    base : ErrorModel
        The calibrated model (at the same told arms).
    mean : array_like, shape (m,)
        c0, the base model's units.
    cov : array_like, shape (m, m)
        P. Factored as its correlation matrix (each coefficient in units of its own
        sigma: a calibration's diagonal spans ~13 decades, from the arm lengths'
        1e-3 to the bias differences' 1e-10, and the combinations that matter, a bias
        and the scale factor acting on g together, are known far better than either);
        where rounding left that semi-definite, a jitter of 1e-12 on its diagonal.
    """

    measured_prior = True

    def __init__(self, base: ErrorModel, mean: ArrayLike, cov: ArrayLike) -> None:
        super().__init__(base.arms)
        self.base = base
        self.name = base.name
        self.n_params = base.n_params
        self.scale = 1.0
        self.symbol, self.unit, self.paper_figure = base.symbol, base.unit, base.paper_figure
        self.error_keys = base.error_keys
        self.mean = np.asarray(mean, dtype=float)
        p = np.asarray(cov, dtype=float)
        if self.mean.shape != (base.n_params,) or p.shape != (base.n_params,) * 2:
            raise ValueError(f"a calibration of {base.name!r} needs {base.n_params} "
                             f"coefficients and a {base.n_params}x{base.n_params} covariance, "
                             f"got {self.mean.shape} and {p.shape}")
        p = 0.5 * (p + p.T)
        sd = np.sqrt(np.diag(p))
        if not np.all(sd > 0):
            raise ValueError(f"a calibration of {base.name!r} needs a positive variance for "
                             "every coefficient")
        corr = p / np.outer(sd, sd)
        try:
            chol = np.linalg.cholesky(corr)
        except np.linalg.LinAlgError:
            chol = np.linalg.cholesky(corr + 1e-12 * np.eye(len(p)))
        self.chol = sd[:, None] * chol

    @property
    def labels(self) -> list[str]:
        """The base model's, primed: each one's error beyond the calibration."""
        return [f"{lab}'" for lab in self.base.labels]

    def c(self, z: ArrayLike) -> NDArray[np.float64]:
        """The base model's coefficients ``c0 + L z``."""
        return self.mean + self.chol @ np.asarray(z, dtype=float)

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """``sum_j Q_j L_jk`` of the base model's Q_j, (n, m, 3, 3)."""
        return np.einsum("nmij,mk->nkij", self.base.q_matrices(d), self.chol)

    def q_from_readings(self, f: ArrayLike) -> NDArray[np.float64]:
        """``sum_j Q_j L_jk`` from the *corrected* readings (n, 4, 3), (n, m, 3, 3).

        The navigators hold the readings as :meth:`correct` made them, but the base
        model's Q_j are of the raw ones (what its coefficients, and the calibration's,
        multiply): they are taken at :meth:`raw` of them. With Q_j of the corrected
        readings a calibration's own error dc would leave ``Q(f - f_raw) dc`` in N:
        ~1e-5 m/s^2 of G g in the differences times a 1e-6 error of H, 1e-11 s^-2, as
        much as a 1" attitude allows (measured on hull_waves: 3.4' of azimuth, 3 sigma).
        """
        return np.einsum("nmij,mk->nkij", self.base.q_from_readings(self.raw(f)), self.chol)

    def raw(self, f: ArrayLike, iterations: int = 4) -> NDArray[np.float64]:
        """The raw readings (n, 4, 3) whose :meth:`correct` is ``f``.

        By fixed-point iteration ``x <- f + (x - correct(x))``: the correction is
        affine in the readings with a slope of the coefficients' size (H ~1e-3 at most:
        the arm lengths), so each step gains three digits; four leave ~1e-12 of the
        correction (~1e-17 m/s^2).
        """
        f = np.asarray(f, dtype=float)
        x = f.copy()
        for _ in range(iterations):
            x = f + (x - self.correct(x))
        return x

    def correct(self, f: ArrayLike) -> NDArray[np.float64]:
        """The readings with the calibration's error removed from each difference.

        ``D_i <- D_i - rho_i* (sum_j Q_j(f) c0_j)[:, i]``, newtonmeter 0 unchanged: the
        differences then divided by rho* are ``N* - sum Q_j c0_j``.
        """
        f = np.asarray(f, dtype=float)
        err = np.einsum("nmij,m->nij", self.base.q_from_readings(f), self.mean)
        out = f.copy()
        out[:, 1:] -= np.swapaxes(err * self.arms[None, None, :], 1, 2)
        return out

    @property
    def tolerance(self) -> NDArray[np.float64]:
        """1 (the calibration's sigma) for every z, times :attr:`budget_scale`."""
        return np.full(self.n_params, float(self.budget_scale))

    @property
    def budget_scaled(self) -> NDArray[np.bool_]:
        """Every coefficient: a better calibration shrinks them all."""
        return np.ones(self.n_params, dtype=bool)

    def truth(self, truth: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
        """``L^-1 (c_true - c0)``."""
        return np.linalg.solve(self.chol, self.base.truth(truth) - self.mean)

    def report(self, c: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The base model's report of ``c0 + L z``."""
        return self.base.report(self.c(c))

    def errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> dict[str, NDArray]:
        """The base model's errors of ``c0 + L z``."""
        return self.base.errors(self.c(c), truth)

    def coefficient_errors(self, c: ArrayLike, truth: Mapping[str, ArrayLike]) -> NDArray:
        """The base model's, of ``c0 + L z``."""
        return self.base.coefficient_errors(self.c(c), truth)

    def sigma(self, c: ArrayLike, cov: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The base model's sigma of ``c0 + L z`` with covariance ``L cov L'``."""
        return self.base.sigma(self.c(c), self.chol @ np.asarray(cov) @ self.chol.T)

    def effective_arms(self, c: ArrayLike) -> NDArray[np.float64]:
        """The base model's, at ``c0 + L z`` (its arm model's rescaling)."""
        return self.base.effective_arms(self.c(c))

    def lines(self, report: Mapping[str, ArrayLike]) -> list[str]:
        """The base model's."""
        return self.base.lines(report)

    def rows(self, estimate: Mapping, truth: Mapping, errors: Mapping) -> list[tuple]:
        """The base model's."""
        return self.base.rows(estimate, truth, errors)


def _rotations(rotvec: NDArray) -> NDArray[np.float64]:
    """exp(Phi(v)) for rotation vectors (..., 3): Rodrigues' formula, (..., 3, 3)."""
    theta = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    k = skew(rotvec)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


ERROR_MODELS: Registry[type[ErrorModel]] = Registry("gradnav.error_models", "error model")
"""The error models, by name: :class:`ErrorModel` subclasses (entry points)."""


def error_model(name: str, arms: ArrayLike, budget_scale: float = 1.0) -> ErrorModel:
    """The registered error model ``name`` for the told arms rho* (3,) m.

    ``budget_scale`` multiplies the model's a priori budget (:attr:`ErrorModel.budget_scale`,
    ``[estimate] budget_scale`` of ``nav.toml``).

    Raises
    ------
    UnknownNameError
        If no model is registered as ``name`` (the message lists the registered ones).
    InputError
        For a ``budget_scale`` other than 1 on a model that has no budget to scale.
    """
    model = ERROR_MODELS.get(name)(arms)
    if budget_scale != 1.0:
        if not model.budget_scaled.any():
            raise InputError(f"error model {name!r} has no a priori budget to scale "
                             f"(budget_scale = {budget_scale:g})")
        model.budget_scale = float(budget_scale)
    return model


def corrected(
    n_star: NDArray, omega_star: NDArray, q: NDArray, r: NDArray, dw0: NDArray, c: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Remove the errors: N and omega for given Delta omega0 and c (exact).

    Parameters
    ----------
    n_star : ndarray, shape (n, 3, 3)
        Measured N*, s^-2.
    omega_star : ndarray, shape (n, 3)
        omega* integrated from the prior, s^-1.
    q : ndarray, shape (n, m, 3, 3)
        Q_j.
    r : ndarray, shape (n, m, 3)
        r_j = int vee(Q_j) dt.
    dw0 : ndarray, shape (3,)
        Delta omega0, s^-1.
    c : ndarray, shape (m,)
        Coefficients.

    Returns
    -------
    (ndarray (n, 3, 3), ndarray (n, 3))
        Corrected N and omega.
    """
    n_c = n_star - np.einsum("nmij,m->nij", q, c)
    w_c = omega_star - dw0 - np.einsum("nmk,m->nk", r, c)
    return n_c, w_c


def p_matrices(q: NDArray, r: NDArray, omega_star: NDArray) -> NDArray[np.float64]:
    """P_j of (3.5): ``-sym(Q_j) + Phi(omega*) R_j + R_j Phi(omega*)``, shape (n, m, 3, 3)."""
    w = skew(omega_star)[:, None]
    rr = skew(r)
    return -sym(q) + w @ rr + rr @ w


def delta_t_linear(
    omega_star: NDArray, q: NDArray, r: NDArray, dw0: NDArray, c: NDArray
) -> NDArray[np.float64]:
    """First-order error of T_E*, (3.5): ``Phi(w*)Phi(dw0) + Phi(dw0)Phi(w*) + sum P_j c_j``.

    Returns
    -------
    ndarray, shape (n, 3, 3)
        s^-2.
    """
    w = skew(omega_star)
    x = skew(np.broadcast_to(dw0, omega_star.shape))
    return w @ x + x @ w + np.einsum("nmij,m->nij", p_matrices(q, r, omega_star), c)
