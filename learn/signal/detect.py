"""Contact passages in a gauge signal: an adaptive threshold on the running peak level.

Why this detector: the contact pulse is large (thousands of microstrain against a noise of a few),
so the signal-to-noise ratio does not call for a matched filter, while its width changes 30-fold
with the speed (a matched filter would need a bank of templates) and its height with load,
pressure and the gauge's gain. A threshold at a fixed fraction of the running peak level adapts to
all of these at the cost of a few operations per sample. The running level finds the pulses; each
pulse is then timed by the revolution detector of :mod:`learn.dataset.passage` (the one the sensor
model references the stored revolutions with): the midpoint of the crossings of the frame's
baseline + ``threshold_fraction`` x the pulse's own peak, each interpolated linearly between its
two samples. So a revolution cut here has the reference of the training traces.

The signal is processed in frames of :data:`FRAME` samples at fixed absolute positions, each with
a look-ahead of the longest passage, so the passages do not depend on how the signal arrives
(in one piece or in chunks of any size). Per frame: the baseline (median) and the noise (from
the first differences); runs above ``baseline + threshold_fraction x level`` whose rising edge
lies in the frame (their timing: above); a run shorter than ``min_pulse_s`` is a spike, longer than ``max_pulse_s`` a
standing wheel; the level is the median peak of the last ``level_passages`` passages (at the
start, of the frame's own pulses). It also marks lost samples (NaN runs), saturated samples and
spikes (a sample far from the median of itself and its two neighbours).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..dataset.passage import crossings
from .settings import FrontEndSettings

__all__ = ["FRAME", "PassageDetector"]

#: Samples per detection frame.
FRAME = 1 << 15
_UE = 1e-6


class PassageDetector:
    """Streaming detector; :meth:`process` consumes frames of a buffer the caller owns.

    Parameters
    ----------
    sample_rate_Hz : float
        Sample rate [Hz].
    settings : FrontEndSettings
        Thresholds and limits.
    full_scale : float, optional
        The ADC's range [-] (strain); samples at +-full_scale are saturated. None: a run of three
        equal samples at the frame's extreme is taken as saturation.
    """

    def __init__(self, sample_rate_Hz: float, settings: FrontEndSettings, full_scale: float | None = None):
        self.fs, self.s, self.full_scale = float(sample_rate_Hz), settings, full_scale
        self.lookahead = int(math.ceil(settings.max_pulse_s * self.fs)) + 2
        self.min_width = max(4, int(math.ceil(settings.min_pulse_s * self.fs)))
        self.peaks: deque = deque(maxlen=settings.level_passages)
        self.next_frame = 0  # absolute index of the next frame to process
        self.rejected = {"narrow": 0, "long": 0, "low": 0}

    @property
    def level(self) -> float | None:
        """The running peak level above the baseline [-] (None before the first passage)."""
        return float(np.median(self.peaks)) if self.peaks else None

    def needed_from(self) -> int:
        """The first absolute sample the detector still needs."""
        return max(self.next_frame - 1, 0)

    def process(self, buf: np.ndarray, start: int, final: bool) -> list[dict]:
        """Every frame whose look-ahead lies in ``buf`` (absolute samples ``start ..``); all if ``final``.

        Returns one dict per processed frame: ``time``, ``duration`` (absolute samples, float),
        ``height`` [-] and ``clean`` (no lost sample at a crossing) of its passages, and the
        marks ``lost`` ((start, stop) runs), ``saturated`` and ``spike`` (absolute sample indices).
        """
        end = start + len(buf)
        out = []
        while self.next_frame < end and (final or self.next_frame + FRAME + self.lookahead <= end):
            out.append(self._frame(buf, start, end, self.next_frame))
            self.next_frame += FRAME
        return out

    def _frame(self, buf, start, end, a):
        e = min(a + FRAME, end)
        c0, c1 = max(a - 1, start), min(e + self.lookahead, end)
        x = np.asarray(buf[c0 - start:c1 - start], np.float64)
        core = slice(a - c0, e - c0)
        fin = np.isfinite(x)
        marks = _marks(x, fin, core, c0, self.full_scale)
        res = {"time": np.empty(0), "duration": np.empty(0), "height": np.empty(0), "clean": np.empty(0, bool),
               "spike": np.empty(0, np.int64), **marks}
        good = x[core][fin[core]]
        if good.size < 16:
            return res
        base = float(np.median(good))
        d = np.diff(x[core])
        noise = 1.4826 * float(np.median(np.abs(d[np.isfinite(d)]))) / math.sqrt(2) if np.isfinite(d).any() else 0.0
        level = self.level
        if level is None:  # the first pulses: the frame's upper tail, then the median of its passages
            level = float(np.percentile(good, 99.5)) - base
            if level < self.s.min_level_ue * _UE:
                return res
            first = self._runs(x, fin, core, c0, base, level, count=False)
            if first["height"].size == 0:
                return res
            level = float(np.median(first["height"]))
        if level < self.s.min_level_ue * _UE:
            return res
        runs = self._runs(x, fin, core, c0, base, level, count=True)
        low = runs["height"] < self.s.min_peak_fraction * level  # noise at the threshold, not a pulse
        self.rejected["low"] += int(low.sum())
        res.update({k: v[~low] for k, v in runs.items()})
        res["spike"] = _spikes(x, fin, core, c0, max(self.s.spike_sigma * noise, self.s.spike_fraction * level))
        self.peaks.extend(res["height"][res["clean"]])
        return res

    def _runs(self, x, fin, core, c0, base, level, count):
        thr = base + self.s.threshold_fraction * level
        above = np.concatenate([[False], fin & (x > thr), [False]]).astype(np.int8)
        edge = np.diff(above)
        rise, fall = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)  # run [rise, fall) of x
        in_frame = (rise >= max(core.start, 1)) & (rise < core.stop)
        rise, fall = rise[in_frame], fall[in_frame]
        closed = fall < len(x)  # a run still above at the end of the look-ahead (or stream) is too long
        width = fall - rise
        narrow, long = width < self.min_width, (width > self.lookahead - 2) | ~closed
        if count:
            self.rejected["narrow"] += int(narrow.sum())
            self.rejected["long"] += int((long & ~narrow).sum())
        keep = ~narrow & ~long
        rise, fall = rise[keep], fall[keep]
        if rise.size == 0:
            return {"time": np.empty(0), "duration": np.empty(0), "height": np.empty(0), "clean": np.empty(0, bool)}
        out = self._time(x, base, rise, fall)
        out["time"] = out["time"] + c0
        return out

    def _time(self, x, base, rise, fall):
        """Passage times of the runs [rise, fall): the revolution detector of :mod:`learn.dataset.passage`
        on a window around each pulse (its own peak sets the threshold), as the sensor model references
        the stored revolutions."""
        width = fall - rise
        half = int(2 * width.max()) + 4  # the crossings at the pulse's own level lie within twice its width
        centre = (rise + fall) // 2
        at = centre[:, None] + np.arange(-half, half + 1)[None, :]
        inside = (at >= 0) & (at < len(x))
        windows = np.where(inside, x[np.clip(at, 0, len(x) - 1)], np.nan)
        in_run = (at >= rise[:, None]) & (at < fall[:, None])  # the peak is the run's (not a spike beside it)
        peak = np.argmax(np.where(in_run & np.isfinite(windows), windows, -np.inf), axis=1)
        own = crossings(windows, base, self.s.threshold_fraction, peak=peak)
        # a window that misses a crossing (a pulse next to a loss or the buffer's end): the run's own edges
        t_rise = np.where(own["found"], own["rise"] + centre - half, rise - 0.5)
        t_fall = np.where(own["found"], own["fall"] + centre - half, fall - 0.5)
        clean = own["clean"]
        return {"time": 0.5 * (t_rise + t_fall), "duration": t_fall - t_rise, "height": own["height"],
                "clean": clean}


def _marks(x, fin, core, c0, full_scale):
    """Lost-sample runs and saturated samples of the frame's core (absolute indices)."""
    lost = np.concatenate([[0], (~fin[core]).astype(np.int8), [0]])
    d = np.diff(lost)
    a = c0 + core.start
    runs = np.column_stack([np.flatnonzero(d == 1) + a, np.flatnonzero(d == -1) + a])
    xc = x[core]
    if full_scale is not None:
        sat = np.flatnonzero(fin[core] & (np.abs(xc) >= full_scale * (1 - 1e-4)))
    else:  # three equal samples at the frame's extreme
        with np.errstate(invalid="ignore"):
            hi, lo = np.nanmax(xc) if fin[core].any() else 0.0, np.nanmin(xc) if fin[core].any() else 0.0
        flat = np.zeros(len(xc), bool)
        flat[1:-1] = (xc[1:-1] == xc[:-2]) & (xc[1:-1] == xc[2:]) & ((xc[1:-1] == hi) | (xc[1:-1] == lo))
        flat[:-2] |= flat[1:-1]
        flat[2:] |= flat[1:-1]
        sat = np.flatnonzero(flat)
    return {"lost": runs, "saturated": sat + a}


def _spikes(x, fin, core, c0, limit):
    """Samples of the core farther than ``limit`` from the median of themselves and their neighbours."""
    lo, hi = max(core.start, 1), min(core.stop, len(x) - 1)
    if hi <= lo:
        return np.empty(0, np.int64)
    p, c, n = x[lo - 1:hi - 1], x[lo:hi], x[lo + 1:hi + 1]
    med = np.maximum(np.minimum(p, c), np.minimum(np.maximum(p, c), n))
    with np.errstate(invalid="ignore"):
        hit = np.abs(c - med) > limit
    return np.flatnonzero(hit & fin[lo:hi]) + lo + c0
