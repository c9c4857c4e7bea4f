"""Sensor model: each error term has the configured size and shape."""

import numpy as np
import pytest

from learn.config import ConfigError
from learn.dataset.sensor import SensorModel

K = 512
PHI = -np.pi + 2 * np.pi * np.arange(K) / K


def band_limited(n, rng, harmonics=20):
    """Random band-limited traces of a few hundred microstrain [-]."""
    k = np.arange(1, harmonics + 1)
    a = rng.standard_normal((n, harmonics)) * 300e-6 / k
    b = rng.standard_normal((n, harmonics)) * 300e-6 / k
    return a @ np.cos(np.outer(k, PHI)) + b @ np.sin(np.outer(k, PHI))


@pytest.fixture
def clean():
    return band_limited(400, np.random.default_rng(3))


def test_ideal_sensor_is_identity(clean):
    m, lab = SensorModel().apply(clean, np.full(400, 50.0), np.random.default_rng(0))
    assert m.dtype == np.float32
    np.testing.assert_array_equal(m, clean.astype(np.float32))
    assert np.all(lab["sensor_gain"] == 1) and np.all(lab["trigger_jitter_deg"] == 0)


def test_gain_offset_drift_follow_their_labels(clean):
    s = SensorModel(gain_error_pct_rms=2.0, offset_ue_rms=30.0, drift_ue_rms=10.0)
    m, lab = s.apply(clean, np.full(400, 50.0), np.random.default_rng(1))
    ramp = np.arange(K) / K - 0.5
    expect = (lab["sensor_gain"][:, None] * clean + 1e-6 * lab["sensor_offset_ue"][:, None]
              + 1e-6 * lab["sensor_drift_ue"][:, None] * ramp)
    np.testing.assert_allclose(m, expect, rtol=0, atol=1e-9)
    assert np.std(lab["sensor_gain"] - 1) == pytest.approx(0.02, rel=0.15)
    assert np.std(lab["sensor_offset_ue"]) == pytest.approx(30.0, rel=0.15)


def test_white_noise_rms(clean):
    m, _ = SensorModel(noise_ue_rms=5.0).apply(clean, np.full(400, 50.0), np.random.default_rng(2))
    resid = (m - clean) * 1e6
    assert np.sqrt(np.mean(resid**2)) == pytest.approx(5.0, rel=0.02)
    spectrum = np.abs(np.fft.rfft(resid, axis=1)) ** 2  # white: flat across frequency
    lo, hi = spectrum[:, 1:K // 4].mean(), spectrum[:, K // 4:-1].mean()
    assert lo == pytest.approx(hi, rel=0.05)


def test_trigger_jitter_is_an_exact_angle_shift():
    phi_shift = np.deg2rad(0.3)
    clean = np.cos(3 * PHI)[None, :] * np.ones((2000, 1))
    m, lab = SensorModel(trigger_jitter_deg_rms=0.3).apply(clean, np.full(2000, 50.0),
                                                           np.random.default_rng(4), band_limit=10)
    delta = np.deg2rad(lab["trigger_jitter_deg"])
    np.testing.assert_allclose(m, np.cos(3 * (PHI[None, :] + delta[:, None])), atol=1e-6)
    assert np.std(delta) == pytest.approx(phi_shift, rel=0.1)


def test_time_sampling_converges_to_the_clean_trace(clean):
    omega = np.linspace(20.0, 100.0, 400)  # rad/s
    fine, lab = SensorModel(sample_rate_Hz=200_000.0).apply(clean, omega, np.random.default_rng(5))
    assert np.all((lab["sample_phase"] >= 0) & (lab["sample_phase"] < 1))
    np.testing.assert_allclose(fine, clean, rtol=0, atol=2e-6)
    coarse, _ = SensorModel(sample_rate_Hz=5_000.0).apply(clean, omega, np.random.default_rng(5))
    err_fine = np.abs(fine - clean).max()
    err_coarse = np.abs(coarse - clean).max()
    assert err_coarse > 5 * err_fine  # linear interpolation between time samples


def test_sampled_noise_is_per_time_sample(clean):
    omega = np.full(400, 60.0)  # 9.5 rev/s: 5 kHz gives ~520 samples per revolution
    m, _ = SensorModel(noise_ue_rms=5.0, sample_rate_Hz=5000.0).apply(clean, omega,
                                                                      np.random.default_rng(6))
    resid = (m - SensorModel(sample_rate_Hz=5000.0).apply(clean, omega, np.random.default_rng(6))[0])
    rms = np.sqrt(np.mean((resid * 1e6) ** 2))
    assert 0.7 * 5.0 < rms < 5.0  # interpolating between samples averages some noise away


def test_draws_are_reproducible(clean):
    s = SensorModel(noise_ue_rms=5, gain_error_pct_rms=1, offset_ue_rms=20, drift_ue_rms=2,
                    trigger_jitter_deg_rms=0.2)
    a, _ = s.apply(clean, np.full(400, 50.0), np.random.default_rng(9), band_limit=20)
    b, _ = s.apply(clean, np.full(400, 50.0), np.random.default_rng(9), band_limit=20)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("key", ["noise_ue_rms", "gain_error_pct_rms", "offset_ue_rms",
                                 "drift_ue_rms", "trigger_jitter_deg_rms", "sample_rate_Hz"])
def test_negative_levels_are_rejected(key):
    cfg = {k: 0.0 for k in ["noise_ue_rms", "gain_error_pct_rms", "offset_ue_rms", "drift_ue_rms",
                            "trigger_jitter_deg_rms"]}
    cfg["sample_rate_Hz"] = None
    cfg[key] = -1.0
    with pytest.raises(ConfigError, match=f"sensor.{key}"):
        SensorModel.from_config(cfg)


def test_given_gain_and_offset_are_used_and_not_drawn(clean):
    """One gauge per tyre: gain and offset come in, the per-revolution terms are still drawn."""
    s = SensorModel(gain_error_pct_rms=2.0, offset_ue_rms=30.0, drift_ue_rms=10.0, trigger_jitter_deg_rms=0.2)
    gain, offset = np.full(400, 1.013), np.full(400, -25e-6)
    m, lab = s.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain, offset=offset)
    np.testing.assert_array_equal(lab["sensor_gain"], gain)
    np.testing.assert_allclose(lab["sensor_offset_ue"], -25.0)
    assert np.std(lab["sensor_drift_ue"]) > 5 and np.std(lab["trigger_jitter_deg"]) > 0.1
    ramp = np.arange(K) / K - 0.5
    no_jitter = SensorModel(drift_ue_rms=10.0, gain_error_pct_rms=2.0, offset_ue_rms=30.0)
    m2, lab2 = no_jitter.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain, offset=offset)
    expect = 1.013 * clean - 25e-6 + 1e-6 * lab2["sensor_drift_ue"][:, None] * ramp
    np.testing.assert_allclose(m2, expect, rtol=0, atol=1e-9)
    # Without them the drawn gain and offset are those of the documented distribution.
    g, o = s.gain_offset(np.array([1.0, -2.0]), np.array([0.5, 0.0]))
    np.testing.assert_allclose(g, [1.02, 0.96])
    np.testing.assert_allclose(o, [15e-6, 0.0])
    with pytest.raises(ValueError, match="both"):
        s.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain)
