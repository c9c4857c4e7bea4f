"""The tyre tracker on synthetic lives: truth plus known errors in, the truth back with its coverage;
exact transition, truncation and forecast; resume equals one pass; a monotone wear model."""

import numpy as np
import pandas as pd
import pytest

from learn.dataset.life import LifePlan, odometer_at_wear
from learn.models.tracker import TrackerConfig, TrackerFileError, TyreTracker, limit_columns
from learn.models.tracker_model import (
    N_STATE,
    RATE,
    D,
    M,
    fit_error_model,
    forecast_odometer,
    ou_moments,
    transition,
    truncate,
)

NEW = 10.76
TAU = 0.18
ERR = {"offset_mean_mm": 0.02, "offset_std_mm": 0.15, "slope_mean": 0.01, "slope_std": 0.02,
       "offset_slope_corr": -0.5, "drive_std_mm": 0.1}
PLAN = LifePlan(end_wear_mm=6.4, installation_drives=20, installation_interval_km=(20, 80),
                drive_interval_km=(400, 1200), phase_km=(5000, 20000), wear_rate_mm_per_1000km=(0.05, 0.2),
                rate_shares={"tyre": 0.35, "driving_style": 0.3, "load": 0.15, "road": 0.2}, gain_drift_pct_rms=0.0)


def bump(w):
    """A common bias of the estimator in wear, without mean or trend over 0-6.4 mm [mm]."""
    return 0.04 * np.sin(2.0 * np.asarray(w))


def synthetic(n_tyres: int, seed: int, err=ERR, trace_std=0.03, bias=None):
    """Drive estimates of tyre lives: truth + common bias g(w) + the tyre's error line u + beta w + drive errors."""
    life = PLAN.draw(seed, n_tyres)
    rng = np.random.default_rng(seed)
    cov = np.array([[err["offset_std_mm"] ** 2, err["offset_slope_corr"] * err["offset_std_mm"] * err["slope_std"]],
                    [0, err["slope_std"] ** 2]])
    cov[1, 0] = cov[0, 1]
    line = rng.multivariate_normal([err["offset_mean_mm"], err["slope_mean"]], cov, n_tyres)[life.tyre]
    e = rng.normal(0, np.hypot(err["drive_std_mm"], trace_std), life.n_drives)
    est = pd.DataFrame({"tyre_id": life.tyre, "drive_id": np.arange(life.n_drives), "odometer_km": life.odometer_km,
                        "tread_depth_mm": NEW - life.wear_mm + line[:, 0] + line[:, 1] * life.wear_mm + e
                        + (bias(life.wear_mm) if bias else 0.0),
                        "tread_depth_std_mm": np.hypot(TAU, trace_std), "true_tread_depth_mm": NEW - life.wear_mm})
    return est, life


def test_transition_is_exact_over_split_intervals():
    ell, sig2 = 10.0, 0.015**2
    F1, Q1 = transition(3.0, ell, sig2)
    F2, Q2 = transition(4.5, ell, sig2)
    F, Q = transition(7.5, ell, sig2)
    np.testing.assert_allclose(F2 @ F1, F, atol=1e-12)
    np.testing.assert_allclose(F2 @ Q1 @ F2.T + Q2, Q, rtol=1e-9, atol=1e-15)
    e, b, v1, _, _ = ou_moments(1e4, ell, sig2)  # far apart: the deviation forgets its start
    assert e < 1e-12 and abs(v1 - sig2) < 1e-15


def test_truncation_gives_the_moments_of_the_truncated_gaussian():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(N_STATE, N_STATE))
    cov = A @ A.T * 0.01
    mean = rng.normal(size=N_STATE) * 0.1
    mean[M], mean[2] = 0.01, -0.02  # the rate m + delta is likely negative
    m, c = truncate(mean, cov, RATE)
    x = rng.multivariate_normal(mean, cov, 400_000)
    x = x[x @ RATE >= 0]
    np.testing.assert_allclose(m, x.mean(0), atol=3e-3)
    np.testing.assert_allclose(c, np.cov(x.T), atol=3e-3)


def test_forecast_quantiles_are_those_of_simulated_crossings():
    ell, sig2 = 10.0, 0.02**2
    mean = np.array([8.0, 0.12, 0.01, 0.0, 0.0])
    cov = np.diag([0.03**2, 0.01**2, 0.01**2, 0.0, 0.0])
    rng = np.random.default_rng(2)
    n, dt, steps = 20000, 0.1, 900  # 90,000 km in 100 km steps
    s = rng.multivariate_normal(mean, cov, n)
    depth, dev, cross = s[:, D].copy(), s[:, 2].copy(), np.full(n, np.inf)
    e, b, v1, v2, c12 = (float(v) for v in ou_moments(dt, ell, sig2))
    L = np.linalg.cholesky(np.array([[v2, c12], [c12, v1]]))
    for k in range(steps):
        n2, n1 = L @ rng.standard_normal((2, n))
        depth = depth - s[:, M] * dt - b * dev - n2
        dev = e * dev + n1
        cross[np.isinf(cross) & (depth <= 5.76)] = (k + 1) * dt * 1000
    got = [forecast_odometer(mean[None], cov[None], 0.0, 5.76, ell, sig2, z)[0] for z in (-1.645, 0.0, 1.645)]
    want = np.quantile(cross, [0.05, 0.5, 0.95])
    np.testing.assert_allclose(got, want, rtol=0.02)
    x = (forecast_odometer(mean[None], np.zeros((1, 5, 5)), 100.0, 5.76, ell, 0.0, 0.0)[0] - 100) / 1000
    assert abs(8.0 - 0.12 * x - 0.01 * ell * (1 - np.exp(-x / ell)) - 5.76) < 1e-9  # no uncertainty: the mean path


def test_error_model_fit_recovers_its_parameters():
    est, life = synthetic(200, seed=3, bias=bump)
    fit = fit_error_model(est["tread_depth_mm"] - est["true_tread_depth_mm"], life.wear_mm, est["tyre_id"],
                          est["tread_depth_std_mm"], TAU)
    assert fit["n_tyres"] == 200
    knots = np.asarray(fit["bias_wear_mm"])
    diff = np.asarray(fit["bias_mm"]) - bump(knots)  # the curve is known up to a line: the lines carry it
    trend = np.polyfit(knots, diff, 1)
    np.testing.assert_allclose(diff - np.polyval(trend, knots), 0.0, atol=0.015)  # 0.5 mm bins, 3 mm period
    assert abs(fit["offset_std_mm"] / ERR["offset_std_mm"] - 1) < 0.15
    assert abs(fit["slope_std"] / ERR["slope_std"] - 1) < 0.25
    assert abs(fit["drive_std_mm"] / ERR["drive_std_mm"] - 1) < 0.05
    assert abs(fit["slope_mean"] + trend[0] - ERR["slope_mean"]) < 0.005 and fit["offset_slope_corr"] < -0.2
    assert abs(fit["offset_mean_mm"] + trend[1] - ERR["offset_mean_mm"]) < 0.03


CONSTANT = {**ERR, "slope_mean": 0.0, "slope_std": 0.0, "offset_slope_corr": 0.0}  # an offset that stays


#: One xdist worker for the module's tests, so that its module-scoped fixtures are made once.
pytestmark = pytest.mark.xdist_group("tracker-lives")


@pytest.fixture(scope="module", params=["constant_offset", "offset_line_and_bias"])
def tracked(request):
    if request.param == "constant_offset":
        est, life = synthetic(60, seed=4, err=CONSTANT)
        config = TrackerConfig(new_depth_mm=NEW, tyre_std_mm=TAU, **CONSTANT)
    else:  # the tracker subtracts the known common bias
        est, life = synthetic(60, seed=4, bias=bump)
        knots = np.linspace(0, 6.4, 33)
        config = TrackerConfig(new_depth_mm=NEW, tyre_std_mm=TAU, **ERR, bias_wear_mm=knots, bias_mm=bump(knots))
    tracker = TyreTracker(config)
    return est, life, tracker, tracker.track(est)[0], tracker.track(est, installation=False)[0]


def test_tracker_fed_truth_plus_known_errors_recovers_it_with_its_coverage(tracked):
    est, life, tracker, out, free = tracked
    truth = est["true_tread_depth_mm"].to_numpy()
    later = life.drive_index >= 20  # after the installation drives
    err, raw = out["tread_depth_mm"].to_numpy() - truth, est["tread_depth_mm"].to_numpy() - truth
    inside = (out["tread_depth_lo_mm"] <= truth) & (truth <= out["tread_depth_hi_mm"])
    assert 0.85 <= inside[later].mean() <= 0.95
    rmse = np.sqrt(np.mean(err[later] ** 2))
    # a constant offset is learned from the installation drives; a slope in wear only partly
    assert rmse < (0.4 if tracker.config.slope_std == 0 else 0.6) * np.sqrt(np.mean(raw[later] ** 2))
    free_inside = (free["tread_depth_lo_mm"] <= truth) & (truth <= free["tread_depth_hi_mm"])
    assert 0.85 <= free_inside[later].mean() <= 0.97  # honest without installation, just wider
    assert np.sqrt(np.mean((free["tread_depth_mm"].to_numpy() - truth)[later] ** 2)) > 1.3 * rmse
    rate_err = out["wear_rate_mm_per_1000km"].to_numpy() - life.wear_rate_mm_per_1000km
    assert np.sqrt(np.mean(rate_err[later] ** 2)) < 0.03
    at = np.array([odometer_at_wear(t, 5.0) for t in life.tyres])[life.tyre]
    med, lo, hi = (out[c].to_numpy() for c in limit_columns(5.0))
    ahead = later & (at > life.odometer_km)
    assert 0.8 <= np.mean(((lo <= at) & (at <= hi))[ahead]) <= 0.99
    assert np.all(lo[ahead] <= med[ahead]) and np.all(med[ahead] <= hi[ahead])


def test_rates_are_never_negative_and_the_smoothed_path_never_rises(tracked):
    est, life, tracker, out, _ = tracked
    assert (out["wear_rate_mm_per_1000km"] >= -1e-12).all()
    growing = pd.DataFrame({"tyre_id": 0, "drive_id": np.arange(40), "odometer_km": np.arange(40) * 500.0,
                            "tread_depth_mm": NEW + np.arange(40) * 0.02, "tread_depth_std_mm": 0.2})
    rows, states = tracker.track(growing, keep_history=True)  # a tyre whose estimates grow
    assert (rows["wear_rate_mm_per_1000km"] >= -1e-12).all()
    assert (rows[limit_columns(5.0)[0]] >= rows["odometer_km"]).all()
    smooth = tracker.smooth(states["0"])
    assert (np.diff(smooth["tread_depth_mm"]) <= 1e-12).all()
    one = est[est["tyre_id"] == 1]
    _, st = tracker.track(one, keep_history=True)
    path = tracker.smooth(st["1"])
    assert (np.diff(path["tread_depth_mm"]) <= 1e-12).all() and len(path) == len(one)
    assert np.sqrt(np.mean((path["tread_depth_mm"].to_numpy() - one["true_tread_depth_mm"].to_numpy()) ** 2)) < 0.1


def test_resume_from_saved_states_equals_one_pass(tracked, tmp_path):
    est, _, tracker, out, _ = tracked
    sub = est[est["tyre_id"] < 6]
    cut = sub.groupby("tyre_id")["odometer_km"].transform(lambda x: x.quantile(0.4))
    first, later = sub[sub["odometer_km"] <= cut], sub[sub["odometer_km"] > cut]
    _, states = tracker.track(first)
    TyreTracker.save_states(states, tmp_path / "s.json")
    tracker.save(tmp_path / "tracker.json")
    resumed = TyreTracker.load(tmp_path / "tracker.json")
    rows, _ = resumed.track(later, TyreTracker.load_states(tmp_path / "s.json"))
    whole = out.set_index("drive_id").loc[later["drive_id"]].reset_index()
    pd.testing.assert_frame_equal(rows.reset_index(drop=True), whole[rows.columns], check_exact=True)
    with pytest.raises(ValueError, match="odometer order"):
        resumed.track(first.iloc[:3], TyreTracker.load_states(tmp_path / "s.json"))


def test_installation_drives_pin_the_offset(tracked):
    _, life, _, out, _ = tracked
    sd = out["offset_std_mm"].to_numpy()
    at = [np.median(sd[life.drive_index == k]) for k in (0, 4, 19)]
    assert at[0] > at[1] > at[2] and at[2] < 0.5 * ERR["offset_std_mm"]
    assert (out["offset_mm"].to_numpy()[life.drive_index == 19] != ERR["offset_mean_mm"]).all()


@pytest.mark.parametrize("kw, key", [({"limits_wear_mm": (11.0,)}, "limits_wear_mm"),
                                     ({"rate_prior_mm_per_1000km": (0.1, 0.0)}, "rate_prior"),
                                     ({"slope_std": -1.0}, "slope_std")])
def test_bad_settings_name_the_key(kw, key):
    with pytest.raises(ValueError, match=key):
        TrackerConfig(new_depth_mm=NEW, tyre_std_mm=TAU, **kw)


def test_not_a_tracker_file_is_refused(tmp_path):
    (tmp_path / "x.json").write_text('{"kind": "something"}')
    with pytest.raises(TrackerFileError, match="not a tracker"):
        TyreTracker.load(tmp_path / "x.json")


def test_a_drive_is_denoised_with_the_tau_of_the_estimator_that_answered():
    """A drive the fusion answered has the fusion's tau: its per-revolution part s^2 - tau_f^2, not
    s^2 - tau^2 of the headline estimator (which would count the fusion's larger tyre error as noise
    that the drive's own revolutions carry)."""
    drives = pd.DataFrame({"tyre_id": ["a", "a"], "drive_id": [1, 2], "odometer_km": [100.0, 900.0],
                           "tread_depth_mm": [10.6, 10.5], "tread_depth_std_mm": [0.52, 0.52]})
    common = dict(new_depth_mm=10.76, offset_std_mm=0.3, drive_std_mm=0.01, min_drive_std_mm=0.001)
    mixed = TyreTracker(TrackerConfig(tyre_std_mm=0.4, fallback_tyre_std_mm=0.5, **common))
    sd = {who: mixed.track(drives.assign(estimator=who))[0]["tread_depth_std_mm"].to_numpy()
          for who in ("fusion", "strata")}
    as_fusion = TyreTracker(TrackerConfig(tyre_std_mm=0.5, **common)).track(drives)[0]["tread_depth_std_mm"]
    as_strata = TyreTracker(TrackerConfig(tyre_std_mm=0.4, **common)).track(drives)[0]["tread_depth_std_mm"]
    np.testing.assert_allclose(sd["fusion"], as_fusion, rtol=1e-12)
    np.testing.assert_allclose(sd["strata"], as_strata, rtol=1e-12)
    assert sd["fusion"][1] < sd["strata"][1]  # less of its std is the drive's own noise (drive 1: new, known)
