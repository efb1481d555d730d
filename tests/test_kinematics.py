"""§6: the three kinematic variants show their orders; the paper's formulas, corrected."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import gradnav.model.kinematics as kin
from gradnav.model.kinematics import integrate_attitude, qmul, taylor_coefficients
from gradnav.model.quadrature import integrate

AL = np.array([0.9, 0.09, 0.045])
NU = np.array([2.0, 0.62, 0.62])
T_END = 12.0


def w(t):
    return AL * np.sin(NU * t)


def wd(t):
    return AL * NU * np.cos(np.outer(t, NU))


@pytest.fixture(scope="module")
def reference():
    sol = solve_ivp(lambda t, q: 0.5 * qmul(q, np.r_[0, w(t)]), (0, T_END), [1, 0, 0, 0],
                    method="DOP853", rtol=2.3e-14, atol=1e-16)
    return Rotation.from_quat(sol.y[:, -1], scalar_first=True)


def errors(variant, order, reference, hs=(0.2, 0.1, 0.05)):
    out = []
    for h in hs:
        t = np.arange(int(round(T_END / h)) + 1) * h
        q = integrate_attitude(wd(t), w(0.0), h, order, variant)
        out.append((Rotation.from_quat(q[-1], scalar_first=True) * reference.inv()).magnitude())
    return np.array(out)


@pytest.mark.parametrize("order", [6, 8])
@pytest.mark.parametrize("variant", kin.VARIANTS)
def test_convergence_order(variant, order, reference):
    e = errors(variant, order, reference, (0.2, 0.1, 0.05) if order == 6 else (0.1, 0.05, 0.025))
    rates = np.log2(e[:-1] / e[1:])
    # halving h divides the global error by 2^order (within 0.5 in the exponent)
    assert np.all(np.abs(rates - order) < 0.5), (e, rates)


def test_panov_ocr_coefficient_gives_order_4(reference, monkeypatch):
    monkeypatch.setattr(kin, "PANOV_W3_COEFF", 8 / 15)
    e = errors("panov", 6, reference)
    rates = np.log2(e[:-1] / e[1:])
    assert np.all(np.abs(rates - 4) < 0.3), rates


@pytest.mark.parametrize("variant", kin.VARIANTS)
def test_inner_nodes_and_tail_converge_too(variant):
    worst = []
    for h in (0.1, 0.05):
        t = np.arange(int(round(6.0 / h)) + 3) * h  # ends 2 samples into a step
        q = integrate_attitude(wd(t), w(0.0), h, 6, variant)
        sol = solve_ivp(lambda tt, qq: 0.5 * qmul(qq, np.r_[0, w(tt)]), (0, t[-1]),
                        [1, 0, 0, 0], method="DOP853", rtol=2.3e-14, atol=1e-16, t_eval=t)
        err = (Rotation.from_quat(q, scalar_first=True)
               * Rotation.from_quat(sol.y.T, scalar_first=True).inv()).magnitude()
        worst.append(err.max())
    assert abs(np.log2(worst[0] / worst[1]) - 6) < 0.5, worst


def test_paper_s2_formulas():
    """omega_2'' h, omega_2^(5) h^4 and omega_2 of §6 from our Taylor coefficients."""
    h, s = 0.05, 2
    t = np.arange(5) * h + 0.3
    samples = wd(t)
    w0 = w(t[0])
    a = taylor_coefficients(samples[None], w0[None], 0, h, s)[0]
    d = a * np.array([1, 1, 2, 6, 24, 120])[:, None]
    f0, f1, f2, f3, f4 = samples
    # d[k] = omega^(k) h^k, so the paper's omega'' h is d[2] / h, omega^(5) h^4 is d[5] / h
    np.testing.assert_allclose(d[2] / h, 2 / 3 * (f3 - f1) - 1 / 12 * (f4 - f0), atol=1e-13)
    np.testing.assert_allclose(d[5] / h, f4 + f0 + 6 * f2 - 4 * (f3 + f1), atol=1e-13)
    w4 = integrate(samples, h, w0)[-1]  # Boole
    np.testing.assert_allclose(a[0], 0.5 * (w0 + w4) - (2 * d[2] + 2 / 3 * d[4]), atol=1e-16)
    # the OCR's 1/2 instead of 1/12 is not even exact for a cubic
    cubic = np.polynomial.polynomial.polyval(np.arange(5.0), [0, 0, 0, 1.0])
    ocr = 2 / 3 * (cubic[3] - cubic[1]) - 1 / 2 * (cubic[4] - cubic[0])
    right = 2 / 3 * (cubic[3] - cubic[1]) - 1 / 12 * (cubic[4] - cubic[0])
    assert right == pytest.approx(3 * 2.0**2) and abs(ocr - 12) > 1


def test_angle_increments_sum_to_the_step_integral():
    h, s = 0.05, 2
    t = np.arange(5) * h
    a = taylor_coefficients(wd(t)[None], w(0.0)[None], 0, h, s)
    th = kin.angle_increments(a, h, s)[0]
    exact = -(np.cos(np.outer(t[1:], NU)) - np.cos(np.outer(t[:-1], NU))) * AL / NU
    np.testing.assert_allclose(th, exact, atol=1e-11)


def test_bad_input():
    with pytest.raises(ValueError, match="variant must be one of"):
        integrate_attitude(np.zeros((9, 3)), np.zeros(3), 0.1, 6, "euler")
    with pytest.raises(ValueError, match="at least 7 samples"):
        integrate_attitude(np.zeros((5, 3)), np.zeros(3), 0.1, 8)


@pytest.mark.parametrize("order", (6, 8))
@pytest.mark.parametrize("variant", kin.VARIANTS)
def test_the_online_steps_are_integrate_attitude_to_rounding(variant, order):
    """integrate_attitude_steps: the same numbers, whole and a few steps a call.

    The §6 motion (|omega| up to 0.9 s^-1) at 100 Hz and, with large rates, at 10 Hz;
    records that end inside a step (the tail); and the online use: blocks of whole
    steps, each from the last one's end (q0) and omega there (the quadrature's).
    """
    from gradnav.model.kinematics import integrate_attitude_steps

    s = order // 2 - 1
    for h, n in ((0.01, 4 * s * 25 + 1), (0.01, 4 * s * 3 + 2), (0.1, 4 * s * 5 + 2 * s - 1)):
        t = 0.3 + np.arange(n) * h
        q0 = np.array([0.6, -0.3, 0.5, 0.4])
        ref = integrate_attitude(wd(t), w(t[0]), h, order, variant, q0=q0)
        got = integrate_attitude_steps(wd(t), w(t[0]), h, order, variant, q0=q0)
        np.testing.assert_allclose(got, ref, rtol=0, atol=2e-15)
    # block by block (whole steps of 2s samples; the last block has the tail)
    t = 0.3 + np.arange(4 * s * 25 + 3) * 0.01
    ref = integrate_attitude(wd(t), w(t[0]), 0.01, order, variant)
    omega = integrate(wd(t), 0.01, w(t[0]), order)
    q, lo = np.array([1.0, 0, 0, 0]), 0
    for hi in (2 * s * 3, 2 * s * 4, 2 * s * 11, 2 * s * 40, len(t) - 1):
        got = integrate_attitude_steps(wd(t[lo:hi + 1]), omega[lo], 0.01, order, variant, q0=q)
        np.testing.assert_allclose(got, ref[lo:hi + 1], rtol=0, atol=4e-15)
        q, lo = got[-1], hi
