"""Composite Newton–Cotes quadrature of sampled derivatives (paper §3, §6).

omega* is the integral of omega_dot*, which the newtonmeters give at every sample.
The closed Newton–Cotes rule on ``2s + 1`` equally spaced nodes (Boole's rule for
s = 2, the 7-point rule for s = 3) integrates a polynomial of degree ``2s + 1`` exactly:
local error O(h^(2s+3)) on a block of ``2s`` intervals, global order ``2s + 2``
(6 or 8). Inside a block the values at the inner nodes come from the same interpolating
polynomial (local error O(h^(2s+2)); they do not accumulate, since each block starts
from the previous block's end value).

:class:`OnlineIntegrator` takes samples one at a time and releases the integral a block
(``2s`` samples) later; :func:`integrate` runs the same kernel over a whole record.

Bridging a gap
--------------
A lost sample is a missing derivative value. :func:`bridge` predicts the values at the
``g`` missing nodes from the samples around them: a least-squares polynomial of odd
degree ``p`` through the present samples among the ``L = max(2s + 2, 2 g)`` nodes on
each side (other gaps inside that window are simply absent), and the quadrature then
integrates the filled sequence as if nothing were missing. The degree is chosen per gap
among ``2s + 1 .. 2s + 7``: the smallest estimated added error, the sum in quadrature of

* the truncation error, ``|I_p - I_(p+2)|`` (the fill's integral over the gap with the
  next degree: the embedded estimate of the leading remainder term,
  ``h^(p+2) |y^(p+1)| / (p+1)! * int |prod (u - u_i)| du`` over the gap; for a smooth
  ``y`` it grows as ``(L h + g h)^(p+1)`` times the gap's length ``g h``);
* the fit's noise carried into the gap, ``sigma h |sum_k P_k|`` (sigma from the fit's
  own residual, P the prediction weights);
* the noise of the missing samples themselves, ``sigma h sqrt(g)``, which the gap-free
  integral would have contained (no bridge can know it).

For ``g = 1`` and ``p = 2s + 1`` the fill is exact for the degree the rule integrates
exactly, so a single lost sample costs no order of accuracy (O(h^(2s+3)) locally). On
the §7 scenario (omega_dot* ~ 0.3 cos t s^-2, reading noise 1e-10 m/s^2) a 30-sample gap
adds ~2e-11 s^-1 to omega*, below the noise-driven random walk of omega* over the record
(~1.2e-10 s^-1 after 150 s); gaps of ~100 samples (1 s) and longer exceed it
(tests/test_quadrature.py, tests/test_gaps.py measure both).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

ORDERS = (6, 8)


def half_width(order: int) -> int:
    """Return s for a quadrature of ``order`` (6 -> 2, 8 -> 3).

    Raises
    ------
    ValueError
        If ``order`` is not 6 or 8.
    """
    if order not in ORDERS:
        raise ValueError(f"quadrature order must be 6 or 8, got {order!r}")
    return (order - 2) // 2


def _lagrange_coeffs(nodes: list[int]) -> list[list[Fraction]]:
    """Monomial coefficients (ascending) of each Lagrange basis polynomial, exactly."""
    out = []
    for m, xm in enumerate(nodes):
        poly = [Fraction(1)]
        for k, xk in enumerate(nodes):
            if k == m:
                continue
            den = Fraction(xm - xk)
            new = [Fraction(0)] * (len(poly) + 1)
            for i, c in enumerate(poly):
                new[i] += -xk * c / den
                new[i + 1] += c / den
            poly = new
        out.append(poly)
    return out


@cache
def partial_weights(s: int) -> NDArray[np.float64]:
    """Weights of the integrals from node 0 to node n of the interpolating polynomial.

    Parameters
    ----------
    s : int
        Half width: the block has nodes 0..2s.

    Returns
    -------
    ndarray, shape (2s + 1, 2s + 1)
        ``W[n, m]`` with ``int_0^{n h} p dt = h * sum_m W[n, m] y_m``; row ``2s`` is the
        closed Newton–Cotes rule (e.g. Boole's 14, 64, 24, 64, 14 over 45 for s = 2).
    """
    nodes = list(range(2 * s + 1))
    basis = _lagrange_coeffs(nodes)
    w = np.empty((2 * s + 1, 2 * s + 1))
    for n in nodes:
        for m, poly in enumerate(basis):
            w[n, m] = float(sum(c * Fraction(n) ** (i + 1) / (i + 1) for i, c in enumerate(poly)))
    return w


@cache
def tail_weights(s: int, m: int) -> NDArray[np.float64]:
    """Weights integrating from node ``2s - m`` to node ``2s`` over one block (m < 2s).

    Used for the last ``m`` samples of a record that ends inside a block: the window is
    the last ``2s + 1`` samples, and the integral starts at the last completed block end.

    Returns
    -------
    ndarray, shape (m, 2s + 1)
        Row k integrates from node ``2s - m`` to node ``2s - m + k + 1``.
    """
    w = partial_weights(s)
    start = 2 * s - m
    return np.array([w[start + k + 1] - w[start] for k in range(m)])


def _integrate_blocks(y0: NDArray, blocks: NDArray, h: float, s: int) -> NDArray:
    """Integrals at nodes 1..2s of consecutive blocks.

    Parameters
    ----------
    y0 : ndarray, shape (k,)
        Value at node 0 of the first block.
    blocks : ndarray, shape (b, 2s + 1, k)
        Derivative samples; block j's node 0 is block j-1's node 2s.
    h : float
        Sample step.
    s : int
        Half width.

    Returns
    -------
    ndarray, shape (b, 2s, k)
    """
    w = partial_weights(s)[1:]
    inc = h * np.einsum("nm,bmk->bnk", w, blocks)
    # Sequential sums, as the online integrator adds block after block.
    starts = np.cumsum(np.concatenate([y0[None], inc[:-1, -1]]), axis=0)
    return starts[:, None, :] + inc


class OnlineIntegrator:
    """Composite Newton–Cotes integration of a derivative arriving sample by sample.

    Parameters
    ----------
    y0 : array_like, shape (k,)
        The integral's value at the first sample.
    h : float
        Sample step, s.
    order : int
        6 or 8.

    Notes
    -----
    :meth:`push` returns the newly known integral values, shape (j, k): none until a
    block of ``2s`` intervals is complete, then all ``2s`` of them (the first sample's
    value ``y0`` is released by the first push). :meth:`flush` closes a record that ends
    inside a block.
    """

    def __init__(self, y0: ArrayLike, h: float, order: int = 6) -> None:
        self.s = half_width(order)
        if not h > 0:
            raise ValueError(f"sample step must be positive, got {h!r}")
        self.h = float(h)
        self.y = np.array(y0, dtype=float).ravel()
        self._buf: list[NDArray] = []
        self._window: list[NDArray] = []  # last 2s + 1 samples, for the tail
        self._released = 0
        self._n = 0

    def push(self, ydot: ArrayLike) -> NDArray[np.float64]:
        """Add one derivative sample, shape (k,); return newly known values (j, k)."""
        return self.push_many(np.asarray(ydot, dtype=float).reshape(1, -1))

    def push_many(self, ydots: ArrayLike) -> NDArray[np.float64]:
        """Add samples, shape (j, k), in time order; return newly known values (i, k)."""
        ydots = np.asarray(ydots, dtype=float)
        if ydots.ndim != 2 or ydots.shape[1] != self.y.size:
            raise ValueError(
                f"derivative samples must have shape (j, {self.y.size}), got {ydots.shape}")
        out = []
        if len(ydots) and not self._buf:  # first sample of the record: its value is the prior
            out.append(self.y[None].copy())
            self._buf = [ydots[0]]
            self._window = [ydots[0]]
            self._released = 1
            self._n = 1
            ydots = ydots[1:]
        if len(ydots):
            self._n += len(ydots)
            buf = np.concatenate([np.array(self._buf), ydots])
            nb = (len(buf) - 1) // (2 * self.s)
            if nb:
                idx = 2 * self.s * np.arange(nb)[:, None] + np.arange(2 * self.s + 1)
                vals = _integrate_blocks(self.y, buf[idx], self.h, self.s).reshape(-1, self.y.size)
                self.y = vals[-1].copy()
                self._released += len(vals)
                out.append(vals)
            # copies: a list of row views would keep the whole block's buffers alive
            self._buf = list(buf[2 * self.s * nb :].copy())
            self._window = list(
                np.concatenate([np.array(self._window), ydots])[-(2 * self.s + 1):].copy())
        return np.concatenate(out) if out else np.empty((0, self.y.size))

    def flush(self) -> NDArray[np.float64]:
        """Release the values of the samples after the last complete block, (j, k).

        Raises
        ------
        ValueError
            If fewer than ``2s + 1`` samples were pushed in all.
        """
        m = len(self._buf) - 1
        if m <= 0:
            return np.empty((0, self.y.size))
        if self._n < 2 * self.s + 1:
            raise ValueError(
                f"need at least {2 * self.s + 1} samples for an order-{2 * self.s + 2} "
                f"quadrature, got {self._n}"
            )
        vals = self.y + self.h * tail_weights(self.s, m) @ np.array(self._window)
        self._buf = []
        self._released += m
        return vals


def integrate(
    ydot: ArrayLike, h: float, y0: ArrayLike, order: int = 6
) -> NDArray[np.float64]:
    """Integrate derivative samples over a whole record.

    Parameters
    ----------
    ydot : array_like, shape (n, ...)
        Derivative at ``t0 + k h``, any trailing shape.
    h : float
        Sample step, s.
    y0 : array_like, shape (...)
        Value at the first sample.
    order : int
        6 or 8.

    Returns
    -------
    ndarray, shape (n, ...)
        The integral at every sample; the same numbers :class:`OnlineIntegrator` gives.
    """
    ydot = np.asarray(ydot, dtype=float)
    s = half_width(order)
    n = ydot.shape[0]
    if n < 2 * s + 1:
        raise ValueError(f"need at least {2 * s + 1} samples for order {order}, got {n}")
    trail = ydot.shape[1:]
    flat = ydot.reshape(n, -1)
    y = np.asarray(y0, dtype=float).reshape(-1)
    if y.size != flat.shape[1]:
        raise ValueError(f"y0 must have shape {trail}, got {np.shape(y0)}")
    nb = (n - 1) // (2 * s)
    out = np.empty_like(flat)
    out[0] = y
    if nb:
        idx = (2 * s) * np.arange(nb)[:, None] + np.arange(2 * s + 1)
        vals = _integrate_blocks(y, flat[idx], h, s)
        out[1 : 1 + 2 * s * nb] = vals.reshape(-1, flat.shape[1])
    m = n - 1 - 2 * s * nb
    if m:
        last = out[2 * s * nb]
        out[2 * s * nb + 1 :] = last + h * tail_weights(s, m) @ flat[n - 2 * s - 1 :]
    return out.reshape((n,) + trail)


BRIDGE_EXTRA_DEGREES = 4
"""Candidate degrees of a bridge: ``2s + 1, 2s + 3, ...``, this many (module docstring)."""


def bridge_nodes(s: int, g: int) -> int:
    """Nodes on each side of a gap of ``g`` samples that a bridge looks at: ``max(2s+2, 2g)``."""
    return max(2 * s + 2, 2 * g)


def prediction_weights(known: ArrayLike, missing: ArrayLike, degree: int) -> NDArray[np.float64]:
    """Least-squares polynomial prediction: ``values[missing] = P @ values[known]``.

    Parameters
    ----------
    known, missing : array_like of int, shapes (k,), (g,)
        Sample indices (any order, any spacing); ``k > degree``.
    degree : int
        Of the fitted polynomial.

    Returns
    -------
    ndarray, shape (g, k)
    """
    known = np.asarray(known, dtype=float)
    missing = np.asarray(missing, dtype=float)
    c = 0.5 * (known.min() + known.max())
    w = max(0.5 * (known.max() - known.min()), 1.0)
    v = np.polynomial.legendre.legvander((known - c) / w, degree)
    vm = np.polynomial.legendre.legvander((missing - c) / w, degree)
    return vm @ np.linalg.pinv(v)


@dataclass
class Bridge:
    """How one gap was bridged (:func:`bridge`).

    Attributes
    ----------
    first, count : int
        The missing samples ``first .. first + count - 1``.
    degree : int
        Of the least-squares polynomial.
    n_known : int
        Present samples it was fitted to.
    added_error : ndarray, shape (k,)
        Estimated standard deviation of the error the bridge adds to the integral, per
        component (module docstring), in the integral's units (s^-1 for omega*).
    one_sided : bool
        No samples on one side (a gap at the start of a record): an extrapolation.
    """

    first: int
    count: int
    degree: int
    n_known: int
    added_error: NDArray[np.float64]
    one_sided: bool = False


def bridge(known: ArrayLike, ydot_known: ArrayLike, missing: ArrayLike, h: float,
           order: int = 6, fill: ArrayLike | None = None
           ) -> tuple[NDArray[np.float64], Bridge]:
    """Predict a gap's missing derivative samples from the present ones around it.

    Parameters
    ----------
    known : array_like of int, shape (k,)
        Indices of the present samples in the gap's window
        (:func:`bridge_nodes` each side).
    ydot_known : array_like, shape (k, m)
        The derivative there; the degree and the error estimate are judged on it.
    missing : array_like of int, shape (g,)
        The gap's indices, consecutive.
    h : float
        Sample step, s.
    order : int
        Quadrature order (6 or 8): the lowest degree tried is ``order - 1``.
    fill : array_like, shape (k, j), optional
        Other data to predict with the same weights (the raw readings, from which the
        derivative is linear); default ``ydot_known``.

    Returns
    -------
    filled : ndarray, shape (g, j)
        Predicted ``fill`` (or ydot) at the missing indices.
    info : Bridge

    Raises
    ------
    ValueError
        With fewer than ``order + 2`` present samples to fit.
    """
    s = half_width(order)
    known = np.asarray(known)
    missing = np.asarray(missing)
    y = np.asarray(ydot_known, dtype=float)
    k, g = len(known), len(missing)
    lowest = 2 * s + 1
    if k < lowest + 3:
        raise ValueError(f"a bridge of {g} samples needs at least {lowest + 3} present samples "
                         f"around it, got {k}")
    best = None
    degrees = [d for d in range(lowest, lowest + 2 * BRIDGE_EXTRA_DEGREES + 1, 2) if d + 3 <= k]
    ints = {}
    for d in degrees:
        p = prediction_weights(known, missing, d)
        ints[d] = (p, h * np.sum(p @ y, axis=0))
    for d in degrees:
        p, integral = ints[d]
        nxt = ints.get(d + 2)
        if nxt is None and d != degrees[0]:
            continue  # no higher degree to judge its truncation by
        resid = y - prediction_weights(known, known, d) @ y
        sigma = np.sqrt(np.sum(resid**2, axis=0) / (k - d - 1))
        trunc = np.abs(integral - nxt[1]) if nxt is not None else np.zeros(y.shape[1])
        noise = sigma * h * np.sqrt(np.sum(np.sum(p, axis=0) ** 2) + g)
        err = np.hypot(trunc, noise)
        if best is None or np.max(err) < np.max(best[2]):
            best = (d, p, err)
    d, p, err = best
    out = p @ (y if fill is None else np.asarray(fill, dtype=float))
    one_sided = bool(known.max() < missing.min() or known.min() > missing.max())
    return out, Bridge(int(missing[0]), g, d, k, err, one_sided)
