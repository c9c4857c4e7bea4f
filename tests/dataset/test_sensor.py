"""Sensor model: each error term has the configured size and shape; the passage trigger references
each revolution at its detected passage, and the contact trigger keeps the bytes of before."""

import hashlib

import numpy as np
import pytest

from learn.config import ConfigError
from learn.dataset.passage import passage_angle, shift
from learn.dataset.sensor import SensorModel

C = {"trigger": "contact"}  # the recorded revolution itself: the terms below, without the trigger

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
    m, lab = SensorModel(**C).apply(clean, np.full(400, 50.0), np.random.default_rng(0))
    assert m.dtype == np.float32
    np.testing.assert_array_equal(m, clean.astype(np.float32))
    assert np.all(lab["sensor_gain"] == 1) and np.all(lab["trigger_jitter_deg"] == 0)
    assert np.all(lab["trigger_shift_deg"] == 0)


def test_gain_offset_drift_follow_their_labels(clean):
    s = SensorModel(gain_error_pct_rms=2.0, offset_ue_rms=30.0, drift_ue_rms=10.0, **C)
    m, lab = s.apply(clean, np.full(400, 50.0), np.random.default_rng(1))
    ramp = np.arange(K) / K - 0.5
    expect = (lab["sensor_gain"][:, None] * clean + 1e-6 * lab["sensor_offset_ue"][:, None]
              + 1e-6 * lab["sensor_drift_ue"][:, None] * ramp)
    np.testing.assert_allclose(m, expect, rtol=0, atol=1e-9)
    assert np.std(lab["sensor_gain"] - 1) == pytest.approx(0.02, rel=0.15)
    assert np.std(lab["sensor_offset_ue"]) == pytest.approx(30.0, rel=0.15)


def test_white_noise_rms(clean):
    m, _ = SensorModel(noise_ue_rms=5.0, **C).apply(clean, np.full(400, 50.0), np.random.default_rng(2))
    resid = (m - clean) * 1e6
    assert np.sqrt(np.mean(resid**2)) == pytest.approx(5.0, rel=0.02)
    spectrum = np.abs(np.fft.rfft(resid, axis=1)) ** 2  # white: flat across frequency
    lo, hi = spectrum[:, 1:K // 4].mean(), spectrum[:, K // 4:-1].mean()
    assert lo == pytest.approx(hi, rel=0.05)


def test_trigger_jitter_is_an_exact_angle_shift():
    phi_shift = np.deg2rad(0.3)
    clean = np.cos(3 * PHI)[None, :] * np.ones((2000, 1))
    m, lab = SensorModel(trigger_jitter_deg_rms=0.3, **C).apply(clean, np.full(2000, 50.0),
                                                           np.random.default_rng(4), band_limit=10)
    delta = np.deg2rad(lab["trigger_jitter_deg"])
    np.testing.assert_allclose(m, np.cos(3 * (PHI[None, :] + delta[:, None])), atol=1e-6)
    assert np.std(delta) == pytest.approx(phi_shift, rel=0.1)


def test_time_sampling_converges_to_the_clean_trace(clean):
    omega = np.linspace(20.0, 100.0, 400)  # rad/s
    fine, lab = SensorModel(sample_rate_Hz=200_000.0, **C).apply(clean, omega, np.random.default_rng(5))
    assert np.all((lab["sample_phase"] >= 0) & (lab["sample_phase"] < 1))
    np.testing.assert_allclose(fine, clean, rtol=0, atol=2e-6)
    coarse, _ = SensorModel(sample_rate_Hz=5_000.0, **C).apply(clean, omega, np.random.default_rng(5))
    err_fine = np.abs(fine - clean).max()
    err_coarse = np.abs(coarse - clean).max()
    assert err_coarse > 5 * err_fine  # linear interpolation between time samples


def test_sampled_noise_is_per_time_sample(clean):
    omega = np.full(400, 60.0)  # 9.5 rev/s: 5 kHz gives ~520 samples per revolution
    m, _ = SensorModel(noise_ue_rms=5.0, sample_rate_Hz=5000.0, **C).apply(clean, omega,
                                                                      np.random.default_rng(6))
    resid = (m - SensorModel(sample_rate_Hz=5000.0, **C).apply(clean, omega, np.random.default_rng(6))[0])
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


def test_the_trigger_key_is_checked_and_defaults_to_passage():
    cfg = {k: 0.0 for k in ["noise_ue_rms", "gain_error_pct_rms", "offset_ue_rms", "drift_ue_rms",
                            "trigger_jitter_deg_rms"]}
    cfg["sample_rate_Hz"] = None
    assert SensorModel.from_config(cfg).trigger == "passage" == SensorModel().trigger
    assert SensorModel.from_config({**cfg, "trigger": "contact"}).trigger == "contact"
    with pytest.raises(ConfigError, match="sensor.trigger = 'centre': valid values are passage, contact"):
        SensorModel.from_config({**cfg, "trigger": "centre"})


def test_given_gain_and_offset_are_used_and_not_drawn(clean):
    """One gauge per tyre: gain and offset come in, the per-revolution terms are still drawn."""
    s = SensorModel(gain_error_pct_rms=2.0, offset_ue_rms=30.0, drift_ue_rms=10.0, trigger_jitter_deg_rms=0.2, **C)
    gain, offset = np.full(400, 1.013), np.full(400, -25e-6)
    m, lab = s.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain, offset=offset)
    np.testing.assert_array_equal(lab["sensor_gain"], gain)
    np.testing.assert_allclose(lab["sensor_offset_ue"], -25.0)
    assert np.std(lab["sensor_drift_ue"]) > 5 and np.std(lab["trigger_jitter_deg"]) > 0.1
    ramp = np.arange(K) / K - 0.5
    no_jitter = SensorModel(drift_ue_rms=10.0, gain_error_pct_rms=2.0, offset_ue_rms=30.0, **C)
    m2, lab2 = no_jitter.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain, offset=offset)
    expect = 1.013 * clean - 25e-6 + 1e-6 * lab2["sensor_drift_ue"][:, None] * ramp
    np.testing.assert_allclose(m2, expect, rtol=0, atol=1e-9)
    # Without them the drawn gain and offset are those of the documented distribution.
    g, o = s.gain_offset(np.array([1.0, -2.0]), np.array([0.5, 0.0]))
    np.testing.assert_allclose(g, [1.02, 0.96])
    np.testing.assert_allclose(o, [15e-6, 0.0])
    with pytest.raises(ValueError, match="both"):
        s.apply(clean, np.full(400, 50.0), np.random.default_rng(1), gain=gain)


# -- the passage trigger -------------------------------------------------------------------------------


def contact_pulse(centre_rad, k=K, skew=0.0):
    """A contact pulse with compressive flanks whose crossing midpoint lies at ``centre_rad`` when
    ``skew`` is 0 (symmetric), band-limited to harmonic 60 [-]."""
    f = -np.pi + 2 * np.pi * np.arange(8192) / 8192
    d = np.angle(np.exp(1j * (f - centre_rad)))
    x = (6e-3 * np.exp(-0.5 * (d / 0.09) ** 2) * (1 + skew * d / 0.09)
         - 2.1e-3 * np.exp(-0.5 * ((np.abs(d) - 0.3) / 0.08) ** 2))
    return np.fft.irfft(np.fft.rfft(x)[:61] * k / 8192, n=k)


def test_a_trace_with_a_known_passage_is_shifted_exactly_onto_phi_0():
    centres = np.radians(np.linspace(-3.0, 3.0, 41))
    clean = np.stack([contact_pulse(c) for c in centres])
    m, lab = SensorModel().apply(clean, np.full(41, 50.0), np.random.default_rng(0), band_limit=60)
    found = np.radians(lab["trigger_shift_deg"])
    np.testing.assert_allclose(np.degrees(found), np.degrees(centres), rtol=0, atol=4e-3)  # 0.7 deg grid
    peak = contact_pulse(0.0).max()
    exact = np.stack([contact_pulse(c - f) for c, f in zip(centres, found, strict=True)])
    np.testing.assert_allclose(m, exact, rtol=0, atol=1e-6 * peak)  # the shift is exact (float32)
    # the jitter moves the recorded samples, and the trigger takes it out again
    jit, lab = SensorModel(trigger_jitter_deg_rms=0.5).apply(clean, np.full(41, 50.0), np.random.default_rng(1),
                                                             band_limit=60)
    assert np.std(lab["trigger_jitter_deg"]) > 0.2
    np.testing.assert_allclose(lab["trigger_shift_deg"], np.degrees(centres), rtol=0, atol=4e-3)
    np.testing.assert_allclose(jit, m, rtol=0, atol=1e-3 * peak)


def test_the_passage_trigger_is_the_recorded_revolution_advanced_to_its_detected_passage():
    """Noise, gain, offset, drift and jitter are recorded first (the same draws as contact), then the
    detector runs on that revolution and the drift-free part is shifted exactly."""
    rng = np.random.default_rng(5)
    centres = rng.uniform(-0.03, 0.03, 300)
    clean = np.stack([contact_pulse(c, skew=s) for c, s in zip(centres, rng.uniform(-0.3, 0.3, 300), strict=True)])
    terms = {"noise_ue_rms": 5.0, "gain_error_pct_rms": 1.0, "offset_ue_rms": 20.0, "drift_ue_rms": 2.0,
             "trigger_jitter_deg_rms": 0.2}
    for rate in (None, 10_000.0):
        omega = np.full(300, 40.0)
        rec, lab_c = SensorModel(**terms, sample_rate_Hz=rate, **C).apply(clean, omega, np.random.default_rng(7),
                                                                       band_limit=60)
        m, lab = SensorModel(**terms, sample_rate_Hz=rate).apply(clean, omega, np.random.default_rng(7),
                                                                 band_limit=60)
        for k in lab_c:
            if k != "trigger_shift_deg":
                np.testing.assert_array_equal(lab[k], lab_c[k])  # the same draws
        a, found = passage_angle(rec)
        assert found.all()
        ramp = np.outer(lab["sensor_drift_ue"] * 1e-6, np.arange(K) / K - 0.5)
        np.testing.assert_allclose(m, shift(rec - ramp, a) + ramp, rtol=0, atol=2e-8)
        np.testing.assert_allclose(lab["trigger_shift_deg"], lab["trigger_jitter_deg"] + np.degrees(a), atol=1e-9)
        # the stored passage sits at phi = 0 up to the detector's noise error (~0.004 deg at 5 microstrain)
        again, _ = passage_angle(m)
        assert np.sqrt(np.mean(np.degrees(again) ** 2)) < 0.01
        # and the total shift is where the clean revolution's passage is, whatever the jitter
        truth = np.degrees(passage_angle(clean)[0])
        err = lab["trigger_shift_deg"] - truth
        assert np.sqrt(np.mean(err**2)) < 0.02 and abs(err.mean()) < 0.003
        assert np.std(lab_c["trigger_shift_deg"] - truth) > 0.15  # contact: the jitter stays


def synthetic_clean(n=50):
    """The fixed synthetic input of the version-3 checksums below."""
    phi = -np.pi + 2 * np.pi * np.arange(K) / K
    rng, k = np.random.default_rng(3), np.arange(1, 21)
    return ((rng.standard_normal((n, 20)) * 300e-6 / k) @ np.cos(np.outer(k, phi))
            + (rng.standard_normal((n, 20)) * 300e-6 / k) @ np.sin(np.outer(k, phi)))


@pytest.mark.parametrize("rate, digest", [
    (None, "352c3bb8c548e4bae1b70eb3f91ecbbe7b1615fafc41807f5c302539d2e59026"),
    (10_000.0, "c985f604e53a949e23adfeb57d8ec927e5ba44e2951607841e71fd4071700f6d"),
])
def test_the_contact_trigger_gives_the_bytes_of_algorithm_version_3(rate, digest):
    """SHA-256 of the measured traces, computed with the sensor model before sensor.trigger existed."""
    s = SensorModel(noise_ue_rms=5, gain_error_pct_rms=1, offset_ue_rms=20, drift_ue_rms=2,
                    trigger_jitter_deg_rms=0.2, sample_rate_Hz=rate, **C)
    m, _ = s.apply(synthetic_clean(), np.linspace(20, 100, 50), np.random.default_rng(7), band_limit=20)
    assert hashlib.sha256(m.tobytes()).hexdigest() == digest
