"""The compiled passes of the sensor model and the passage detector give the bits of the numpy code they
replace (learn.dataset.sensor_kernels), on noisy revolutions and on the edge cases of the detector."""

import numpy as np
import pytest

from learn.dataset import passage
from learn.dataset.sensor_kernels import add_ramp, record


def _revolutions(n=400, K=512, seed=0):
    """Noisy pulses of varied width and position, plus rows that stress the detector."""
    rng = np.random.default_rng(seed)
    phi = -np.pi + 2 * np.pi * np.arange(K) / K
    centre = rng.uniform(-np.pi, np.pi, (n, 1))
    width = rng.uniform(0.02, 0.6, (n, 1))
    d = np.angle(np.exp(1j * (phi - centre)))
    x = 1e-3 * np.exp(-0.5 * (d / width) ** 2) + 5e-6 * rng.standard_normal((n, K))
    x[0] = 0.0                                 # flat: no crossing below the threshold
    x[1] = np.round(x[1], 4)                   # ties, a plateau at the peak
    x[2, 10:300] = x[2].max()                  # a long plateau of the largest value
    x[3] = x[3, ::-1]
    x[4, :] = 1e-3
    x[4, 7] = 2e-3                             # one sample above a flat row
    x[5] = 1e-3 * (np.arange(K) == K - 1)      # the peak at the last column (rolled)
    return x


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compiled_passage_crossings_equal_the_numpy_reference(dtype):
    x = _revolutions().astype(dtype)
    lag, rise, fall, found = passage._rolled_crossings(np.asarray(x, np.float64), passage.THRESHOLD_FRACTION)
    got = passage.passage_crossings(x)
    K = x.shape[1]

    def angle(index):
        return (2 * np.pi * (index + lag) / K) % (2 * np.pi) - np.pi

    np.testing.assert_array_equal(got["found"], found)
    assert not found[0] and found[10:].all()
    np.testing.assert_array_equal(got["rise"], angle(rise))
    np.testing.assert_array_equal(got["fall"], angle(fall))
    np.testing.assert_array_equal(got["passage"], np.where(found, angle(0.5 * (rise + fall)), 0.0))


def test_rows_with_non_finite_samples_take_the_numpy_path():
    x = _revolutions(n=50)
    x[7, 100] = np.nan
    x[9, 3] = np.inf
    lag, rise, fall, found = passage._rolled_crossings(x, passage.THRESHOLD_FRACTION)
    got = passage.passage_crossings(x)
    np.testing.assert_array_equal(got["found"], found)
    np.testing.assert_array_equal(got["rise"], (2 * np.pi * (rise + lag) / 512) % (2 * np.pi) - np.pi)


def test_shift_is_the_fourier_shift_of_every_bin():
    x = _revolutions(n=40)
    a = np.random.default_rng(2).uniform(-0.1, 0.1, 40)
    X = np.fft.rfft(x, axis=1)
    X *= np.exp(1j * np.outer(a, np.arange(X.shape[1])))
    np.testing.assert_array_equal(passage.shift(x, a), np.fft.irfft(X, n=x.shape[1], axis=1))


def test_the_sensor_passes_equal_their_numpy_arithmetic():
    rng = np.random.default_rng(1)
    n, K = 64, 256
    x = 1e-3 * rng.standard_normal((n, K))
    drift = 2e-6 * rng.standard_normal(n)
    ramp = np.arange(K) / K - 0.5
    noise = rng.standard_normal((n, K), dtype=np.float32)
    scale = np.float32(5e-6)
    out = np.empty((n, K), np.float32)
    record(x, drift, ramp, noise, scale, out)
    expect = (x + np.outer(drift, ramp)).astype(np.float32)
    np.testing.assert_array_equal(out, expect + noise * scale)
    record(x, drift, ramp, np.empty((0, K), np.float32), scale, out)
    np.testing.assert_array_equal(out, expect)
    y = np.empty((n, K))
    add_ramp(expect, drift, ramp, -1.0, y)
    np.testing.assert_array_equal(y, expect - np.outer(drift, ramp))
    add_ramp(y, drift, ramp, 1.0, out)
    np.testing.assert_array_equal(out, (y + np.outer(drift, ramp)).astype(np.float32))
