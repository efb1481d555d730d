"""The live world: stepped sample by sample, it gives what the whole-record simulation gives.

Oracles: :func:`testbed.world.simulation.simulate` for the same seed (bit for bit, readings,
truth and nav.toml); the analytic step response of four equal lags; finite differences
for the actuator torque's smoothness.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _support import ROOT

from testbed.world.controllers import CONTROLLERS, Lag4, Level
from testbed.world.live import LiveWorld
from testbed.world.simulation import simulate


@pytest.mark.parametrize("model", ["paper1993", "pendulum", "paper1993_heave"])
def test_stepping_live_gives_the_whole_record_simulation(model):
    path = ROOT / "models" / f"{model}.xml"
    ref = simulate(path, duration=2.0, seed=4)
    world = LiveWorld(path, duration=2.0, seed=4)
    nav = world.nav()  # known before the first sample is handed out
    seen = []
    for k, f in world:
        seen.append(k)
        # the truth of sample k is there as soon as k is out (from MuJoCo's quaternion:
        # the record's mat_je is the law's own, equal to rounding)
        np.testing.assert_allclose(world.mat_je(k), ref.truth["mat_je"][k], rtol=0, atol=1e-14)
        assert np.array_equal(f, ref.specific_force[k])
    rec = world.record()
    assert seen == list(range(len(ref.t)))
    assert np.array_equal(rec.specific_force, ref.specific_force)
    assert np.array_equal(rec.saturated, ref.saturated)
    for key, v in ref.truth.items():
        assert np.array_equal(rec.truth[key], v), key
    assert nav == ref.nav == rec.nav


def test_a_sample_not_yet_stepped_has_no_truth():
    world = LiveWorld(ROOT / "models" / "paper1993.xml", duration=1.0)
    it = iter(world)
    next(it)
    with pytest.raises(IndexError, match="not stepped yet"):
        world.mat_je(5)
    with pytest.raises(RuntimeError, match="stopped after"):
        world.record()


def test_a_controller_on_a_prescribed_motion_is_refused_in_one_line(tmp_path):
    src = (ROOT / "models" / "paper1993.xml").read_text()
    bad = tmp_path / "bad.xml"
    bad.write_text(src.replace('<text name="gradnav/motion" data="sine"/>',
                               '<text name="gradnav/motion" data="sine"/>\n'
                               '    <text name="gradnav/controller" data="level"/>\n'
                               '    <numeric name="gradnav/level_inertia" data="1 1 1"/>'))
    assert "gradnav/controller" in bad.read_text()
    proc = subprocess.run([str(Path(sys.executable).with_name("testbed")),
                           "hil", str(bad), "--duration", "1", "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "gradnav/controller" in lines[0] and "does not respond to torques" in lines[0]


def test_four_lags_follow_the_analytic_step_response():
    lag = Lag4(0.2, t0=1.0)
    u = np.array([1.0, -2.0, 0.5])
    lag.hold(1.0, u)
    for s in (0.0, 0.1, 0.5, 1.0, 3.0):
        x = s / 0.2
        step = 1 - math.exp(-x) * (1 + x + x**2 / 2 + x**3 / 6)
        np.testing.assert_allclose(lag.value(1.0 + s), u * step, rtol=1e-12, atol=1e-15)


def test_the_actuator_torque_is_smooth_through_a_new_command():
    """The torque and its first three derivatives are continuous where the command changes.

    One-sided finite differences of order 1..3 just before and just after the hold agree
    (to the truncation of the differences), while the fourth jumps by du / tau^4.
    """
    tau, t1 = 0.1, 0.7
    lag = Lag4(tau)
    lag.hold(0.0, np.array([1.0, 0.0, 0.0]))
    before = Lag4(tau)
    before.hold(0.0, np.array([1.0, 0.0, 0.0]))
    lag.hold(t1, np.array([-3.0, 0.0, 0.0]))  # a new command at t1
    d = 1e-3

    def derivs(f, t0, sign):
        y = np.array([f(t0 + sign * i * d)[0] for i in range(6)])
        # one-sided differences of orders 0..4 at t0
        return [y[0]] + [np.diff(y, n)[0] / (sign * d) ** n for n in range(1, 5)]

    left = derivs(before.value, t1, -1)
    right = derivs(lag.value, t1, +1)
    scale = [1.0, 1 / tau, 1 / tau**2, 1 / tau**3]
    for order in range(4):
        assert abs(left[order] - right[order]) < 0.05 * 4 * scale[order], order
    jump = 4.0 / tau**4  # |du| / tau^4
    assert abs(right[4] - left[4]) > 0.5 * jump


def test_level_controller_pushes_back_against_roll_and_pitch_and_falls_back_when_silent():
    from scipy.spatial.transform import Rotation

    from gradnav.solution import NavSolution, NavStatus

    params = {"level_inertia": [10.0, 20.0, 30.0], "level_frequency": 0.5,
              "level_damping": 0.7, "level_timeout_s": 1.0, "actuator_lag_s": 0.1,
              "latitude_deg": 45.0, "ellipsoid": "GRS80", "sample_step": 0.01}
    ctrl = CONTROLLERS.get("level")(params)
    assert isinstance(ctrl, Level)
    # body rolled +0.01 rad about x, pitched up 0.02 rad (body x 0.02 above the horizon)
    mat = Rotation.from_euler("ZYX", [90.0, -np.degrees(0.02), np.degrees(0.01)],
                              degrees=True).as_matrix()
    rate = mat.T @ ctrl.earth_rate  # at rest on the Earth: no relative rate
    sol = NavSolution.from_mat_je(0, NavStatus.NAVIGATING, mat, rate=rate)
    ctrl.observe(sol, 0.0)
    ctrl.step(0.0)
    u = ctrl.lag.u
    np.testing.assert_allclose(u[0], -10.0 * 0.25 * 0.01, rtol=1e-6)
    np.testing.assert_allclose(u[1], +20.0 * 0.25 * 0.02, rtol=1e-6)
    assert u[2] == 0.0
    ctrl.step(0.5)  # still fresh
    assert ctrl.history()["engaged"].all()
    ctrl.step(1.6)  # 1.6 s after the last answer: passive
    assert not ctrl.history()["engaged"][-1]
    np.testing.assert_array_equal(ctrl.lag.u, np.zeros(3))
