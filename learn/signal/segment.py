"""From a gauge signal to revolutions on the model's angle grid: :class:`FrontEnd` (streaming).

Feed the signal in chunks of any size (:meth:`FrontEnd.feed`), then :meth:`FrontEnd.finish`:
the result (:class:`Segmented`) holds every revolution found (one per contact passage), the traces
of those kept, and a report of what was dropped and why. Chunked and whole-signal processing give
the same revolutions: passages come from frames at fixed positions (:mod:`learn.signal.detect`)
and every decision below uses only passages and samples.

Revolution i is centred on passage P_i. The wheel angle is 2 pi i at P_i, and between passages a
cubic Hermite curve of time against angle with the slopes of the centred differences
(Catmull-Rom: (P_{i+1} - P_{i-1}) / 4 pi), so the speed may change within a revolution. The
model's grid phi_k = -pi + 2 pi k / K (contact centre at 0) maps to sample times on that curve,
where a four-tap cubic (Keys) interpolates the signal. A revolution needs the passages i-2 .. i+2.

It is dropped, with the first reason that applies (:data:`REASONS`), for
``edge``: passages i-2 .. i+2 not all found (the ends of the signal);
``dropout``: a lost (NaN) sample in its window, or a passage next to one (its time is unknown;
a lost sample is never bridged);
``saturation``: a sample at the ADC's range in its window; ``spike``: a spike there;
``period``: implausible passages: an interval outside [min_period_s, max_period_s], a change of
the wheel speed beyond ``max_accel_mps2`` between neighbouring intervals, or a passage whose
duration / period departs from the running median by more than ``duty_tolerance`` (a missed or
a false passage).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .detect import PassageDetector
from .settings import FrontEndSettings

__all__ = ["FrontEnd", "Segmented", "REASONS"]

#: Reasons a revolution is dropped, in the order they are tested.
REASONS = ("edge", "dropout", "saturation", "spike", "period")
_MARGIN = 3  # samples around a window (interpolation taps)


@dataclass
class Segmented:
    """What the front end found in one signal.

    Attributes
    ----------
    traces : ndarray (n_used, n_angles) float32
        Kept revolutions on the grid phi_k = -pi + 2 pi k / n_angles [-].
    revolutions : pandas.DataFrame
        Every revolution found, in time order: ``revolution``, ``passage_time_s``, ``period_s``,
        ``duration_s`` (time above the threshold), ``peak`` [-], ``speed_kmh``, ``timed`` (both
        threshold crossings seen: no lost sample next to them), ``used``, ``reason`` (empty when
        used); the kept ones are the rows of ``traces`` in order.
    report : dict
        ``n_samples``, ``duration_s``, ``n_revolutions_found``, ``n_revolutions_used``,
        ``dropped`` (count per reason), ``rejected_pulses`` (``narrow``: spike-like, ``long``),
        ``lost_fraction`` (samples lost), ``speed_source`` and ``speed_channel_ratio`` (the channel's
        speed over the passages', median; None without a channel).
    """

    traces: np.ndarray
    revolutions: pd.DataFrame
    report: dict = field(default_factory=dict)


class FrontEnd:
    """Streaming front end (module doc).

    Parameters
    ----------
    sample_rate_Hz : float
        Sample rate of the signal [Hz].
    n_angles : int
        Points of the model's angle grid [-].
    settings : FrontEndSettings, optional
        Thresholds and limits (defaults: :class:`FrontEndSettings`).
    full_scale : float, optional
        The ADC's range [-] (strain), if known.
    """

    def __init__(self, sample_rate_Hz: float, n_angles: int, settings: FrontEndSettings | None = None,
                 full_scale: float | None = None):
        self.fs, self.k = float(sample_rate_Hz), int(n_angles)
        self.s = settings or FrontEndSettings()
        self.det = PassageDetector(self.fs, self.s, full_scale)
        self.buf, self.speed_buf, self.start = np.empty(0), None, 0
        self.n = 0
        self.p = {"time": np.empty(0), "duration": np.empty(0), "height": np.empty(0), "clean": np.empty(0, bool),
                  "speed": np.empty(0)}
        self.lost = np.empty((0, 2), np.int64)
        self.marks = {"saturated": np.empty(0, np.int64), "spike": np.empty(0, np.int64)}
        self.next_rev = 0
        self.duty = deque(maxlen=15)
        self.rows, self.traces = [], []
        grid = 2 * math.pi * np.arange(self.k) / self.k - math.pi + math.radians(self.s.reference_offset_deg)
        s = np.where(grid < 0, grid / (2 * math.pi) + 1.0, grid / (2 * math.pi))  # parameter on its segment
        h = np.array([2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, 3 * s**2 - 2 * s**3, s**3 - s**2])  # Hermite
        later = grid >= 0  # first half: segment (i - 1, i); second half: segment (i, i + 1)
        # t(phi_k) = basis @ (P_{i-2}, P_{i-1}, P_i, P_{i+1}, P_{i+2}), slopes m_j = (P_{j+1} - P_{j-1}) / 2
        first = np.array([[-0.5 * h[1], h[0] - 0.5 * h[3], 0.5 * h[1] + h[2], 0.5 * h[3], 0 * s]])[0]
        second = np.array([[0 * s, -0.5 * h[1], h[0] - 0.5 * h[3], 0.5 * h[1] + h[2], 0.5 * h[3]]])[0]
        self._basis = np.where(later[None, :], second, first)  # (5, K)

    def feed(self, signal, speed_kmh=None) -> None:
        """Append a chunk of the signal [-] (NaN = lost), and of a speed channel [km/h] if there is one."""
        x = np.asarray(signal, np.float64).ravel()
        if speed_kmh is not None or self.speed_buf is not None:
            if speed_kmh is None or self.n and self.speed_buf is None:
                raise ValueError("give the speed channel with every chunk or with none")
            v = np.asarray(speed_kmh, np.float64).ravel()
            if v.shape != x.shape:
                raise ValueError(f"speed channel chunk has {v.size} samples, the signal chunk {x.size}")
            self.speed_buf = v if self.speed_buf is None else np.concatenate([self.speed_buf, v])
        self.buf = np.concatenate([self.buf, x])
        self.n += x.size
        self._advance(final=False)

    def finish(self) -> Segmented:
        """Process the rest; the signal's last revolutions lack neighbours (``edge``)."""
        self._advance(final=True)
        self._decide(len(self.p["time"]), final=True)
        table = pd.concat(self.rows, ignore_index=True) if self.rows else pd.DataFrame(
            columns=["revolution", "passage_time_s", "period_s", "duration_s", "peak", "speed_kmh", "timed", "used",
                     "reason"])
        traces = np.concatenate(self.traces) if self.traces else np.empty((0, self.k), np.float32)
        dropped = {r: int((table["reason"] == r).sum()) for r in REASONS}
        lost = int((self.lost[:, 1] - self.lost[:, 0]).sum()) if len(self.lost) else 0
        report = {"n_samples": int(self.n), "duration_s": self.n / self.fs,
                  "n_revolutions_found": int(len(table)), "n_revolutions_used": int(table["used"].sum()),
                  "dropped": dropped, "rejected_pulses": dict(self.det.rejected),
                  "lost_fraction": lost / max(self.n, 1),
                  "speed_source": "channel" if self.speed_buf is not None else "passages",
                  "speed_channel_ratio": self._channel_ratio(table)}
        return Segmented(traces, table, report)

    def _channel_ratio(self, table) -> float | None:
        """Median of the channel's speed over the passages' (2 pi rolling_radius_m / period) on the used
        revolutions [-]: about 1 for a channel in km/h; None without a channel or a timed revolution."""
        if self.speed_buf is None:
            return None
        used = table[table["used"].astype(bool) & np.isfinite(table["period_s"].astype(float))]
        passages_kmh = 2 * math.pi * self.s.rolling_radius_m / used["period_s"].astype(float) * 3.6
        ratio = used["speed_kmh"].astype(float) / passages_kmh
        return float(np.median(ratio)) if len(ratio) else None

    # -- internals ---------------------------------------------------------------------------------------
    def _advance(self, final: bool) -> None:
        for frame in self.det.process(self.buf, self.start, final):
            frame["speed"] = np.full(len(frame["time"]), np.nan)
            if self.speed_buf is not None:  # the channel at each passage, while its samples are here
                at = np.clip(np.round(frame["time"]).astype(np.int64) - self.start, 0, len(self.speed_buf) - 1)
                frame["speed"] = self.speed_buf[at]
            for k in self.p:
                self.p[k] = np.concatenate([self.p[k], frame[k]])
            self.lost = np.concatenate([self.lost, frame["lost"].reshape(-1, 2)])
            for k in self.marks:
                self.marks[k] = np.concatenate([self.marks[k], frame[k]])
        n_p = len(self.p["time"])
        self._decide(n_p - 2, final=False)  # revolutions whose passages i-2 .. i+2 are all known
        self._trim()

    def _decide(self, stop: int, final: bool) -> None:
        """Decide revolutions ``next_rev .. stop - 1`` in order (cut those kept)."""
        if stop <= self.next_rev:
            return
        idx = np.arange(self.next_rev, stop)
        P, n_p = self.p["time"], len(self.p["time"])
        reason = np.full(idx.size, "", dtype=object)
        has = (idx >= 2) & (idx + 2 < n_p)
        reason[~has] = "edge"
        w0, w1 = np.full(idx.size, np.nan), np.full(idx.size, np.nan)
        h = idx[has]
        if h.size:
            m = 0.5 * (P[h + 1] - P[h - 1])
            m_prev, m_next = 0.5 * (P[h] - P[h - 2]), 0.5 * (P[h + 2] - P[h])
            w0[has] = 0.5 * (P[h - 1] + P[h]) + 0.125 * (m_prev - m)  # the curve at phi = -pi
            w1[has] = 0.5 * (P[h] + P[h + 1]) + 0.125 * (m - m_next)  # ... and at +pi
        a, b = np.floor(w0) - _MARGIN, np.ceil(w1) + _MARGIN
        clean = np.ones(idx.size, bool)
        clean[has] = np.all([self.p["clean"][h + j] for j in range(-2, 3)], axis=0)
        tests = (("dropout", ~clean | self._lost_in(a, b)), ("saturation", self._count("saturated", a, b) > 0),
                 ("spike", self._count("spike", a, b) > 0))
        for name, bad in tests:
            reason[(reason == "") & has & bad] = name
        period = np.full(idx.size, np.nan)
        period[has] = 0.5 * (P[h + 1] - P[h - 1]) / self.fs
        near = np.diff(P)[np.clip(idx - 1, 0, max(n_p - 2, 0))] / self.fs if n_p > 1 else np.zeros(idx.size)
        shift = self.s.reference_offset_deg / 360.0 * np.where(np.isfinite(period), period, near)  # [s]
        for j, i in enumerate(idx):  # passage-sequence checks, in order (the running median duty)
            if has[j] and not self._plausible(i) and reason[j] == "":
                reason[j] = "period"
        used = reason == ""
        speed = self._speed(idx, period)
        self.rows.append(pd.DataFrame({
            "revolution": idx, "passage_time_s": P[idx] / self.fs + shift if idx.size else np.empty(0),
            "period_s": period,
            "duration_s": self.p["duration"][idx] / self.fs, "peak": self.p["height"][idx], "speed_kmh": speed,
            "timed": self.p["clean"][idx], "used": used, "reason": reason.astype(str)}))
        if used.any():
            self.traces.append(self._cut(idx[used]))
        self.next_rev = stop

    def _plausible(self, i: int) -> bool:
        P, fs, s = self.p["time"], self.fs, self.s
        D = np.diff(P[i - 2:i + 3]) / fs  # the four intervals [s]
        ok = bool(np.all((D >= s.min_period_s) & (D <= s.max_period_s)))
        if ok:
            w = 2 * math.pi / D
            top = np.maximum(w[1:], w[:-1])
            allowed = np.minimum(s.max_accel_mps2 / s.rolling_radius_m * 0.5 * (D[1:] + D[:-1]),
                                 s.max_speed_change * top) + 0.03 * top
            ok = bool(np.all(np.abs(np.diff(w)) <= allowed))
        if ok:
            duty = self.p["duration"][i - 1:i + 2] / fs / (0.5 * (D[1:] + D[:-1]))
            if self.duty:
                ref = float(np.median(self.duty))
                ok = bool(np.all(np.abs(duty / ref - 1) <= s.duty_tolerance))
            if ok or not self.duty:
                self.duty.append(float(duty[1]))
        return ok

    def _lost_in(self, a, b) -> np.ndarray:
        if len(self.lost) == 0:
            return np.zeros(len(a), bool)
        starts, stops = self.lost[:, 0], self.lost[:, 1]
        return (np.searchsorted(starts, b, side="left") - np.searchsorted(stops, a, side="right")) > 0

    def _count(self, kind, a, b) -> np.ndarray:
        pos = self.marks[kind]
        return np.searchsorted(pos, b, side="left") - np.searchsorted(pos, a, side="left")

    def _speed(self, idx, period) -> np.ndarray:
        from_period = 2 * math.pi * self.s.rolling_radius_m / period * 3.6
        if self.speed_buf is None:
            return from_period
        v = self.p["speed"][idx]
        return np.where(np.isfinite(v), v, from_period)

    def _cut(self, idx) -> np.ndarray:
        """Traces of revolutions ``idx`` on the model grid (Hermite time-angle curve, Keys cubic)."""
        P = self.p["time"][idx[:, None] + np.arange(-2, 3)]
        t = P[:, :1] * self._basis[0]
        for j in range(1, 5):  # elementwise, in a fixed order: the same bits however the signal arrived
            t += P[:, j:j + 1] * self._basis[j]
        return _keys(self.buf, t - self.start).astype(np.float32)

    def _trim(self) -> None:
        """Drop samples no pending revolution and no frame still needs (memory only: results unchanged)."""
        P, n_p = self.p["time"], len(self.p["time"])
        keep = self.det.needed_from()
        gap = n_p and self.det.next_frame > P[-1] + (self.s.max_period_s + self.s.max_pulse_s) * self.fs
        first = max(self.next_rev - 1, 0)
        if first < n_p and not gap:  # the oldest pending revolution starts after its previous passage
            keep = min(keep, int(math.floor(P[first])) - 2 * _MARGIN)  # (after a gap they all drop: period)
        cut = max(0, keep - self.start)
        if cut:
            self.buf = self.buf[cut:]
            if self.speed_buf is not None:
                self.speed_buf = self.speed_buf[cut:]
            self.start += cut


def _keys(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Keys' cubic convolution (a = -1/2) of samples ``x`` at fractional positions ``u``."""
    i = np.floor(u).astype(np.int64)
    f = u - i
    f2, f3 = f * f, f * f * f
    w = (-0.5 * f3 + f2 - 0.5 * f, 1.5 * f3 - 2.5 * f2 + 1, -1.5 * f3 + 2 * f2 + 0.5 * f, 0.5 * f3 - 0.5 * f2)
    return sum(wj * x[i + j] for j, wj in zip((-1, 0, 1, 2), w, strict=True))
