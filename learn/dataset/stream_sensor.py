"""The gauge over a whole drive: its settings (:class:`StreamModel`) and the signal as arrays.

:class:`StreamModel` holds the validated ``stream`` section of conf/generate_drives.yaml. The rest
are pure functions and small classes without I/O, used by :mod:`learn.dataset.stream`:

- :class:`WheelAngle`: the wheel's angle theta(t) [rad], a cubic Hermite curve through knots of
  theta and dtheta/dt; evaluated at any time and inverted (the time a given angle is reached).
  The sensor sees the contact centre when theta = 2 pi j (revolution j), so revolution j spans
  theta in [2 pi j - pi, 2 pi j + pi): the model's grid phi from -pi with the contact at 0.
- :func:`revolution_tables`: each revolution's clean trace times the gauge gain, through the
  gauge's band limit (a Butterworth magnitude at the revolution's harmonic frequencies, zero
  phase), on a fine periodic angle table.
- :func:`render`: the samples of a time range, looked up in the tables of their revolutions, with
  a short crossfade to the neighbouring revolution around theta = 2 pi j +- pi (off the contact),
  so the signal is continuous where one steady revolution hands over to the next.
- :func:`draw_events`, :func:`wander`, :func:`adc`: offset wander (Ornstein-Uhlenbeck), impulsive
  spikes, packet losses and the ADC (quantisation, saturation at its range).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, check_keys, integer, number

__all__ = ["StreamModel", "KNOT_RATE_HZ", "WheelAngle", "revolution_tables", "render", "draw_events", "wander", "adc",
           "FINE_TABLE", "CROSSFADE_RAD"]

#: Points of the fine periodic table per revolution (linear interpolation there is within
#: (pi n / M)^2 / 8 = 7e-5 of harmonic n = 60's amplitude).
FINE_TABLE = 8192
#: Half-width of the crossfade between neighbouring revolutions, around phi = +-pi [rad].
CROSSFADE_RAD = math.radians(20.0)
#: Shape of an impulsive spike: relative amplitude of its consecutive samples [-].
SPIKE_SHAPE = np.array([1.0, 0.5, 0.25])
_TWO_PI = 2.0 * math.pi
#: Rate of the speed-profile knots of the wheel angle [Hz].
KNOT_RATE_HZ = 100.0


@dataclass(frozen=True)
class StreamModel:
    """Validated ``stream`` settings (what the gauge's ADC adds over a whole drive).

    Attributes
    ----------
    sample_rate_Hz : float
        ADC rate [Hz] (``stream.sample_rate_Hz``, else ``sensor.sample_rate_Hz``, else 10 kHz).
    bandwidth_Hz : float
        -3 dB frequency of the gauge + anti-alias filter [Hz] (null: 0.4 x the rate).
    filter_order : int
        Order of its Butterworth magnitude response (applied at zero phase) [-].
    noise_ue_rms : float
        White noise per sample [microstrain RMS] (null: ``sensor.noise_ue_rms``).
    offset_wander_ue_rms, offset_wander_time_s : float
        Ornstein-Uhlenbeck wander of the offset (thermal): RMS [microstrain], correlation time [s].
    spike_rate_Hz, spike_amplitude_ue : float
        Impulsive spikes (road impacts, EMI): mean rate [1/s], median amplitude [microstrain].
    adc_range_ue : float
        ADC full scale +-range [microstrain]: beyond it the samples saturate.
    adc_bits : int
        ADC resolution over the full range [-].
    dropout_rate_Hz, dropout_length_s : float
        Packet-loss bursts: mean rate [1/s] and mean length [s] (exponential, whole packets).
    packet_samples : int
        Samples per radio packet [-].
    """

    sample_rate_Hz: float = 10000.0
    bandwidth_Hz: float = 4000.0
    filter_order: int = 4
    noise_ue_rms: float = 5.0
    offset_wander_ue_rms: float = 20.0
    offset_wander_time_s: float = 60.0
    spike_rate_Hz: float = 0.05
    spike_amplitude_ue: float = 1500.0
    adc_range_ue: float = 10000.0
    adc_bits: int = 16
    dropout_rate_Hz: float = 0.1
    dropout_length_s: float = 0.02
    packet_samples: int = 64

    @classmethod
    def from_config(cls, cfg, sensor, where: str = "stream") -> StreamModel | None:
        """``stream`` section (a mapping with ``enabled``, or true / false) -> model, None if off."""
        if cfg is None or cfg is False:
            return None
        if cfg is not True and not isinstance(cfg, Mapping):  # 1, "yes": not taken for true
            raise ConfigError(f"{where} must be true, false or a mapping of its keys, got {cfg!r}")
        cfg = {} if cfg is True else dict(cfg)
        keys = {f.name for f in dataclasses.fields(cls)}
        check_keys(cfg, where, set(), {"enabled", *keys})
        enabled = cfg.pop("enabled", True)
        if not isinstance(enabled, bool):  # a string such as "maybe" would be truthy
            raise ConfigError(f"{where}.enabled must be true or false, got {enabled!r}")
        if not enabled:
            return None
        rate = cfg.get("sample_rate_Hz")
        if rate is not None and sensor.sample_rate_Hz is not None and rate != sensor.sample_rate_Hz:
            raise ConfigError(f"{where}.sample_rate_Hz = {rate:g} Hz differs from sensor.sample_rate_Hz = "
                              f"{sensor.sample_rate_Hz:g} Hz: one gauge has one rate (set one, or both equal)")
        rate = number(rate if rate is not None else sensor.sample_rate_Hz or cls.sample_rate_Hz,
                      f"{where}.sample_rate_Hz", 100, 1e6)
        v = {"sample_rate_Hz": rate}
        bw = cfg.get("bandwidth_Hz")
        v["bandwidth_Hz"] = 0.4 * rate if bw is None else number(bw, f"{where}.bandwidth_Hz", 0, rate / 2,
                                                                   low_open=True)
        noise = cfg.get("noise_ue_rms")
        v["noise_ue_rms"] = sensor.noise_ue_rms if noise is None else number(noise, f"{where}.noise_ue_rms", 0, 1e5)
        v["filter_order"] = integer(cfg.get("filter_order", cls.filter_order), f"{where}.filter_order", 1, 16)
        for key, lo, hi, lo_open in (("offset_wander_ue_rms", 0, 1e5, False), ("offset_wander_time_s", 0, 1e6, True),
                                     ("spike_rate_Hz", 0, 1e3, False), ("spike_amplitude_ue", 0, 1e6, False),
                                     ("adc_range_ue", 0, 1e6, True), ("dropout_rate_Hz", 0, 1e3, False),
                                     ("dropout_length_s", 0, 60, True)):
            v[key] = number(cfg.get(key, getattr(cls, key)), f"{where}.{key}", lo, hi, low_open=lo_open)
        v["adc_bits"] = integer(cfg.get("adc_bits", cls.adc_bits), f"{where}.adc_bits", 4, 24)
        v["packet_samples"] = integer(cfg.get("packet_samples", cls.packet_samples), f"{where}.packet_samples",
                                      1, 1 << 16)
        return cls(**v)

    def check(self, plan, tire, worn_mm: float, where: str = "stream") -> None:
        """Nyquist for the model's top harmonic at the plan's top speed; recorded revolutions dense enough."""
        if plan.revolution_rate_Hz < 0.5:
            raise ConfigError(f"{where} needs drive.revolution_rate_Hz >= 0.5 Hz (got {plan.revolution_rate_Hz:g}): "
                              "the stream's operating conditions are interpolated between recorded revolutions")
        r = tire.R + 0.5 * tire.h + tire.l - worn_mm * 1e-3
        need = 2.0 * tire.n_modes * plan.max_speed_kmh / 3.6 / (_TWO_PI * r)
        if self.sample_rate_Hz < need:
            raise ConfigError(f"{where}.sample_rate_Hz = {self.sample_rate_Hz:g} Hz is below the Nyquist rate "
                              f"{need:.0f} Hz of harmonic {tire.n_modes} at the plan's top speed")

    def n_samples(self, duration_s: float) -> int:
        """Samples of every stream of a drive of ``duration_s`` (up to the last speed knot) [-]."""
        last_knot = (math.ceil(duration_s * KNOT_RATE_HZ - 1e-9) - 1) / KNOT_RATE_HZ
        return int(math.floor(last_knot * self.sample_rate_Hz + 1e-9)) + 1


class WheelAngle:
    """theta(t) [rad] through uniform knots ``t0 + k h`` with values ``theta`` and slopes ``rate`` [rad/s]."""

    def __init__(self, t0: float, h: float, theta: np.ndarray, rate: np.ndarray):
        self.t0, self.h = float(t0), float(h)
        self.theta, self.rate = np.asarray(theta, float), np.asarray(rate, float)

    @property
    def t_end(self) -> float:
        """Time of the last knot [s]."""
        return self.t0 + self.h * (len(self.theta) - 1)

    def _segment(self, t):
        u = (np.asarray(t, float) - self.t0) / self.h
        k = np.clip(np.floor(u).astype(np.int64), 0, len(self.theta) - 2)
        return k, u - k

    def _cubic(self, k, s):
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * self.theta[k] + (s3 - 2 * s2 + s) * self.h * self.rate[k]
                + (3 * s2 - 2 * s3) * self.theta[k + 1] + (s3 - s2) * self.h * self.rate[k + 1])

    def __call__(self, t) -> np.ndarray:
        """theta at times ``t`` [s] (the end segments extend beyond the knots)."""
        return self._cubic(*self._segment(t))

    def speed(self, t) -> np.ndarray:
        """dtheta/dt at ``t``, linear between the knots [rad/s]."""
        k, s = self._segment(t)
        return (1 - s) * self.rate[k] + s * self.rate[k + 1]

    def inverse(self, target) -> np.ndarray:
        """The first time at which theta reaches each ``target`` [s]; NaN outside the knots' range."""
        target = np.asarray(target, float)
        k = np.clip(np.searchsorted(self.theta, target, side="left") - 1, 0, len(self.theta) - 2)
        lo, hi = np.zeros(target.shape), np.ones(target.shape)
        for _ in range(48):  # bisection on the segment's cubic: 2^-48 of a knot interval
            mid = 0.5 * (lo + hi)
            below = self._cubic(k, mid) < target
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        t = self.t0 + (k + 0.5 * (lo + hi)) * self.h
        return np.where((target < self.theta[0]) | (target > self.theta[-1]), np.nan, t)


def revolution_tables(strain: np.ndarray, omega_rad_s: np.ndarray, gain: float, bandwidth_Hz: float,
                      n_modes: int, order: int = 4, n_fine: int = FINE_TABLE) -> np.ndarray:
    """Gain x band-limited clean traces on ``n_fine`` angles from -pi, float32 (n, n_fine) [-].

    ``strain`` (n, K) holds harmonics up to ``n_modes``; harmonic k of a revolution at
    ``omega_rad_s`` is at k omega / 2 pi [Hz] and is scaled by |H| = 1 / sqrt(1 + (f / f_c)^(2 order)).
    """
    n, K = strain.shape
    bins = min(n_modes + 1, K // 2 + 1)
    X = np.fft.rfft(strain, axis=1)[:, :bins]
    f = np.outer(omega_rad_s / _TWO_PI, np.arange(bins))
    X *= (gain * n_fine / K) / np.sqrt(1.0 + (f / bandwidth_Hz) ** (2 * order))
    return np.fft.irfft(X, n=n_fine, axis=1).astype(np.float32)


def _lookup(tables, rows, psi):
    m = tables.shape[1]
    u = (psi / _TWO_PI + 0.5) * m
    i = np.floor(u).astype(np.int64)
    f = (u - i).astype(np.float32)
    i %= m
    return tables[rows, i] * (1 - f) + tables[rows, (i + 1) % m] * f


def render(theta: np.ndarray, tables: np.ndarray, first_row: int, n_rows: int) -> np.ndarray:
    """Clean signal [-] at wheel angles ``theta``: table row ``j - first_row`` for revolution ``j``.

    Rows are clipped to ``[0, n_rows)`` (the drive's own revolutions); within ``CROSSFADE_RAD`` of
    phi = +-pi the value blends linearly into the neighbour's (half and half at the boundary).
    """
    j = np.floor(theta / _TWO_PI + 0.5).astype(np.int64)
    psi = theta - _TWO_PI * j
    rows = np.clip(j, 0, n_rows - 1) - first_row
    out = _lookup(tables, rows, psi)
    near = np.flatnonzero(np.abs(psi) > math.pi - CROSSFADE_RAD)
    if near.size:
        p = psi[near]
        other = np.clip(j[near] + np.where(p > 0, 1, -1), 0, n_rows - 1) - first_row
        w = (0.5 * (np.abs(p) - (math.pi - CROSSFADE_RAD)) / CROSSFADE_RAD).astype(np.float32)
        out[near] = (1 - w) * out[near] + w * _lookup(tables, other, p)  # periodic: same table angle
    return out


def draw_events(rng: np.random.Generator, n_samples: int, fs: float, spike_rate_Hz: float,
                spike_amplitude: float, dropout_rate_Hz: float, dropout_length_s: float,
                packet_samples: int) -> dict:
    """Spikes and packet losses of one stream, from ``rng`` in a fixed order.

    Spikes: Poisson in time at ``spike_rate_Hz``, amplitude ``spike_amplitude`` [-] x log-normal
    (sigma 0.5), random sign, shape :data:`SPIKE_SHAPE`. Losses: Poisson at ``dropout_rate_Hz``,
    each starting on a packet boundary and lasting an exponential time of mean
    ``dropout_length_s``, rounded up to whole packets of ``packet_samples``; overlaps merge.
    Returns ``spike_sample``, ``spike_amplitude`` [-], ``dropout_start``, ``dropout_samples``.
    """
    duration = n_samples / fs
    n_spikes = rng.poisson(spike_rate_Hz * duration)
    spike_at = np.sort(rng.integers(0, n_samples, n_spikes))
    amp = spike_amplitude * np.exp(0.5 * rng.standard_normal(n_spikes)) * rng.choice([-1.0, 1.0], n_spikes)
    n_drop = rng.poisson(dropout_rate_Hz * duration)
    n_packets = -(-n_samples // packet_samples)
    first = np.sort(rng.integers(0, n_packets, n_drop))
    length = np.maximum(1, np.ceil(rng.exponential(dropout_length_s * fs, n_drop) / packet_samples)).astype(np.int64)
    start, stop = first * packet_samples, np.minimum((first + length) * packet_samples, n_samples)
    if n_drop:  # merge overlapping losses
        stop = np.maximum.accumulate(stop)
        first_of_group = np.flatnonzero(np.concatenate([[True], start[1:] > stop[:-1]]))
        start, stop = start[first_of_group], np.maximum.reduceat(stop, first_of_group)
    return {"spike_sample": spike_at.astype(np.int64), "spike_amplitude": amp,
            "dropout_start": start.astype(np.int64), "dropout_samples": (stop - start).astype(np.int64)}


def wander(rng: np.random.Generator, duration_s: float, rms: float, time_s: float, rate_Hz: float = 10.0):
    """Knot times [s] and values [-] of an Ornstein-Uhlenbeck offset wander (stationary, RMS ``rms``,
    correlation time ``time_s``), sampled at ``rate_Hz`` and joined linearly."""
    n = int(math.ceil(duration_s * rate_Hz)) + 2
    z = rng.standard_normal(n)
    a = math.exp(-1.0 / (rate_Hz * time_s))
    x = np.empty(n)
    x[0] = z[0]
    for i in range(1, n):  # a short loop: 10 values per second of drive
        x[i] = a * x[i - 1] + math.sqrt(1 - a * a) * z[i]
    return np.arange(n) / rate_Hz, rms * x


def adc(x: np.ndarray, full_scale: float, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """Quantised and clipped samples (float32 [-]) and the mask of saturated ones.

    The ADC spans [-full_scale, full_scale) in 2^bits steps; values beyond are held at the range.
    """
    step = 2.0 * full_scale / (1 << bits)
    q = np.round(x / step)
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    saturated = (q < lo) | (q > hi)
    return (np.clip(q, lo, hi) * step).astype(np.float32), saturated
