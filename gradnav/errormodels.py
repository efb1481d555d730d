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

Derived consequences (tests/test_errormodels.py checks them against the exact map):

- (3.2)–(3.3): ``omega* = omega + Delta omega0 + sum_j r_j c_j`` with
  ``r_j(t) = int_{t0}^t vee(Q_j) dt`` (``Phi(r_j) = R_j = 1/2 int (Q_j - Q_j') dt``).
- (3.4)–(3.5): with ``X = Phi(Delta omega0) + sum_j R_j c_j`` the error of T_E* is
  ``dT = Phi(omega*) X + X Phi(omega*) - X^2 - sum_j sym(Q_j) c_j`` *exactly*, so the
  first-order form is (3.5) with ``P_j = -sym(Q_j) + Phi(omega*) R_j + R_j Phi(omega*)``.
  The OCR's minus before ``R_j Phi(omega*)`` would make dT non-symmetric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .tensor import check_arms, skew, sym, vee

MODELS = ("arm_lengths", "biases")


@dataclass(frozen=True)
class ErrorModel:
    """An error model ``N* = N + sum_j Q_j c_j``.

    Attributes
    ----------
    name : str
        ``"arm_lengths"`` or ``"biases"``.
    arms : ndarray, shape (3,)
        rho*, the arm lengths the estimator is told, m.
    """

    name: str
    arms: NDArray[np.float64]

    def __post_init__(self) -> None:
        if self.name not in MODELS:
            raise ValueError(f"error model must be one of {', '.join(MODELS)}, got {self.name!r}")
        object.__setattr__(self, "arms", check_arms(self.arms))

    @property
    def n_params(self) -> int:
        """Number of coefficients c_j."""
        return 3 if self.name == "arm_lengths" else 9

    @property
    def scale(self) -> float:
        """Typical size of a coefficient, used to scale the unknowns (m^-1 or s^-2)."""
        return 1e-3 if self.name == "arm_lengths" else 1e-6

    @property
    def labels(self) -> list[str]:
        """Names of the coefficients, for reports."""
        if self.name == "arm_lengths":
            return [f"d{i + 1}" for i in range(3)]
        return [f"beta{i + 1}{'xyz'[m]}" for i in range(3) for m in range(3)]

    def q_matrices(self, d: ArrayLike) -> NDArray[np.float64]:
        """Q_j(t) from the raw differences.

        Parameters
        ----------
        d : array_like, shape (n, 3, 3)
            D = [a1 - a0, a2 - a0, a3 - a0], m/s^2.

        Returns
        -------
        ndarray, shape (n, m, 3, 3)
            Q_j in s^-2 per unit c_j (arm model: m/s^2 per m^-1).
        """
        d = np.asarray(d, dtype=float)
        q = np.zeros((d.shape[0], self.n_params, 3, 3))
        if self.name == "arm_lengths":
            for i in range(3):
                q[:, i, :, i] = -d[:, :, i]
        else:
            for i in range(3):
                for m in range(3):
                    q[:, 3 * i + m, m, i] = 1.0
        return q

    def q_skew_rates(self, d: ArrayLike) -> NDArray[np.float64]:
        """vee(Q_j), whose integral is r_j = vee(R_j) of (3.3); shape (n, m, 3)."""
        return vee(self.q_matrices(d))

    def truth(self, rho: ArrayLike | None = None, bias: ArrayLike | None = None) -> NDArray:
        """The true coefficients c from the world's truth (for errors and tests).

        Parameters
        ----------
        rho : array_like, shape (3,), optional
            True arms, m (arm model).
        bias : array_like, shape (4, 3), optional
            True constant biases, m/s^2 (bias model).

        Returns
        -------
        ndarray, shape (m,)
        """
        if self.name == "arm_lengths":
            if rho is None:
                raise ValueError("the arm-length model needs the true arms rho")
            return 1.0 / check_arms(rho) - 1.0 / self.arms
        if bias is None:
            raise ValueError("the bias model needs the true biases (4, 3)")
        b = np.asarray(bias, dtype=float)
        if b.shape != (4, 3):
            raise ValueError(f"bias must have shape (4, 3), got {b.shape}")
        return ((b[1:] - b[0]) / self.arms[:, None]).ravel()

    def report(self, c: ArrayLike) -> dict[str, NDArray]:
        """Physical values of the coefficients.

        Returns
        -------
        dict
            ``{"rho": (3,) m}`` for arm lengths (``rho = 1 / (1/rho* + d)``), or
            ``{"bias": (4, 3) m/s^2}`` with ``b_0 = 0`` for biases.
        """
        c = np.asarray(c, dtype=float)
        if self.name == "arm_lengths":
            return {"rho": 1.0 / (1.0 / self.arms + c)}
        b = np.zeros((4, 3))
        b[1:] = c.reshape(3, 3) * self.arms[:, None]
        return {"bias": b}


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
