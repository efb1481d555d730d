"""The timeline both navigators share: samples by index, checks, honest bridges, splits.

Oracles: the gap-free integral of the same record (what a bridge should have given), the
truth's rate (what :func:`initial_rate` should find), samples changed by hand (the
corruption test must find them, and nothing in clean records).
"""

import numpy as np
import pytest
from _support import ROOT

from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.timeline import (
    BRIDGE_MAX_ERROR,
    FROZEN_RUN,
    MAX_BRIDGE_WIDTH,
    Chunk,
    Split,
    Timeline,
    initial_rate,
)
from gradnav.model.quadrature import Bridge, integrate
from gradnav.model.tensor import differences, vee

MODELS = ("paper1993", "level_platform", "pendulum", "hull_waves")


@pytest.fixture(scope="module")
def records():
    from testbed.world.simulation import simulate

    return {m: simulate(ROOT / "models" / f"{m}.xml", duration=60.0, seed=3) for m in MODELS}


def feed(cfg, f, missing=(), start=0, piece=97, limit=BRIDGE_MAX_ERROR):
    """A timeline fed samples ``start..`` in pieces, ``missing`` (first, count) as gaps."""
    tl = Timeline(cfg, cfg.build_error_model(), limit)
    gaps = dict(missing)
    events = []
    k = start
    while k < len(f):
        if k in gaps:
            tl.push_gap(gaps[k], first=k)
            k += gaps[k]
        else:
            e = min([g for g in gaps if g > k] + [len(f), k + piece])
            tl.push(f[k:e], k)
            k = e
        events += tl.advance()
    return tl, events + tl.advance(closing=True)


def parts(events):
    """Per part: its first sample, and its integrals and present flags end to end."""
    out = {}
    for ev in events:
        if isinstance(ev, Chunk):
            first, ys, ps = out.setdefault(ev.part, (ev.start, [], []))
            ys.append(ev.y)
            ps.append(ev.present)
    return {p: (a, np.concatenate(y), np.concatenate(q)) for p, (a, y, q) in out.items()}


@pytest.mark.parametrize("model", MODELS)
def test_a_bridge_is_used_only_where_its_error_estimate_covers_its_error(records, model):
    """Gaps of 0.3-8 s at three places: bridged within 3x their estimate, or split."""
    run = records[model]
    cfg = from_dict(run.nav, "run.nav")
    f = run.specific_force
    rates = vee(differences(f) / cfg.arms_m)
    full = integrate(rates, cfg.sample_step_s, cfg.omega0, cfg.quadrature_order)
    bridged = split = 0
    for g in (30, 100, 150, 300, 500, 800):
        for at in (1500, 2500, 3500):
            tl, ev = feed(cfg, f, [(at, g)])
            got = parts(ev)
            bridges = [e for e in ev if isinstance(e, Bridge)]
            splits = [e for e in ev if isinstance(e, Split)]
            assert len(bridges) + len(splits) == 1
            if bridges:
                bridged += 1
                (b,) = bridges
                err = np.max(b.added_error[:3])
                assert err <= BRIDGE_MAX_ERROR and (b.first, b.count) == (at, g)
                _, y, _ = got[0]
                after = np.abs(y[at + g + 10, :3] - full[at + g + 10, :3])
                assert np.all(after < 3 * b.added_error[:3] + 1e-12), (g, at, after, err)
            else:
                split += 1
                (sp,) = splits
                assert sp.first == at and sp.count >= g - FROZEN_RUN
                assert set(got) == {0, 1} and got[1][0] == at + g  # afresh after it
    # every scenario bridges its shortest gaps; the fast motions split the long ones
    assert bridged >= 3 and (split >= 3 or model == "level_platform")


def test_a_long_gap_splits_at_once_and_one_growing_past_bridging_does_not_wait(records):
    run = records["paper1993"]
    cfg = from_dict(run.nav, "run.nav")
    f = run.specific_force
    tl = Timeline(cfg, cfg.build_error_model())
    tl.push(f[:1000], 0)
    tl.advance()
    tl.push_gap(MAX_BRIDGE_WIDTH + 500)
    ev = tl.advance()
    assert [type(e) for e in ev if not isinstance(e, Chunk)] == [Split]
    assert "longer than a bridge covers" in ev[-1].reason
    # 4 s missing on the paper's motion: a bridge of that length tried before the gap
    # errs by far more than ten times the limit (4e-4 s^-1 measured), so the split comes
    # with the first samples after it; 3 s errs 3.5e-6 there, within ten times: that
    # one waits for the samples after it, and splits on the bridge's own estimate
    for g, at_once in ((400, True), (300, False)):
        tl = Timeline(cfg, cfg.build_error_model())
        for a in range(0, 2000, 100):
            tl.push(f[a:a + 100], a)
            tl.advance()
        tl.push_gap(g)
        tl.push(f[2000 + g:2020 + g], 2000 + g)
        ev = tl.advance()
        splits = [e for e in ev if isinstance(e, Split)]
        assert len(splits) == at_once, g
        if not at_once:
            tl.push(f[2020 + g:3000 + g], 2020 + g)
            splits = [e for e in tl.advance() if isinstance(e, Split)]
        (sp,) = splits
        assert (sp.first, sp.count) == (2000, g)
        why = "tried on the samples before it" if at_once else "would add"
        assert why in sp.reason, sp.reason


@pytest.mark.parametrize("model", MODELS)
def test_the_corruption_test_finds_a_spike_and_nothing_in_clean_records(records, model):
    run = records[model]
    cfg = from_dict(run.nav, "run.nav")
    tl, _ = feed(cfg, run.specific_force)
    assert tl.corrupted == [] and "corrupted" not in tl.missing_kinds
    rng = np.random.default_rng(5)
    noise = float(run.truth["noise_std"]) if np.ndim(run.truth["noise_std"]) == 0 else 1e-10
    for size in (1e-7, 40 * max(noise, 1e-10)):
        f = run.specific_force.copy()
        where = sorted(rng.choice(np.arange(500, 5500), 4, replace=False).tolist())
        for k in where:
            f[k, rng.integers(4), rng.integers(3)] += size * rng.choice([-1, 1])
        tl, ev = feed(cfg, f)
        assert tl.corrupted == where, (size, where)
        assert tl.missing_kinds == {"corrupted": 4}
        bridges = [e for e in ev if isinstance(e, Bridge)]
        assert [(b.first, b.count) for b in bridges] == [(k, 1) for k in where]


@pytest.mark.parametrize("model", MODELS)
def test_the_rate_at_a_part_start_from_the_data(records, model):
    """omega at sample k from the first 3 s: ~|T| / |I| and the coefficients' share."""
    run = records[model]
    cfg = from_dict(run.nav, "run.nav")
    model_ = cfg.build_error_model()
    m = model_.n_params
    for k0 in (100, 1700, 4100):
        f = run.specific_force[k0:k0 + 300]
        d = differences(f) / cfg.arms_m
        rates = np.concatenate([vee(d), vee(model_.q_from_readings(f)).reshape(len(f), -1)],
                               axis=1)
        y = integrate(rates, cfg.sample_step_s, np.zeros(3 + 3 * m), cfg.quadrature_order)
        w0 = initial_rate(cfg, model_, f, y, np.ones(len(f), bool))
        err = np.abs(w0 - run.truth["omega"][k0]).max()
        # T_E left as noise (~3e-6 s^-2 over |I| ~ 0.01-0.3 s^-1) and the arm errors
        # (1e-3 m): within what the matching converges from (tests/test_gaps.py,
        # tests/test_integrity.py start there)
        assert err < 5e-4, (k0, err)


def test_a_stream_may_start_at_any_sample_and_sample_0_may_be_lost(records):
    run = records["paper1993"]
    cfg = from_dict(run.nav, "run.nav")
    f = run.specific_force
    tl, ev = feed(cfg, f, start=100)
    (first, y, present), = parts(ev).values()
    assert first == 100 == tl.first and len(y) == len(f) - 100 and present.all()
    np.testing.assert_array_equal(y[0, :3], 0.0)  # from zero: the rate comes from the data
    # sample 0 lost (a gap before any sample): the part starts after it, or, where the
    # extrapolation to sample 0 is within the limit, at 0 with the told rate
    tl, ev = feed(cfg, f, [(0, 3)], limit=1e-10)  # 3 samples: ~3e-10 s^-1
    (first, y, _), = parts(ev).values()
    assert first == 3 and tl.lost == 3 and tl.runs.listing() == [[0, 3]]
    for limit in (1e-10, BRIDGE_MAX_ERROR):  # 1 sample: ~1e-12 s^-1
        tl, ev = feed(cfg, f, [(0, 1)], limit=limit)
        (first, y, present), = parts(ev).values()
        assert first == 0 and not present[0] and tl.one_sided == 1
        np.testing.assert_array_equal(y[0, :3], cfg.omega0)


def test_samples_out_of_order_are_refused_and_a_jump_is_a_gap(records):
    from gradnav.exceptions import InputError

    run = records["paper1993"]
    cfg = from_dict(run.nav, "run.nav")
    tl = Timeline(cfg, cfg.build_error_model())
    tl.push(run.specific_force[:50], 0)
    with pytest.raises(InputError, match="sample 10: before the next sample 50"):
        tl.push(run.specific_force[10:20], 10)
    tl.push(run.specific_force[60:80], 60)  # 50..59 never came
    assert tl.missing_kinds == {"lost": 10} and tl.n == 80
