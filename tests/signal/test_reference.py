"""One passage reference: the sensor model's trigger and the stream front end find the same passage on the
same revolution, so the front end's cut revolutions are referenced as the training traces are."""

import math

import numpy as np
import pytest

from learn.dataset.passage import passage_angle
from learn.dataset.sensor import SensorModel
from learn.signal import FrontEnd
from learn.signal.detect import FRAME

FS = 10_000.0
PER_REV = 1024  # samples per revolution: 9.77 rev/s, about 68 km/h; a detection frame holds 32 of them


def skewed_revolution(n=PER_REV, offset=0.37, skew=0.4, noise=0.0, seed=0):
    """One revolution sampled at phi_j = -pi + 2 pi (j + offset) / n: a contact pulse whose crossing midpoint
    is off its centre (a skewed footprint), band-limited to harmonic 60, optionally with white noise [-]."""
    f = -np.pi + 2 * np.pi * np.arange(8192) / 8192
    x = (6e-3 * np.exp(-0.5 * (f / 0.09) ** 2) * (1 + skew * np.tanh(f / 0.09))
         - 2.1e-3 * np.exp(-0.5 * ((np.abs(f) - 0.3) / 0.08) ** 2))
    X = np.fft.rfft(x)[:61] * np.exp(2j * np.pi * offset / n * np.arange(61))
    return np.fft.irfft(X * n / 8192, n=n) + np.random.default_rng(seed).standard_normal(n) * noise


@pytest.mark.parametrize("noise", [0.0, 5e-6])
def test_the_sensor_model_and_the_front_end_find_the_same_passage(noise):
    """A stream of one revolution at a changing gain (a wheel load that changes: the running peak level
    lags behind each pulse's own), centred on its median, in whole detection frames of whole revolutions
    (so that the frame's baseline is the revolution's): the front end's passage in each revolution is
    the sensor trigger's passage of that revolution, to rounding."""
    assert FRAME % PER_REV == 0
    rev = skewed_revolution(noise=noise)
    rev -= np.median(rev)
    n = 3 * FRAME // PER_REV
    gain = 1 + 0.15 * np.sin(np.arange(n) / 3)
    x = (gain[:, None] * rev[None, :]).ravel()
    fe = FrontEnd(FS, 256)
    fe.feed(x)
    r = fe.finish().revolutions
    assert len(r) == n
    in_rev = r["passage_time_s"].to_numpy() * FS - PER_REV * np.arange(len(r))  # samples from its start
    angle, found = passage_angle(rev[None, :])
    assert found.all()
    sensor = (angle[0] + math.pi) / (2 * math.pi) * PER_REV  # the same, as a sample index
    np.testing.assert_allclose(in_rev, sensor, rtol=0, atol=1e-9)
    assert abs(angle[0]) > math.radians(0.3)  # a skewed pulse: the passage is not its centre


def test_a_cut_revolution_equals_the_sensor_models_trace_of_that_revolution():
    """The front end cuts a stream of one (noise-free) revolution onto the model grid around its passage; the
    passage trigger of the sensor model stores that revolution around the same passage."""
    rev = skewed_revolution(offset=0.0)
    fe = FrontEnd(FS, PER_REV)
    fe.feed(np.tile(rev, 40))
    cut = fe.finish().traces
    stored, lab = SensorModel().apply(rev[None, :], np.array([2 * math.pi * FS / PER_REV]),
                                      np.random.default_rng(0), band_limit=60)
    assert abs(lab["trigger_shift_deg"][0]) > 0.3
    np.testing.assert_allclose(cut, np.broadcast_to(stored, cut.shape), rtol=0, atol=1e-3 * rev.max())  # Keys
    contact, _ = SensorModel(trigger="contact").apply(rev[None, :], np.ones(1), np.random.default_rng(0))
    assert np.abs(cut - contact).max() > 20 * np.abs(cut - stored).max()  # the contact centre is elsewhere
