"""The estimator end to end on shortened scenarios, online = offline, gaps."""

import numpy as np
import pytest
from _support import ROOT
from synth import paper_record

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import Navigator, estimate
from gradnav.exceptions import InputError, UnknownNameError

SHORT = {"estimation_s": 30.0, "averaging_s": 8.0, "segments_s": (5.0, 15.0, 30.0)}


@pytest.fixture(scope="module")
def world():
    from testbed.world.simulation import simulate

    run = simulate("models/paper1993.xml", duration=40.0, seed=0)
    cfg = from_dict(run.nav, "run.nav").replace(**SHORT)
    return run, cfg, estimate(cfg, run.t, run.specific_force)


@pytest.mark.slow
def test_shortened_paper_scenario_through_the_world(world):
    """40 s instead of 150 s: bounds ~3x the spread seen over seeds 0-2."""
    run, _, res = world
    e = res.errors(run.truth)
    p, w = e["paper"], e["whole_record"]
    assert np.abs(p["delta_omega0"]).max() < 2e-9 and np.abs(p["rho_m"]).max() < 5e-8
    assert p["vertical_arcsec"] < 8 and abs(p["azimuth_arcmin"]) < 90
    assert 60 < p["single_epoch_azimuth_rms_arcmin"] < 600  # single epochs: degrees
    assert np.abs(w["delta_omega0"]).max() < 3e-10 and np.abs(w["rho_m"]).max() < 1e-8
    assert w["vertical_arcsec"] < 0.5 and abs(w["azimuth_arcmin"]) < 5
    d = res.to_dict(run.truth)
    for key in ("delta_omega0", "rho", "mat_je", "roll_deg", "pitch_deg", "azimuth_deg",
                "branch_rule", "condition_number", "health", "errors"):
        assert key in d
    assert d["branch_rule"] == "up+fixed-point" and d["condition_number"] < 1e3
    assert set(d["errors"]) == {"paper", "whole_record", "smoothed"}


def test_uncompensated_arm_errors_ruin_the_attitude(world):
    """The paper's sensitivity case: rho errors of 1e-6 m left in -> arcminutes of vertical."""
    run, cfg, _ = world
    from gradnav.attitude import vertical_error_arcsec
    from gradnav.model.orientation import branches
    from gradnav.model.tensor import n_matrix, tensor_estimate

    k = np.arange(3000, 3500, 12)
    arms = np.asarray(run.truth["rho"]) + 1e-6
    t_c = tensor_estimate(n_matrix(run.specific_force[k], arms), run.truth["omega"][k])
    c_true = run.truth["mat_je"][k]
    cand = branches(cfg.t_j, t_c)
    best = np.min([vertical_error_arcsec(cand[:, b], c_true) for b in range(4)], axis=0)
    assert np.median(best) > 60


@pytest.mark.slow
def test_online_sample_by_sample_equals_offline():
    rec = paper_record(12.0, seed=6, estimation_s=8.0, averaging_s=2.0, segments_s=(3.0, 8.0))
    off = estimate(rec.config, rec.t, rec.specific_force)
    nav = Navigator(rec.config)
    for t, f in zip(rec.t, rec.specific_force, strict=True):
        nav.push(t, f)
    on = nav.result()
    for name in ("paper", "whole_record"):
        np.testing.assert_allclose(on.methods[name].match.theta, off.methods[name].match.theta,
                                   rtol=1e-12, atol=1e-24)
        np.testing.assert_allclose(on.methods[name].mat_je, off.methods[name].mat_je,
                                   atol=1e-14)


def test_a_gap_is_bridged_and_a_jump_is_refused():
    rec = paper_record(12.0, seed=7, estimation_s=8.0, averaging_s=1.0, segments_s=(3.0, 8.0))
    nav = Navigator(rec.config)
    nav.push_many(rec.t[:1000], rec.specific_force[:1000])
    with pytest.raises(InputError, match=r"sample 1000: time 10.05 s is not the next"):
        nav.push(rec.t[1005], rec.specific_force[1005])
    nav.push_gap(5)
    nav.push_many(rec.t[1005:], rec.specific_force[1005:])
    res = nav.result()
    assert res.n_samples == len(rec.t) and res.health["gaps"] == [[1000, 5]]
    assert res.health["lost_samples"] == 5 and res.health["bridged"]["count"] == 1
    assert res.methods["whole_record"].match.n_equations == 3 * (len(rec.t) - 5)
    ref = estimate(rec.config, rec.t, rec.specific_force)
    np.testing.assert_allclose(res.methods["whole_record"].match.theta[:3],
                               ref.methods["whole_record"].match.theta[:3], atol=1e-11)
    with pytest.raises(ValueError, match="at least 1 sample"):
        nav.push_gap(0)


def test_short_or_bad_input():
    rec = paper_record(2.0, seed=8)
    nav = Navigator(rec.config)
    with pytest.raises(ValueError, match="too few"):
        nav.result()
    with pytest.raises(ValueError, match=r"shape \(n, 4, 3\)"):
        nav.push_many(rec.t[:2], rec.specific_force[:2, :3])
    with pytest.raises(UnknownNameError, match=r"^unknown estimation method 'kalman': "
                       r"registered are .*paper.*smoothed.*whole_record"):
        Navigator(rec.config, methods=("kalman",))


@pytest.mark.slow
def test_one_refusing_method_does_not_discard_the_other():
    # Biases of 1e-5 m/s^2 put the paper scheme's first segment in a wrong minimum
    # (it refuses, saying so); the whole-record fit still converges and is reported.
    from testbed.world.simulation import simulate

    run = simulate(ROOT / "models" / "paper1993.xml", seed=1,
                   overrides={"arm_error_m": [0, 0, 0], "bias_max": 1e-5,
                              "error_model": "biases"})
    res = estimate(from_dict(run.nav), run.t, run.specific_force)
    assert list(res.methods) == ["whole_record", "smoothed"]
    assert "local minimum" in res.refused["paper"]
    err = res.errors(run.truth)["whole_record"]
    assert np.abs(err["delta_omega0"]).max() < 1e-9
    d = res.to_dict(run.truth)
    assert d["method"] == "smoothed" and "paper" in d["refused"]


def test_methods_run_in_dependency_order_and_one_refusal_spares_the_others():
    """A refusing method and one that starts from it are refused; the rest estimate."""
    from gradnav.estimation.methods import METHODS, Method
    from gradnav.exceptions import EstimationRefused

    seen = []

    class Refuser(Method):
        name = "refuser"
        rank = 99

        def estimate(self, context):
            seen.append(sorted(context.results))
            raise EstimationRefused("refuser: never estimates\nsecond line")

    class Follower(Method):
        name = "follower"
        rank = 98
        requires = ("refuser",)

        def estimate(self, context):
            raise AssertionError("must not run after its requirement refused")

    METHODS.register("refuser", Refuser)
    METHODS.register("follower", Follower)
    try:
        rec = paper_record(12.0, seed=6, estimation_s=8.0, averaging_s=2.0,
                           segments_s=(3.0, 8.0))
        nav = Navigator(rec.config, methods=("follower", "whole_record"))
        nav.push_many(rec.t, rec.specific_force)
        res = nav.result()
        assert seen == [[]]  # the requirement ran first, before whole_record
        assert list(res.methods) == ["whole_record"] and res.primary == "whole_record"
        assert res.refused == {"follower": "refuser (which it starts from) refused: "
                                           "refuser: never estimates"}
        only = Navigator(rec.config, methods=("refuser",))
        only.push_many(rec.t, rec.specific_force)
        with pytest.raises(EstimationRefused, match="never estimates"):
            only.result()
    finally:
        METHODS.unregister("refuser")
        METHODS.unregister("follower")
