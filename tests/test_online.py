"""The online navigator (gradnav.live.online) against the batch smoother and the truth."""

import copy
import tracemalloc

import numpy as np
import pytest
from _support import ROOT

from gradnav.attitude import azimuth_error_arcmin, vertical_error_arcsec
from gradnav.estimation.linear import solve_linear
from gradnav.estimation.navconfig import from_dict
from gradnav.estimation.navigator import estimate
from gradnav.estimation.timeline import MAX_BRIDGE_WIDTH
from gradnav.live.online import OnlineNavigator, WalkSRIF
from gradnav.solution import NavStatus


def test_srif_equals_the_batch_linear_solution():
    """A random linear walk problem with priors, step means and per-step Q: rounding only."""
    rng = np.random.default_rng(4)
    n, e, p = 60, 6, 5
    jw = rng.normal(size=(n, e, 3))
    jt = rng.normal(size=(n, e, p))
    r = rng.normal(size=(n, e))
    a = rng.normal(size=(n - 1, 3, 3))
    q = a @ np.swapaxes(a, 1, 2) + 0.5 * np.eye(3)
    m = rng.normal(size=(n - 1, 3))
    prior = np.array([0.0, 2.0, 0.0, 0.5, 3.0])
    now = rng.normal(size=p)
    missing = {7, 30, 31}
    r_in = r.copy()
    jw_in, jt_in = jw.copy(), jt.copy()
    for k in missing:  # missing samples: no rows (solve_linear: zero rows)
        jw_in[k] = jt_in[k] = r_in[k] = 0.0
    ref = solve_linear(jw_in, jt_in, r_in, np.linalg.inv(q), m, prior, now)
    f = WalkSRIF(p, prior, now)
    for k in range(n):
        s = np.linalg.cholesky(np.linalg.inv(q[k - 1])).T if k else None
        rows = None if k in missing else np.column_stack([jw[k], jt[k], r[k]])
        f.update(rows, s, m[k - 1] if k else None)
    w, theta = f.estimate()
    np.testing.assert_allclose(theta, ref.theta, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(w, ref.w[-1], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.covariance()[3:, 3:], ref.theta_cov, rtol=1e-9, atol=1e-14)


SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def records():
    """The §7 record (150 s) per seed: the batch smoothed fit and the online answer."""
    from testbed.world.simulation import simulate

    out = {}
    for seed in SEEDS:
        run = simulate(ROOT / "models" / "paper1993.xml", duration=150.0, seed=seed)
        cfg = from_dict(run.nav, "run.nav")
        batch = estimate(cfg, run.t, run.specific_force, methods=("whole_record", "smoothed"))
        nav = OnlineNavigator(cfg)  # ALIGNING until 1' of azimuth (~5' at 10 s)
        statuses = []
        for a in range(0, len(run.t), 50):  # 0.5 s at a time, answer after each
            nav.push_many(run.t[a:a + 50], run.specific_force[a:a + 50])
            sol = nav.solution()
            statuses.append((sol.sample, sol.status, sol.sigma_azimuth_arcmin))
        nav.finish()
        out[seed] = (run, batch, nav, statuses)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_end_of_record_matches_the_batch_smoothed_fit(records, seed):
    run, batch, nav, _ = records[seed]
    b = batch.methods["smoothed"]
    sig = b.sigma
    n = len(run.t)
    assert nav.sample == n - 1 and nav.n_samples == n
    online = nav.sigma()
    # within half a sigma of the batch: the attitude at the last sample ...
    assert vertical_error_arcsec(nav.mat_je, b.mat_je) < 0.5 * sig["vertical_arcsec"]
    assert abs(azimuth_error_arcmin(nav.mat_je, b.mat_je)) < 0.5 * sig["azimuth_arcmin"]
    # ... Delta omega0 and the coefficients
    assert np.all(np.abs(nav.theta[:3] - b.delta_omega0) < 0.5 * sig["delta_omega0"])
    rho = nav.model.report(nav.theta[3:6])["rho"]
    assert np.all(np.abs(rho - b.coefficients["rho"]) < 0.5 * sig["rho_m"])
    # the sigmas themselves agree (the noise level is the start-up's: a few %)
    for key in ("vertical_arcsec", "azimuth_arcmin"):
        assert online[key] == pytest.approx(sig[key], rel=0.1)
    np.testing.assert_allclose(online["delta_omega0"], sig["delta_omega0"], rtol=0.1)
    # against the truth within 3 of its own sigma
    c_end = run.truth["mat_je"][-1]
    assert vertical_error_arcsec(nav.mat_je, c_end) < 3 * online["vertical_arcsec"]
    assert abs(azimuth_error_arcmin(nav.mat_je, c_end)) < 3 * online["azimuth_arcmin"]
    assert np.all(np.abs(nav.theta[:3] - run.truth["delta_omega0"])
                  < 3 * online["delta_omega0"])
    rate_err = nav.rate - run.truth["omega"][-1]
    assert np.all(np.abs(rate_err) < 3 * np.sqrt(online["delta_omega0"] ** 2 + 4e-20))


@pytest.mark.slow
def test_status_goes_initialising_aligning_navigating_and_sigma_shrinks(records):
    _, _, nav, statuses = records[0]
    kinds = [s for _, s, _ in statuses]
    first = {st: kinds.index(st) for st in set(kinds)}
    assert set(kinds) == {NavStatus.INITIALISING, NavStatus.ALIGNING, NavStatus.NAVIGATING}
    assert first[NavStatus.INITIALISING] == 0
    assert first[NavStatus.INITIALISING] < first[NavStatus.ALIGNING] < first[NavStatus.NAVIGATING]
    # no going back once navigating
    assert all(k == NavStatus.NAVIGATING for k in kinds[first[NavStatus.NAVIGATING]:])
    az = np.array([a for _, s, a in statuses if s != NavStatus.INITIALISING])
    assert az[0] > 1.0 > az[-1]
    assert az[-1] < 0.1 * az[0]
    # sigma shrinks: every 10 s smaller than 10 s before
    every = az[::20]
    assert np.all(np.diff(every) < 0)
    samples = [k for k, _, _ in statuses]
    assert np.all(np.diff(samples) >= 0)
    assert nav.solution().status == NavStatus.NAVIGATING


@pytest.mark.slow
def test_a_gap_in_the_middle(records):
    """A 30-sample burst at 60 s: DEGRADED for a while, the end still within 3 sigma."""
    run, batch, _, _ = records[1]
    cfg = from_dict(run.nav, "run.nav")
    a, g = 6000, 30
    nav = OnlineNavigator(cfg, degraded_s=5.0)
    seen = []
    for lo in range(0, len(run.t), 100):
        hi = min(lo + 100, len(run.t))
        if lo <= a < hi:
            nav.push_many(run.t[lo:a], run.specific_force[lo:a])
            nav.push_gap(g)
            nav.push_many(run.t[a + g:hi], run.specific_force[a + g:hi])
        else:
            nav.push_many(run.t[lo:hi], run.specific_force[lo:hi])
        sol = nav.solution()
        seen.append((sol.sample, sol.status))
    nav.finish()
    degraded = [k for k, s in seen if s == NavStatus.DEGRADED]
    assert degraded and min(degraded) < a + g + 200 and max(degraded) <= a + g + 500 + 100
    assert seen[-1][1] == NavStatus.NAVIGATING
    assert nav.bridges_made == 1
    sig = nav.sigma()
    c_end = run.truth["mat_je"][-1]
    assert vertical_error_arcsec(nav.mat_je, c_end) < 3 * sig["vertical_arcsec"]
    assert abs(azimuth_error_arcmin(nav.mat_je, c_end)) < 3 * sig["azimuth_arcmin"]
    assert np.all(np.abs(nav.theta[:3] - run.truth["delta_omega0"]) < 3 * sig["delta_omega0"])
    # and still close to the gap-free batch fit
    b = batch.methods["smoothed"]
    assert abs(azimuth_error_arcmin(nav.mat_je, b.mat_je)) < 0.5 * b.sigma["azimuth_arcmin"]


@pytest.mark.slow
def test_memory_is_constant_in_the_record_length(records):
    """tracemalloc peak while pushing 30 s and 120 s after the start-up: no growth."""
    run, _, _, _ = records[2]
    cfg = from_dict(run.nav, "run.nav")
    peaks = []
    for seconds in (30, 120):
        nav = OnlineNavigator(cfg)
        start = 2000  # 20 s: the start-up is done
        nav.push_many(run.t[:start], run.specific_force[:start])
        end = start + seconds * 100
        t, f = run.t[start:end].copy(), run.specific_force[start:end].copy()
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        for lo in range(0, len(t), 100):
            nav.push_many(t[lo:lo + 100], f[lo:lo + 100])
        cur, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        peaks.append((cur - base, peak - base))
    (c30, p30), (c120, p120) = peaks
    assert abs(p120 - p30) < 200_000, peaks  # 90 s more would be ~60 MB at 7 KB a sample
    assert abs(c120 - c30) < 100_000, peaks


@pytest.mark.slow
def test_push_one_at_a_time_is_push_many_a_block_at_a_time(records):
    """push() checks each sample at once and takes them in a block at a time."""
    from gradnav.exceptions import InputError

    run = records[0][0]
    cfg = from_dict(run.nav, "run.nav")
    n = 3001
    one, blocks = OnlineNavigator(cfg), OnlineNavigator(cfg)
    for k in range(n):
        one.push(run.t[k], run.specific_force[k])
    assert one.n_samples == n
    with pytest.raises(InputError, match=f"sample {n}: time"):
        one.push(run.t[n + 1], run.specific_force[n + 1])  # sample n skipped
    with pytest.raises(ValueError, match="shape"):
        one.push(run.t[n], run.specific_force[n, :3])
    step = 32  # the default block
    for lo in range(0, n // step * step, step):
        blocks.push_many(run.t[lo:lo + step], run.specific_force[lo:lo + step])
    blocks.push_many(run.t[n // step * step:n], run.specific_force[n // step * step:n])
    assert one.sample == blocks.sample > n - 60
    np.testing.assert_array_equal(one.mat_je, blocks.mat_je)
    np.testing.assert_array_equal(one.theta, blocks.theta)
    assert one.solution() is one.solution()  # nothing new: the same answer


def _online_health(cfg, run, pieces):
    """Feed ``pieces`` (("samples", lo, hi) | ("gap", count, reason, nms)) online and batch.

    Returns the online navigator, its (sample, status) after each piece, and the batch
    Navigator's health for the same input (the oracle of the counts).
    """
    from gradnav.estimation.navigator import Navigator

    nav, batch = OnlineNavigator(cfg, degraded_s=5.0), Navigator(cfg, methods=("whole_record",))
    seen = []
    for piece in pieces:
        if piece[0] == "gap":
            _, count, reason, nms = piece
            nav.push_gap(count, reason, nms)
            batch.push_gap(count, reason, nms)
            continue
        _, lo, hi = piece
        for a in range(lo, hi, 100):
            b = min(a + 100, hi)
            nav.push_many(run.t[a:b], run.specific_force[a:b])
            batch.push_many(run.t[a:b], run.specific_force[a:b])
            sol = nav.solution()
            seen.append((sol.sample, sol.status))
    nav.finish()
    return nav, seen, batch.result().health


@pytest.mark.slow
def test_gap_reasons_are_kept_in_health(records):
    """Lost, invalid and saturated samples: counted by reason, as the batch navigator does."""
    run, batch, _, _ = records[1]
    cfg = from_dict(run.nav, "run.nav")
    n = len(run.t)
    pieces = [("samples", 0, 4000), ("gap", 2, "lost", ()), ("samples", 4002, 6000),
              ("gap", 3, "invalid", (1,)), ("samples", 6003, 9000),
              ("gap", 1, "saturated", (1, 3)), ("samples", 9001, n)]
    nav, seen, oracle = _online_health(cfg, run, pieces)
    h = nav.health
    assert h["missing_by_kind"] == oracle["missing_by_kind"] == {
        "lost": 2, "invalid": 3, "saturated": 1}
    assert h["lost_samples"] == oracle["lost_samples"] == 6
    assert h["gap_count"] == oracle["gap_count"] == 3
    assert h["bridges"] == nav.bridges_made == 3
    assert h["flagged_newtonmeters"] == [1, 3]
    assert h["frozen_newtonmeters"] == [] and h["fault"] is None
    assert any(s == NavStatus.DEGRADED for _, s in seen)
    assert seen[-1][1] == NavStatus.NAVIGATING
    b = batch.methods["smoothed"]
    assert abs(azimuth_error_arcmin(nav.mat_je, b.mat_je)) < 0.5 * b.sigma["azimuth_arcmin"]


@pytest.mark.slow
def test_a_frozen_newtonmeter_is_missing_measurements(records):
    """Newtonmeter 2 repeats its reading for 39 samples at 70 s: found, bridged, DEGRADED."""
    run, batch, _, _ = records[2]
    cfg = from_dict(run.nav, "run.nav")
    a, reps = 7000, 39
    frozen = copy.deepcopy(run)
    frozen.specific_force = run.specific_force.copy()
    frozen.specific_force[a + 1:a + 1 + reps, 2] = run.specific_force[a, 2]
    nav, seen, oracle = _online_health(cfg, frozen, [("samples", 0, len(run.t))])
    h = nav.health
    assert h["frozen_newtonmeters"] == [2] and h["frozen_now"] == []
    assert h["missing_by_kind"] == oracle["missing_by_kind"] == {"frozen": reps}
    assert h["lost_samples"] == oracle["lost_samples"] == reps
    assert h["gap_count"] == oracle["gap_count"] == 1
    assert h["bridges"] == 1 and h["fault"] is None
    assert oracle["newtonmeters"][2]["degraded"]
    degraded = [k for k, s in seen if s == NavStatus.DEGRADED]
    # from when it is found (the answer lags the newest sample by up to a piece)
    assert degraded and a - 100 < min(degraded) < a + reps + 200
    assert max(degraded) <= a + reps + 500 + 100
    assert seen[-1][1] == NavStatus.NAVIGATING
    sig, c_end = nav.sigma(), run.truth["mat_je"][-1]
    assert vertical_error_arcsec(nav.mat_je, c_end) < 3 * sig["vertical_arcsec"]
    assert abs(azimuth_error_arcmin(nav.mat_je, c_end)) < 3 * sig["azimuth_arcmin"]
    b = batch.methods["smoothed"]
    assert abs(azimuth_error_arcmin(nav.mat_je, b.mat_je)) < 0.5 * b.sigma["azimuth_arcmin"]


def _within(nav, truth, k=3.0):
    sig, c = nav.sigma(), truth["mat_je"][nav.sample]
    return (vertical_error_arcsec(nav.mat_je, c) < k * sig["vertical_arcsec"]
            and abs(azimuth_error_arcmin(nav.mat_je, c)) < k * sig["azimuth_arcmin"])


@pytest.mark.slow
def test_what_cannot_be_bridged_splits_and_the_navigator_starts_again(records):
    run = records[0][0]
    cfg = from_dict(run.nav, "run.nav")
    t, f = run.t, run.specific_force
    # one gap longer than any bridge: initialising again, saying why, with the constants
    nav = OnlineNavigator(cfg)
    nav.push_many(t[:1500], f[:1500])
    theta = nav.theta
    nav.push_gap(MAX_BRIDGE_WIDTH + 1)
    assert nav.status == NavStatus.INITIALISING == nav.solution().status
    assert not nav.solution().has_attitude
    why = nav.health["status_reason"]
    assert why.startswith(f"re-initialising after {MAX_BRIDGE_WIDTH + 1} samples missing "
                          "from sample 1500") and "longer than a bridge covers" in why
    k = 1500 + MAX_BRIDGE_WIDTH + 1
    nav.push_many(t[k:k + 250], f[k:k + 250])  # fewer than the re-initialisation takes
    assert nav.status == NavStatus.INITIALISING and nav.n_samples == k + 250
    nav.push_many(t[k + 250:k + 2000], f[k + 250:k + 2000])
    assert nav.status == NavStatus.ALIGNING and nav.health["starts"] == 2
    assert nav.sample > k + 1900 and _within(nav, run.truth)
    # what stays constant was carried: rho as well known as before the gap, or better
    cov = nav.covariance
    assert np.all(np.sqrt(np.diag(cov)[3:6]) < 2e-9)
    np.testing.assert_allclose(nav.theta[3:6], theta[3:6], atol=5e-9)
    assert nav.health["split_count"] == 1 and nav.health["fault"] is None
    # many short gaps in a row, longer than a bridge covers in all: one split
    nav = OnlineNavigator(cfg)
    nav.push_many(t[:1500], f[:1500])
    for _ in range(MAX_BRIDGE_WIDTH):
        nav.push_gap(1)
    nav.push_gap(1, "invalid", (0,))
    nav.push_many(t[2501:2700], f[2501:2700])
    assert nav.status == NavStatus.INITIALISING
    assert nav.health["missing_by_kind"] == {"lost": MAX_BRIDGE_WIDTH, "invalid": 1}
    assert nav.health["split_count"] == 1
    # a newtonmeter frozen for longer: FAULT while it lasts, naming it
    g = f[:3000].copy()
    g[1001:2500, 0] = g[1000, 0]
    nav = OnlineNavigator(cfg)
    nav.push_many(t[:2400], g[:2400])
    assert nav.status == NavStatus.FAULT and nav.fault.startswith("newtonmeter 0 frozen")
    assert nav.health["frozen_now"] == [0] == nav.health["frozen_newtonmeters"]
    nav.push_many(t[2400:3000], g[2400:3000])
    assert nav.status == NavStatus.ALIGNING and nav.health["frozen_now"] == []
    assert _within(nav, run.truth)


def test_srif_noise_and_a_full_prior_against_the_covariance_form():
    """add_noise is P + G Q G' on the constants' covariance; a full prior is its inverse."""
    rng = np.random.default_rng(11)
    p = 5
    a = rng.normal(size=(p, p))
    info = a @ a.T + 0.1 * np.eye(p)
    mean = rng.normal(size=p)
    f = WalkSRIF(p, info, np.zeros(p), mean)
    np.testing.assert_allclose(f.covariance()[3:, 3:], np.linalg.inv(info), rtol=1e-9)
    np.testing.assert_allclose(f.estimate()[1], mean, rtol=1e-9, atol=1e-12)
    s = np.linalg.cholesky(np.linalg.inv(0.2 * np.eye(3))).T
    for _ in range(3):  # a few samples, so the walk's rows exist
        f.update(np.column_stack([rng.normal(size=(6, 3)), rng.normal(size=(6, p)),
                                  rng.normal(size=6)]), s)
    before = f.covariance()
    _, th = f.estimate()
    q = np.diag([0.3, 0.5, 0.7])
    f.add_noise(np.array([1, 2, 3]), q)
    after = f.covariance()
    g = np.zeros((3 + p, 3))
    g[4:7] = np.eye(3)
    np.testing.assert_allclose(after, before + g @ q @ g.T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(f.estimate()[1], th, rtol=1e-9, atol=1e-12)  # mean kept


def test_srif_update_returns_what_each_sample_adds_to_the_least_squares_cost():
    """The oracle: the minimum of the stacked problem by lstsq, after every sample."""
    rng = np.random.default_rng(7)
    n, e, p = 12, 6, 4
    jw, jt, r = rng.normal(size=(n, e, 3)), rng.normal(size=(n, e, p)), rng.normal(size=(n, e))
    prior = np.array([0.5, 0.0, 2.0, 0.0])
    s = np.linalg.cholesky(np.linalg.inv(0.3 * np.eye(3))).T
    f = WalkSRIF(p, prior)
    total = 0.0
    for k in range(n):
        total += f.update(np.column_stack([jw[k], jt[k], r[k]]), s if k else None)
        # x = (w_1 .. w_k, theta), w_0 = 0: rows of the samples, the steps, the prior
        nx = 3 * k + p
        a, b = [], []
        for i in range(k + 1):
            row = np.zeros((e, nx))
            if i:
                row[:, 3 * (i - 1):3 * i] = jw[i]
            row[:, 3 * k:] = jt[i]
            a.append(row)
            b.append(r[i])
        for i in range(1, k + 1):  # the step w_i - w_(i-1), weighted by s
            row = np.zeros((3, nx))
            row[:, 3 * (i - 1):3 * i] = s
            if i > 1:
                row[:, 3 * (i - 2):3 * (i - 1)] = -s
            a.append(row)
            b.append(np.zeros(3))
        a.append(np.column_stack([np.zeros((p, 3 * k)), np.diag(np.sqrt(prior))]))
        b.append(np.zeros(p))
        a_, b_ = np.vstack(a), np.concatenate(b)
        x = np.linalg.lstsq(a_, b_, rcond=None)[0]
        assert total == pytest.approx(float(np.sum((a_ @ x - b_) ** 2)), rel=1e-9)


@pytest.mark.slow
def test_a_reading_spike_is_removed_before_omega_star(records):
    """One reading off by 1e-7 m/s^2 at sample 3000 (a CRC-8 collision would do it)."""
    import gradnav.estimation.timeline as timeline

    run = records[0][0]
    cfg = from_dict(run.nav, "run.nav")
    t, f = run.t[:4000], run.specific_force[:4000].copy()
    clean = OnlineNavigator(cfg)
    clean.push_many(t, f)
    clean.finish()
    # chi-square with 6 degrees of freedom over 6: its largest of 4000 is ~5
    assert clean.status != NavStatus.FAULT and clean.health["residual_per_row_max"] < 10
    assert clean.health["corrupted_samples"] == []
    f[3000, 1, 2] += 1e-7
    nav = OnlineNavigator(cfg)
    seen = set()
    for lo in range(0, 4000, 50):
        nav.push_many(t[lo:lo + 50], f[lo:lo + 50])
        seen.add(nav.solution().status)
    nav.finish()
    # found, dropped and bridged: never a fault, the answer within its sigma, as clean
    assert nav.health["corrupted_samples"] == [3000]
    assert nav.health["missing_by_kind"] == {"corrupted": 1} and nav.health["bridges"] == 1
    assert NavStatus.FAULT not in seen and nav.status != NavStatus.FAULT
    assert nav.health["residual_per_row_max"] < 10 and _within(nav, run.truth)
    sig = nav.sigma()
    assert vertical_error_arcsec(nav.mat_je, clean.mat_je) < 0.1 * sig["vertical_arcsec"]
    # what the test keeps out: the spike integrated, the residual test stops the track
    # (the answer would have been beyond 3 sigma), and it starts again after it
    blind = OnlineNavigator(cfg)
    limit, timeline.OUTLIER_SIGMAS = timeline.OUTLIER_SIGMAS, np.inf
    try:
        statuses = []
        for lo in range(0, 4000, 50):
            blind.push_many(t[lo:lo + 50], f[lo:lo + 50])
            statuses.append(blind.solution().status)
        blind.finish()
    finally:
        timeline.OUTLIER_SIGMAS = limit
    assert NavStatus.FAULT in statuses and blind.health["starts"] == 2
    assert statuses[-1] != NavStatus.FAULT and blind.solution().has_attitude
    assert _within(blind, run.truth)


@pytest.mark.parametrize("after", [1, 5])
def test_srif_constants_added_later_are_constants_with_zero_columns_before(after):
    """add_constants: the oracle is the filter that had them from the start, its rows
    zero in their columns until then, its prior theirs (estimate, covariance, cost)."""
    rng = np.random.default_rng(3)
    p, k, n = 4, 2, 9
    prior = np.array([0.5, 0.0, 2.0, 0.3])
    extra = np.array([4.0, 0.7])
    s = np.linalg.cholesky(np.linalg.inv(0.3 * np.eye(3))).T
    rows = rng.normal(size=(n, 6, 3 + p + k + 1))
    rows[:after, :, 3 + p:3 + p + k] = 0.0
    late, whole = WalkSRIF(p, prior), WalkSRIF(p + k, np.concatenate([prior, extra]))
    for i in range(n):
        if i == after:
            late.add_constants(extra)
        r = rows[i] if i >= after else np.delete(rows[i], np.s_[3 + p:3 + p + k], axis=1)
        cost_late = late.update(r, s if i else None)
        cost_whole = whole.update(rows[i], s if i else None)
        assert cost_late == pytest.approx(cost_whole, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(late.covariance(), whole.covariance(), rtol=1e-9, atol=1e-12)
    for a, b in zip(late.estimate(), whole.estimate(), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
