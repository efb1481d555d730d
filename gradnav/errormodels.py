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

from .registry import Registry
from .tensor import check_arms, skew, sym, vee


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
        Key of the paper's accuracy figure for these coefficients (``testbed.hil``), or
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
            raise ValueError("the arm-length model needs the true arms rho")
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
            raise ValueError("the bias model needs the true biases (4, 3)")
        b = np.asarray(truth["bias"], dtype=float)
        if b.shape != (4, 3):
            raise ValueError(f"bias must have shape (4, 3), got {b.shape}")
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


ERROR_MODELS: Registry[type[ErrorModel]] = Registry("gradnav.error_models", "error model")
"""The error models, by name: :class:`ErrorModel` subclasses (entry points)."""


def error_model(name: str, arms: ArrayLike) -> ErrorModel:
    """The registered error model ``name`` for the told arms rho* (3,) m.

    Raises
    ------
    UnknownNameError
        If no model is registered as ``name`` (the message lists the registered ones).
    """
    return ERROR_MODELS.get(name)(arms)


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
