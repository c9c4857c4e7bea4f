"""The contact passage of one revolution: the midpoint of the threshold crossings of its pulse.

One definition, used by the sensor model (:mod:`learn.dataset.sensor`: the trigger that references
every recorded revolution at its passage) and by the stream front end (:mod:`learn.signal.detect`:
the passage time of every pulse found in a gauge signal), so that a model trained on the stored
revolutions reads the front end's revolutions on the same reference.

For one contact pulse, with its baseline b (the median of the signal around it: the revolution,
or the front end's detection frame) and its peak sample p, the threshold is

    T = b + fraction (p - b),

the rising and the falling crossings of T nearest the peak are each interpolated linearly between
their two samples, and the passage is their midpoint. The fraction is :data:`THRESHOLD_FRACTION`
(``frontend.threshold_fraction``): 0.3 crosses the pulse on its steep flanks. On the model's
1024-point grid the linear interpolation moves the midpoint by < 0.001 deg; 5 microstrain of
white noise by about 0.004 deg RMS (the pulse rises by ~1000 microstrain per degree there).

The reference is a property of the tyre's pulse: its footprint skew moves the midpoint off the
geometric contact centre (0.46 +- 0.36 deg before it over the drive datasets' tyres), which no
signal shows. A trace referenced here has its passage at phi = 0 whatever the tyre.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["THRESHOLD_FRACTION", "crossings", "passage_crossings", "passage_angle", "timing_noise", "shift"]

#: Threshold of the passage: this fraction of the pulse's peak above its baseline [-].
THRESHOLD_FRACTION = 0.3


def crossings(windows: np.ndarray, base, fraction: float = THRESHOLD_FRACTION, peak=None) -> dict:
    """The threshold crossings of the pulse in each row of ``windows`` (module doc).

    Parameters
    ----------
    windows : ndarray (n, m)
        Samples around one pulse per row [-]; NaN (a lost sample) counts as below the threshold.
    base : float or ndarray (n,)
        Baseline of each row [-].
    fraction : float
        Threshold as a fraction of the peak above the baseline [-].
    peak : ndarray (n,) of int, optional
        Column of each row's peak sample (default: its largest finite sample).

    Returns
    -------
    dict of ndarray (n,)
        ``rise``, ``fall``: crossing positions [samples from the row's start, fractional];
        ``peak``: index of the peak sample; ``height``: peak minus baseline [-]; ``found``: both
        crossings lie in the row; ``clean``: found, and the two samples of each crossing are finite
        (otherwise the crossing is placed half a sample outside the last sample above).
    """
    x = np.asarray(windows, np.float64)
    n, m = x.shape
    base = np.broadcast_to(np.asarray(base, np.float64), (n,))
    fin = np.isfinite(x)
    peak = np.argmax(np.where(fin, x, -np.inf), axis=1) if peak is None else np.asarray(peak, np.int64)
    rows = np.arange(n)
    top = x[rows, peak]
    thr = base + fraction * (top - base)
    below = ~(fin & (x > thr[:, None]))
    col = np.arange(m)
    before = np.where(below & (col < peak[:, None]), col, -1).max(axis=1)  # last sample at or below T
    after = np.where(below & (col > peak[:, None]), col, m).min(axis=1)    # first one after the peak
    found = (before >= 0) & (after < m) & np.isfinite(top)
    a, b = np.clip(before, 0, m - 1), np.clip(after, 0, m - 1)
    a1, b1 = np.clip(a + 1, 0, m - 1), np.clip(b - 1, 0, m - 1)
    clean = found & fin[rows, a] & fin[rows, b]
    with np.errstate(invalid="ignore", divide="ignore"):
        rise = a + (thr - x[rows, a]) / (x[rows, a1] - x[rows, a])
        fall = b1 + (x[rows, b1] - thr) / (x[rows, b1] - x[rows, b])
    rise = np.where(clean, rise, before + 0.5)
    fall = np.where(clean, fall, after - 0.5)
    return {"rise": rise, "fall": fall, "peak": peak, "height": top - base, "found": found, "clean": clean}


def passage_crossings(traces: np.ndarray, fraction: float = THRESHOLD_FRACTION) -> dict:
    """The crossings and the passage of each periodic revolution on the grid phi_j = -pi + 2 pi j / K.

    The baseline is the revolution's median, the peak its largest sample; the revolution is read
    as periodic (rolled so that its peak lies at the centre).

    Parameters
    ----------
    traces : ndarray (n, K)
        One revolution per row [-].
    fraction : float
        Threshold fraction [-].

    Returns
    -------
    dict of ndarray (n,)
        ``passage``, ``rise``, ``fall``: angles [rad] in [-pi, pi) (``passage`` 0 where no pulse is
        found); ``found``: both crossings found.
    """
    from .sensor_kernels import passage_rows  # numba: imported by the callers that detect, not by learn.signal

    x = np.asarray(traces)
    if x.dtype not in (np.float32, np.float64):
        x = x.astype(np.float64)
    n, K = x.shape
    lag, rise, fall = np.empty(n, np.int64), np.empty(n), np.empty(n)
    found = np.empty(n, bool)
    if not passage_rows(np.ascontiguousarray(x), float(fraction), lag, rise, fall, found):
        lag, rise, fall, found = _rolled_crossings(np.asarray(x, np.float64), fraction)

    def angle(index):  # grid index (any real) -> angle in [-pi, pi)
        return (2 * math.pi * (index + lag) / K) % (2 * math.pi) - math.pi

    return {"passage": np.where(found, angle(0.5 * (rise + fall)), 0.0), "rise": angle(rise),
            "fall": angle(fall), "found": found}


def _rolled_crossings(x: np.ndarray, fraction: float):
    """(lag, rise, fall, found) of :func:`passage_crossings` with numpy: each row rolled by ``lag``
    so that its peak sits at column K // 2, then :func:`crossings` (rise and fall in rolled columns).

    The reference of the compiled :func:`learn.dataset.sensor_kernels.passage_rows` (the same bits
    for finite rows), and the path for rows with non-finite samples."""
    n, K = x.shape
    lag = np.argmax(x, axis=1) - K // 2
    rolled = np.take_along_axis(x, (np.arange(K)[None, :] + lag[:, None]) % K, axis=1)
    c = crossings(rolled, np.median(x, axis=1), fraction)
    return lag, c["rise"], c["fall"], c["found"]


def passage_angle(traces: np.ndarray, fraction: float = THRESHOLD_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Angle [rad] of each periodic revolution's passage on phi_j = -pi + 2 pi j / K, in [-pi, pi)
    (0 where no pulse is found), and whether it was found (:func:`passage_crossings`)."""
    c = passage_crossings(traces, fraction)
    return c["passage"], c["found"]


def timing_noise(traces: np.ndarray, noise_rms: float, fraction: float = THRESHOLD_FRACTION) -> np.ndarray:
    """RMS error [rad] of the passage of each revolution from white noise of ``noise_rms`` per grid point.

    First order in the noise: a crossing moves by (dT - nu) / s, with s the trace's slope there
    [per rad], nu the noise interpolated between its two samples (variance 2/3 noise^2 on average
    over the crossing's position between them) and dT = fraction x the peak sample's noise (the
    median's is negligible). The midpoint's variance is then
    1/4 [fraction^2 sigma^2 (1/s_r + 1/s_f)^2 + 2/3 sigma^2 (1/s_r^2 + 1/s_f^2)]; NaN where no pulse
    is found. (The noise also stays in the trace: the information bounds treat the detector's error
    as an independent shift, a small approximation.)
    """
    x = np.asarray(traces, np.float64)
    n, K = x.shape
    c = passage_crossings(x, fraction)
    k = np.arange(K // 2 + 1)
    slope = np.fft.irfft(1j * k * np.fft.rfft(x, axis=1), n=K, axis=1)  # [per rad]

    def at(angle):  # linear interpolation of the slope at an angle (periodic grid)
        u = (angle + math.pi) * K / (2 * math.pi)
        i = np.floor(u).astype(np.int64)
        f = u - i
        rows = np.arange(n)
        return (1 - f) * slope[rows, i % K] + f * slope[rows, (i + 1) % K]

    s_r, s_f = at(c["rise"]), at(c["fall"])
    var = 0.25 * noise_rms**2 * (fraction**2 * (1 / s_r + 1 / s_f) ** 2 + 2 / 3 * (1 / s_r**2 + 1 / s_f**2))
    return np.where(c["found"], np.sqrt(var), np.nan)


def shift(traces: np.ndarray, angle) -> np.ndarray:
    """Periodic revolutions advanced by ``angle`` [rad] (exact Fourier shift): out(phi) = in(phi + angle).

    Every bin is shifted (the Nyquist bin keeps its real part), float64 (n, K).
    """
    x = np.asarray(traces, np.float64)
    K = x.shape[1]
    X = np.fft.rfft(x, axis=1)
    ramp = np.empty(X.shape, complex)  # exp(i angle k), from i (angle k) made in place
    ramp.real = 0.0
    np.multiply(np.asarray(angle, np.float64).reshape(-1, 1), np.arange(X.shape[1]), out=ramp.imag)
    X *= np.exp(ramp, out=ramp)
    return np.fft.irfft(X, n=K, axis=1)
