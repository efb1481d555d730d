"""Lost, flagged and frozen samples: the navigator bridges them and keeps the rest."""

import numpy as np
import pytest
from _support import ROOT
from gap_faults import cases, feed, measure

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import FROZEN_RUN, Navigator, estimate, feed_events
from gradnav.samples import Gap, Sample, Status

SHORT = {"estimation_s": 30.0, "averaging_s": 8.0, "segments_s": (5.0, 15.0, 30.0)}
A, G = 2000, 30  # a burst of 30 samples at 20 s


@pytest.fixture(scope="module")
def world():
    """The §7 scenario shortened to 40 s, clean and with the burst."""
    from testbed.world.simulation import simulate

    run = simulate(ROOT / "models" / "paper1993.xml", duration=40.0, seed=0)
    cfg = from_dict(run.nav, "run.nav").replace(**SHORT)
    lost = np.zeros(len(run.t), dtype=bool)
    lost[A:A + G] = True
    nav = feed(cfg, run.t, run.specific_force, lost)
    return run, cfg, estimate(cfg, run.t, run.specific_force), nav, nav.result()


@pytest.mark.slow
def test_bridged_omega_matches_the_gap_free_one_to_its_estimate(world):
    run, cfg, _, nav, res = world
    full = Navigator(cfg)
    full.push_many(run.t, run.specific_force)
    _, y_ref, _ = full.record()
    _, y, present = nav.record()
    assert present.sum() == len(run.t) - G and not present[A:A + G].any()
    # before the block that holds the gap's first sample (blocks of 4 intervals): untouched
    np.testing.assert_array_equal(y[:A - 3, :3], y_ref[:A - 3, :3])
    step = np.abs(y[A + G:, :3] - y_ref[A + G:, :3]).max(axis=0)  # after it: a constant
    (b,) = nav.bridges
    assert (b.first, b.count) == (A, G)
    assert np.all(step < 3 * b.added_error[:3]), (step, b.added_error)
    # derived (quadrature docstring): ~2e-11 s^-1, below the walk of omega* over 40 s
    walk = res.health["bridged"]["walk_s^-1"]
    assert 1e-12 < b.added_error[:3].max() < 5e-11 < walk < 1.2e-10
    assert res.health["bridged"]["long"] == []


def test_every_method_uses_the_samples_after_the_gap(world):
    run, _, clean, _, res = world
    assert res.n_samples == clean.n_samples == len(run.t) and res.refused == {}
    h = res.health
    assert h["lost_samples"] == G and h["gaps"] == [[A, G]] and h["gap_count"] == 1
    assert res.methods["whole_record"].match.n_equations == 3 * (len(run.t) - G)
    assert res.methods["smoothed"].match.n_equations == 6 * (len(run.t) - G)
    # the paper's estimation epochs after the gap are used (those in it skipped)
    steps = [t for t, _ in res.methods["paper"].match.steps]
    assert max(steps) > 29.9
    e, e0 = res.errors(run.truth), clean.errors(run.truth)
    for name in ("whole_record", "smoothed"):
        assert abs(e[name]["vertical_arcsec"] - e0[name]["vertical_arcsec"]) < 0.05
        assert abs(e[name]["azimuth_arcmin"] - e0[name]["azimuth_arcmin"]) < 0.5
        np.testing.assert_allclose(e[name]["delta_omega0"], e0[name]["delta_omega0"],
                                   atol=3e-11)


@pytest.mark.slow
def test_flagged_samples_are_missing_and_name_their_newtonmeter(world, capsys):
    from gradnav.commands.estimate import _print

    run, cfg, clean, _, _ = world
    nav = Navigator(cfg)
    ok = np.zeros((4, 3), np.uint8)
    bad = ok.copy()
    bad[2, 1] = Status.INVALID

    def events():
        for k, (t, f) in enumerate(zip(run.t, run.specific_force, strict=True)):
            if 1000 <= k < 1003:
                if k == 1000:
                    yield Gap(1000, 3, 10.0)
                continue
            if k == 5:
                yield None  # idle
            yield Sample(k, t, f, bad if k in (2500, 2501) else ok)

    feed_events(nav, events())
    res = nav.result()
    h = res.health
    assert h["lost_samples"] == 5 and h["gaps"] == [[1000, 3], [2500, 2]]
    assert h["missing_by_kind"] == {"lost": 3, "invalid": 2}
    assert [nm["degraded"] for nm in h["newtonmeters"]] == [False, False, True, False]
    assert h["newtonmeters"][2]["reason"].startswith("2 samples flagged invalid")
    assert all(nm["status"] == "valid" for nm in h["newtonmeters"])
    _print(res.to_dict(run.truth), nav.model)
    out = capsys.readouterr().out
    assert "5 lost in 2 gaps (longest 3)" in out and "newtonmeter 2 degraded" in out


def test_a_frozen_newtonmeter_is_excluded_from_its_first_repeat(world):
    run, cfg, clean, _, _ = world
    f = run.specific_force.copy()
    f[3000:3051, 1] = f[3000, 1]  # nm1 stuck for 0.5 s: 50 bit-identical repeats
    nav = Navigator(cfg)
    for k in range(0, len(f), 97):  # online, in blocks that split the run
        nav.push_many(run.t[k:k + 97], f[k:k + 97])
    res = nav.result()
    h = res.health
    assert h["lost_samples"] == 50 and h["gaps"] == [[3001, 50]]
    assert h["missing_by_kind"] == {"frozen": 50}
    nm = h["newtonmeters"][1]
    assert nm["degraded"] and "frozen (bit-identical readings) at samples 3001..3050" in \
        nm["reason"]
    assert nm["status"] == "valid"  # it moves again at the record's end
    assert h["bridged"]["long"] == [] and res.refused == {}
    e, e0 = res.errors(run.truth)["smoothed"], clean.errors(run.truth)["smoothed"]
    assert abs(e["vertical_arcsec"] - e0["vertical_arcsec"]) < 0.05
    assert abs(e["azimuth_arcmin"] - e0["azimuth_arcmin"]) < 0.5
    # a world standing still (every newtonmeter repeating) is not a frozen sensor
    still = Navigator(cfg)
    still.push_many(run.t[:40], np.broadcast_to(f[0], (40, 4, 3)))
    assert still.lost_samples == 0 and FROZEN_RUN < 40


@pytest.mark.slow
def test_a_gap_at_the_end_is_cut_and_one_at_the_start_extrapolated(world):
    run, cfg, clean, _, _ = world
    nav = Navigator(cfg)
    nav.push_many(run.t[:3000], run.specific_force[:3000])
    nav.push_gap(5)
    res = nav.result()
    assert res.n_samples == 3000 and res.health["cut_at_end"] == 5
    nav.push_many(run.t[3005:3100], run.specific_force[3005:3100])  # result() changed nothing
    assert nav.result().n_samples == 3100 and nav.lost_samples == 5
    lead = Navigator(cfg)
    lead.push_gap(3)
    lead.push_many(run.t[3:], run.specific_force[3:])
    r = lead.result()
    assert r.health["bridged"]["one_sided"] == 1 and r.refused == {}


@pytest.mark.slow
def test_acceptance_under_frame_loss_on_one_seed():
    """Issue 9 on the 150 s scenario, seed 0 (~50 s; FAULT_TABLE.md has 10 seeds)."""
    res = measure(range(1))
    clean = res["clean"]
    for case in ("1% frames", "5% frames", "30-sample burst"):
        assert "smoothed" not in res[case]["refused"], res[case]["refused"]
        assert res[case]["primary"] == ["smoothed"]
    one = np.median(res["1% frames"]["smoothed"], axis=0)
    assert np.all(one <= 2 * np.median(clean["smoothed"], axis=0)), one
    burst = np.array(res["30-sample burst"]["smoothed"])
    short = np.array(res["shortened by 30"]["smoothed"])
    # the burst costs what removing 30 samples costs: the same errors within what
    # 30 of 15000 samples can change (a few %)
    assert np.all(np.abs(burst - short) <= 0.05 * short + np.array([0.01, 0.05])), (burst, short)
    assert cases(100, 0)["1% frames"].mean() > 0.05
