"""Kinematic equations from sampled angular acceleration (paper §6).

The input is omega_dot* at the samples and omega at the first one. A step covers
``2s`` sample intervals (H = 2 s h); on each step the ``2s + 1`` samples of omega_dot
define an interpolating polynomial p of degree 2s, and omega is its integral
(degree 2s + 1). Expanded about the middle node t_s, with tau = (t - t_s)/h,

    omega(t_s + tau h) = sum_k a_k tau^k,   a_0 = omega_s,   a_(k+1) = h b_k / (k + 1),

where ``p(tau) = sum b_k tau^k``. ``a_k k!/h^k`` are the paper's omega_s^(k): the five-point
central differences for s = 2 (omega_2'' h = 2/3 (w3 - w1) - 1/12 (w4 - w0), the OCR's
1/2 being wrong), and omega_s is exactly the paper's
``1/2 (omega_0 + omega_4) - h (2 omega_2'' h + 2/3 omega_2^(4) h^3)`` with omega_4 from
Boole's rule (tests/test_kinematics.py checks both identities).

Psi' = Psi Phi(omega) (5.5), as the quaternion ``q' = q (x) (0, omega) / 2``, is then
integrated over the step in one of three ways, each with local error O(h^(2s+3)),
global order 2s + 2 (6 for s = 2, 8 for s = 3), as convergence tests prove:

``taylor`` (variant 1)
    omega at every sample node from the Taylor polynomial, then collocation of the
    quaternion equation at the equally spaced nodes (an implicit Runge–Kutta method
    whose weights are the Newton–Cotes ones; order 2s + 2), solved by fixed-point
    iteration.
``increments`` (variant 2)
    per-sample angle increments theta_i = int omega dt over each of the 2s intervals;
    from them alone (as an algorithm on quasi-coordinates must) the rate polynomial of
    degree 2s - 1 with those interval integrals is rebuilt and the quaternion equation
    solved for it by its power series. The rebuilt rate errs by O(h^2s), but that error
    is even about t_s, so its leading effect on the rotation cancels.
``panov`` (variant 3)
    the quaternion's vector part directly from omega_s and its derivatives:
    for s = 2 Panov's closed formula
    ``f = (1/2 - |f1|^2/48 + |f1|^4/3840) f1 + f2 + f3 + f4`` with the coefficient of
    ``h^5 omega x omega'''`` in f2 corrected from the OCR's 8/15 to 16/15; for s = 3,
    where the paper
    gives no formula, the same quaternion's power series in the same derivatives
    (``(k+1) p_(k+1) = h/2 sum_m p_(k-m) (x) (0, a_m)``, summed to rounding).

Attitude at the inner nodes of a step (needed to average at every sample) comes from
the power series of the step's polynomial for every variant.

:func:`integrate_attitude_steps` gives the same numbers to rounding at a small fixed
cost per call, for the online navigator, which integrates a few steps at a time.
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gradnav.model.quadrature import half_width, integrate, partial_weights

VARIANTS = ("taylor", "increments", "panov")
PANOV_W3_COEFF = 16 / 15
"""Coefficient of h^5 omega_2 x omega_2''' in f2 (the OCR's 8/15 is wrong).

From the second Magnus term, f = phi/2 with phi_2 = 1/2 int int_(t2<t1) omega(t2) x
omega(t1): the omega''' t^3/6 part gives (1/12)(4/5) L^5 with L = 2h, so
f gains 16/15 h^5 omega x omega'''.
"""
_SERIES_TERMS = 24  # (|omega| H)^24 / 24! is far below rounding for any sane step


def qmul(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """Quaternion product, scalar first, broadcasting over leading axes; shape (..., 4)."""
    # components by indexing, not moveaxis and stack: the same products, and the
    # online navigator calls this on a few quaternions at a time
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    b0, b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
    out[..., 1] = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
    out[..., 2] = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
    out[..., 3] = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0
    return out


def qconj(q: NDArray) -> NDArray[np.float64]:
    """Conjugate quaternion, shape (..., 4)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _pure(v: NDArray) -> NDArray[np.float64]:
    return np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)


@cache
def _vandermonde_inverse(s: int) -> NDArray[np.float64]:
    """Map from samples at tau = -s..s to monomial coefficients b_k (exact fractions)."""
    nodes = [Fraction(k - s) for k in range(2 * s + 1)]
    n = len(nodes)
    a = [[x**k for k in range(n)] for x in nodes]
    inv = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    for col in range(n):  # Gauss–Jordan on rationals
        piv = next(r for r in range(col, n) if a[r][col] != 0)
        a[col], a[piv] = a[piv], a[col]
        inv[col], inv[piv] = inv[piv], inv[col]
        f = a[col][col]
        a[col] = [x / f for x in a[col]]
        inv[col] = [x / f for x in inv[col]]
        for r in range(n):
            if r != col and a[r][col] != 0:
                g = a[r][col]
                a[r] = [x - g * y for x, y in zip(a[r], a[col], strict=True)]
                inv[r] = [x - g * y for x, y in zip(inv[r], inv[col], strict=True)]
    return np.array([[float(x) for x in row] for row in inv])


def taylor_coefficients(
    samples: ArrayLike, omega_at: ArrayLike, node: int, h: float, s: int
) -> NDArray[np.float64]:
    """Coefficients a_k of omega(t_s + tau h) = sum a_k tau^k on each step.

    Parameters
    ----------
    samples : array_like, shape (b, 2s + 1, 3)
        omega_dot at the step's nodes, s^-2.
    omega_at : array_like, shape (b, 3)
        omega at node ``node`` (0 for a normal step), s^-1.
    node : int
        Node index 0..2s where omega is known.
    h : float
        Sample step, s.
    s : int
        Half width.

    Returns
    -------
    ndarray, shape (b, 2s + 2, 3)
        s^-1.
    """
    b = np.einsum("km,bmi->bki", _vandermonde_inverse(s), np.asarray(samples, float))
    k = np.arange(2 * s + 1)
    a = np.empty((b.shape[0], 2 * s + 2, 3))
    a[:, 1:] = h * b / (k + 1)[:, None]
    tau0 = float(node - s)
    # omega_s = omega(node) - integral from t_s to the node
    a[:, 0] = np.asarray(omega_at, float) - np.einsum("k,bki->bi", tau0 ** (k + 1.0), a[:, 1:])
    return a


def _series(a: NDArray, taus: ArrayLike) -> NDArray[np.float64]:
    """Quaternion p(tau) with p(0) = 1, dp/dtau = p (x) (0, omega(tau)) / 2.

    ``a`` (b, K, 3) are coefficients of omega in tau **already multiplied by h**
    (rad per unit tau); returns p at ``taus``, shape (b, len(taus), 4).
    """
    nb, deg = a.shape[0], a.shape[1]
    pa = _pure(a)
    p = np.zeros((nb, _SERIES_TERMS + 1, 4))
    p[:, 0, 0] = 1.0
    for k in range(_SERIES_TERMS):
        m = np.arange(min(k, deg - 1) + 1)
        p[:, k + 1] = 0.5 * qmul(p[:, k - m], pa[:, m]).sum(axis=1) / (k + 1)
    taus = np.asarray(taus, float)
    powers = taus[:, None] ** np.arange(_SERIES_TERMS + 1)
    return np.einsum("tk,bkq->btq", powers, p)


def _step_series(a_h: NDArray, s: int) -> NDArray[np.float64]:
    ends = _series(a_h, [-float(s), float(s)])
    start = ends[:, 0]
    return qmul(qconj(start), ends[:, 1]) / np.sum(start * start, axis=-1)[:, None]


def _step_taylor(a: NDArray, h: float, s: int) -> NDArray[np.float64]:
    taus = np.arange(2 * s + 1) - s
    w_nodes = np.einsum("tk,bki->bti", taus[:, None] ** np.arange(a.shape[1]), a)
    wq = _pure(w_nodes)  # (b, 2s+1, 4)
    weights = partial_weights(s)
    y = np.zeros(wq.shape)
    y[..., 0] = 1.0
    for _ in range(100):
        rhs = 0.5 * qmul(y, wq)
        new = np.empty_like(y)
        new[:, 0] = y[:, 0]
        new[:, 1:] = y[:, :1] + h * np.einsum("nm,bmq->bnq", weights[1:], rhs)
        done = np.max(np.abs(new - y)) < 1e-17
        y = new
        if done:
            break
    return y[:, -1]


@cache
def _increment_matrix(s: int) -> NDArray[np.float64]:
    """Interval integrals (in tau) of the monomials tau^k, k < 2s, over the 2s intervals."""
    lo = np.arange(2 * s) - s
    k = np.arange(2 * s)
    return ((lo[:, None] + 1.0) ** (k + 1) - lo[:, None] ** (k + 1.0)) / (k + 1)


def angle_increments(a: NDArray, h: float, s: int) -> NDArray[np.float64]:
    """theta_i = int omega dt over each sample interval of the step, shape (b, 2s, 3), rad."""
    lo = np.arange(2 * s) - s
    k = np.arange(a.shape[1])
    m = ((lo[:, None] + 1.0) ** (k + 1) - lo[:, None] ** (k + 1.0)) / (k + 1)
    return h * np.einsum("ik,bkj->bij", m, a)


def _step_increments(a: NDArray, h: float, s: int) -> NDArray[np.float64]:
    theta = angle_increments(a, h, s)
    coef = np.linalg.solve(_increment_matrix(s), theta)  # rate polynomial times h
    return _step_series(coef, s)


def _cross(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """``np.cross`` of (n, 3) rows: the same products, without its axis handling."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _step_panov(a: NDArray, h: float, s: int) -> NDArray[np.float64]:
    if s != 2:
        return _step_series(h * a, s)
    # Derivatives at t_2 times powers of h: d_k = omega^(k) h^k = a_k k!
    w, w1, w2, w3, w4 = a[:, 0], a[:, 1], 2 * a[:, 2], 6 * a[:, 3], 24 * a[:, 4]
    cr = _cross
    f1 = h * (4 * w + 8 / 3 * w2 + 8 / 15 * w4)
    # The OCR prints 8/15 before omega x omega'''; the Magnus term is 16/15 (see
    # PANOV_W3_COEFF and tests/test_kinematics.py: with 8/15 the method is order 4).
    f2 = h**2 * (8 / 3 * cr(w, w1) - 16 / 15 * cr(w1, w2) + PANOV_W3_COEFF * cr(w, w3))
    f3 = 32 / 45 * h**3 * (cr(w, cr(w, w2)) - 3 * cr(w1, cr(w, w1)))
    n1 = np.sum(f1 * f1, axis=-1)[:, None]
    f4 = 1 / 15 * h**2 * n1 * cr(w1, w)
    f = (0.5 - n1 / 48 + n1**2 / 3840) * f1 + f2 + f3 + f4
    return np.concatenate([np.sqrt(1 - np.sum(f * f, axis=-1))[:, None], f], axis=-1)


def _checked(omega_dot: ArrayLike, order: int, variant: str) -> tuple[NDArray, int, int]:
    """omega_dot as floats (n, 3), the rule's half width s and n, after the checks."""
    if variant not in VARIANTS:
        raise ValueError(
            f"kinematics variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    s = half_width(order)
    wd = np.asarray(omega_dot, dtype=float)
    n = wd.shape[0]
    if wd.ndim != 2 or wd.shape[1] != 3:
        raise ValueError(f"omega_dot must have shape (n, 3), got {wd.shape}")
    if n < 2 * s + 1:
        raise ValueError(f"need at least {2 * s + 1} samples for order {order}, got {n}")
    return wd, s, n


def integrate_attitude(
    omega_dot: ArrayLike,
    omega0: ArrayLike,
    h: float,
    order: int = 6,
    variant: str = "panov",
    q0: ArrayLike = (1.0, 0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """Integrate Psi' = Psi Phi(omega) from sampled omega_dot, at every sample.

    Parameters
    ----------
    omega_dot : array_like, shape (n, 3)
        omega_dot at ``t0 + k h``, body axes, s^-2; n >= 2s + 1.
    omega0 : array_like, shape (3,)
        omega at the first sample, s^-1.
    h : float
        Sample step, s.
    order : int
        6 (s = 2) or 8 (s = 3).
    variant : str
        ``"taylor"``, ``"increments"`` or ``"panov"`` (see the module docstring).
    q0 : array_like, shape (4,)
        Psi at the first sample as a quaternion, scalar first.

    Returns
    -------
    ndarray, shape (n, 4)
        Psi(t_k) as unit quaternions, scalar first (body-to-reference at t0 times q0).
    """
    wd, s, n = _checked(omega_dot, order, variant)
    step = {"taylor": _step_taylor, "increments": _step_increments, "panov": _step_panov}[variant]
    nb = (n - 1) // (2 * s)
    idx = 2 * s * np.arange(nb)[:, None] + np.arange(2 * s + 1)
    blocks = wd[idx]
    # omega at the step starts: Newton–Cotes, sequentially (same as gradnav.model.quadrature)

    omega_nodes = integrate(wd[: 2 * s * nb + 1], h, omega0, order)
    a = taylor_coefficients(blocks, omega_nodes[: 2 * s * nb : 2 * s], 0, h, s)
    dq = step(a, h, s)
    # inner nodes from the series of each step's polynomial
    inner = _series(h * a, np.arange(1, 2 * s) - float(s))
    start = _series(h * a, [-float(s)])[:, 0]
    inner = qmul(qconj(start)[:, None], inner) / np.sum(start * start, axis=-1)[:, None, None]
    out = np.empty((n, 4))
    q = np.asarray(q0, float) / np.linalg.norm(q0)
    out[0] = q
    for b in range(nb):
        base = 2 * s * b
        out[base + 1 : base + 2 * s] = qmul(q, inner[b])
        q = qmul(q, dq[b])
        q /= np.linalg.norm(q)
        out[base + 2 * s] = q
    m = n - 1 - 2 * s * nb
    if m:  # the tail: last 2s+1 samples as the window, anchored at the last step end
        last = 2 * s * nb
        w_last = integrate(wd, h, omega0, order)[last]
        at = taylor_coefficients(wd[None, n - 2 * s - 1 :], w_last[None], 2 * s - m, h, s)
        taus = np.arange(2 * s - m, 2 * s + 1) - float(s)
        p = _series(h * at, taus)[0]
        rel = qmul(qconj(p[0])[None], p[1:]) / np.sum(p[0] ** 2)
        out[last + 1 :] = qmul(q[None], rel)
    return out


# -- the online path: the same numbers at a small fixed cost per call -------------------


def _product_maps() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The quaternion product as constant linear maps, (4, 16) and (3, 16).

    ``qmul(a, b) = L(a) b`` with ``L(a) = (a @ LEFT).reshape(4, 4)``, and
    ``qmul(p, (0, v)) = R(v) p`` with ``R(v) = (v @ RIGHT).reshape(4, 4)``, read off
    :func:`qmul` itself.
    """
    eye = np.eye(4)
    left = np.stack([qmul(e, eye).T for e in eye]).reshape(4, 16)  # row i: L(e_i)
    right = np.stack([qmul(eye, e).T for e in eye[1:]]).reshape(3, 16)  # row i: R(e_(i+1))
    return left, right


_LEFT, _RIGHT = _product_maps()


def _qmul_fast(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """:func:`qmul` to rounding (a 4 x 4 matrix product: fewer array operations)."""
    la = (a @ _LEFT).reshape(a.shape[:-1] + (4, 4))
    return (la @ b[..., None])[..., 0]


_NEGLIGIBLE = 2.0**-64
"""What the online series' dropped terms may add, at most (a 64th of half an ulp of 1)."""


def _series_coefficients(a: NDArray, reach: float) -> NDArray[np.float64]:
    """:func:`_series`'s quaternion coefficients p_k, (b, _SERIES_TERMS + 1, 4).

    The same recursion, ``(k+1) p_(k+1) = 1/2 sum_m p_(k-m) (x) (0, a_m)``, with the
    products as 4 x 4 matrices on p side by side: one matrix-vector product a term
    (p_j = 0 for j < 0 pads the first terms). It stops (the rest zero) once the terms
    left cannot add :data:`_NEGLIGIBLE` at ``|tau| <= reach``: with ``t_j = |p_j|
    reach^j`` and ``alpha = sum_m |a_m| reach^(m+1)``, ``t_(k+1) <= alpha / (2 (k+1))
    max_(m < deg) t_(k-m)``, so once ``k + 1 > alpha`` every ``deg`` terms at least halve
    the largest of the last ``deg``, W, and all the rest sum to at most ``2 deg W``.
    """
    nb, deg = a.shape[0], a.shape[1]
    # [R(a_(deg-1)) .. R(a_0)] side by side, (b, 4, 4 deg): pairs with p_(k-deg+1) .. p_k
    mats = (a[:, ::-1] @ _RIGHT).reshape(nb, deg, 4, 4)
    big = np.ascontiguousarray(mats.transpose(0, 2, 1, 3)).reshape(nb, 4, 4 * deg)
    pz = np.zeros((nb, deg - 1 + _SERIES_TERMS + 1, 4))  # p_j at j + deg - 1
    pz[:, deg - 1, 0] = 1.0
    alpha = float(np.max(np.linalg.norm(a, axis=-1) @ reach ** np.arange(1.0, deg + 1)))
    sizes = [0.0] * (deg - 1) + [1.0]  # t_j bounds, |p| <= 2 max|component|
    new = np.empty((nb, 4, 1))
    for k in range(_SERIES_TERMS):
        np.matmul(big, pz[:, k:k + deg].reshape(nb, 4 * deg, 1), out=new)
        new *= 0.5 / (k + 1)
        pz[:, k + deg] = new[..., 0]
        sizes.append(2.0 * max(new.max(), -new.min()) * reach ** (k + 1))
        if k + 1 > alpha and 2 * deg * max(sizes[-deg:]) < _NEGLIGIBLE:
            break
    return pz[:, deg - 1:]


def _series_fast(a: NDArray, taus: ArrayLike) -> NDArray[np.float64]:
    """:func:`_series` to rounding: p at ``taus``, shape (b, len(taus), 4)."""
    taus = np.asarray(taus, float)
    powers = taus[:, None] ** np.arange(_SERIES_TERMS + 1)
    return powers @ _series_coefficients(a, float(np.max(np.abs(taus))))


def _relative(p: NDArray) -> NDArray[np.float64]:
    """``conj(p_0) (x) p_j / |p_0|^2`` for p of shape (b, t, 4): rotations from node 0."""
    start = p[:, :1]
    return _qmul_fast(qconj(start), p[:, 1:]) / np.sum(start * start, axis=-1)[..., None]


def _chain(q: NDArray, dq: NDArray) -> NDArray[np.float64]:
    """The chain of steps ``q <- q (x) dq_b``, normalized: q at each start and the end, (b + 1, 4).

    In Python floats (a handful of steps a call: the array machinery would cost more).
    """
    out = np.empty((len(dq) + 1, 4))
    a0, a1, a2, a3 = (float(x) for x in q)
    out[0] = a0, a1, a2, a3
    for b, (b0, b1, b2, b3) in enumerate(dq.tolist()):
        c0 = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
        c1 = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
        c2 = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
        c3 = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0
        nrm = (c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3) ** 0.5
        a0, a1, a2, a3 = c0 / nrm, c1 / nrm, c2 / nrm, c3 / nrm
        out[b + 1] = a0, a1, a2, a3
    return out


def integrate_attitude_steps(
    omega_dot: ArrayLike,
    omega0: ArrayLike,
    h: float,
    order: int = 6,
    variant: str = "panov",
    q0: ArrayLike = (1.0, 0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """:func:`integrate_attitude` to rounding, at a small fixed cost per call.

    For the online navigator, which integrates a few steps at a time from the last
    step end (``q0``, ``omega0`` there): the same steps, inner nodes and tail, with one
    power series per step for all its nodes (:func:`_series_coefficients`: the products
    as 4 x 4 matrices), the step rotations of the same variant (:func:`_step_panov`,
    :func:`_step_taylor`, or the series' end for the others) and the chain of steps in
    Python floats. Parameters and result as :func:`integrate_attitude`.
    """
    wd, s, n = _checked(omega_dot, order, variant)

    nb = (n - 1) // (2 * s)
    idx = 2 * s * np.arange(nb)[:, None] + np.arange(2 * s + 1)
    omega_nodes = integrate(wd, h, omega0, order)  # the tail's anchor too
    a = taylor_coefficients(wd[idx], omega_nodes[: 2 * s * nb : 2 * s], 0, h, s)
    rel = _relative(_series_fast(h * a, np.arange(2 * s + 1) - float(s)))  # (nb, 2s, 4)
    if variant == "panov" and s == 2:
        dq = _step_panov(a, h, s)
    elif variant == "taylor":
        dq = _step_taylor(a, h, s)
    elif variant == "increments":
        coef = np.linalg.solve(_increment_matrix(s), angle_increments(a, h, s))
        dq = _relative(_series_fast(coef, [-float(s), float(s)]))[:, 0]
    else:  # panov for s = 3: the series of the step's own polynomial
        dq = rel[:, -1]
    q = np.asarray(q0, float) / np.linalg.norm(q0)
    ends = _chain(q, dq)
    out = np.empty((n, 4))
    steps = out[: 2 * s * nb].reshape(nb, 2 * s, 4)
    steps[:, 0] = ends[:-1]
    steps[:, 1:] = _qmul_fast(ends[:-1, None], rel[:, :-1])
    out[2 * s * nb] = ends[-1]
    m = n - 1 - 2 * s * nb
    if m:  # the tail: last 2s+1 samples as the window, anchored at the last step end
        last = 2 * s * nb
        at = taylor_coefficients(wd[None, n - 2 * s - 1 :], omega_nodes[last][None],
                                 2 * s - m, h, s)
        p = _series_fast(h * at, np.arange(2 * s - m, 2 * s + 1) - float(s))
        out[last + 1 :] = _qmul_fast(ends[-1][None], _relative(p)[0])
    return out
