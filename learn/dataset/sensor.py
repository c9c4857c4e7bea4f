"""Strain-gauge sensor model: what the liner gauge and its electronics add to a clean trace.

For a clean liner strain eps(phi) on the fixed angle grid phi_j = -pi + 2 pi j / K [rad] (phi = 0
at the contact centre), each trace gets its own sensor (every trace is an independent tyre +
sensor instance; in the drive layout the gain and offset are passed in, one gauge per tyre, and
the rest is drawn per revolution). The gauge records

    r(phi) = (1 + g) eps(phi + delta) + o + d ((phi + pi) / (2 pi) - 1/2) + noise

with gain error g ~ N(0, gain_error_pct_rms/100), offset o ~ N(0, offset_ue_rms), drift d ~
N(0, drift_ue_rms) (a linear baseline wander over the revolution, end to end), trigger jitter
delta ~ N(0, trigger_jitter_deg_rms) and white noise of ``noise_ue_rms``. Without
``sample_rate_Hz`` the noise is per grid point and the jitter is an exact (Fourier) shift of the
band-limited trace. With ``sample_rate_Hz`` the gauge is sampled in time at that rate, from a
random sampling phase, for the trace's wheel speed; the noise is per time sample, and the samples
are resampled (periodic linear interpolation) onto the fixed angle grid, as a real angle-domain
pipeline does.

Which angle is phi = 0 of the stored trace (``trigger``):

- ``passage`` (default): the revolution's contact passage as a front end finds it: the detector
  of :mod:`learn.dataset.passage` (the one :mod:`learn.signal` uses in a stream) applied to the
  recorded revolution r (noise, gain, offset, drift included) gives its passage at phi = a; the
  stored trace is r advanced by a, ``m(phi) = r~(phi + a) + d (...)`` where r~ is r without the
  drift (an exact Fourier shift; the drift is a baseline wander in time and stays a ramp over the
  stored window). The passage then sits at phi = 0 up to the detector's own error on the noisy
  revolution (about 0.004 deg RMS at 5 microstrain). A real front end has no other trigger, so
  no extra timing error is added: the jitter moves the gauge's samples against the pulse before
  the detector (the random sample phase of a gauge in time), which then takes the shift out.
- ``contact``: phi = 0 is the geometric contact centre plus the jitter (an angle encoder's
  once-per-revolution reference): ``m = r``. No signal shows the contact centre: the passage of a
  tyre lies 0.46 +- 0.36 deg before it depending on its footprint skew, so a model trained on
  these traces reads a front end's revolutions with a tyre-dependent shift.

Both draw the same values in the same order; ``contact`` gives the bytes of algorithm version 3.
The label ``trigger_shift_deg`` is the total: the stored sample at phi sees the contact-centred
trace at phi + shift.

Strains are [-] inside; config values in microstrain (ue, 1e-6). ``docs/dataset.md`` gives the
reasoning behind the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, check_keys, number
from .passage import THRESHOLD_FRACTION, passage_angle, shift
from .sensor_kernels import add_ramp, record

__all__ = ["SensorModel", "SENSOR_LABEL_UNITS", "TRIGGERS"]

_UE = 1e-6
#: Largest gain error RMS [%]: the gain 1 + g stays positive unless a draw lies 10 sigma low.
MAX_GAIN_ERROR_PCT = 10.0
_UPSAMPLE = 4  # band-limited upsampling of the clean trace before time-domain interpolation
_BLOCK = 1024  # traces per block in the time-domain path (bounds memory)
#: Angle references of the stored traces (``sensor.trigger``; module doc).
TRIGGERS = ("passage", "contact")

#: Label columns drawn by the sensor model, with their units.
SENSOR_LABEL_UNITS = {
    "sensor_gain": "gain factor 1 + g applied to the clean strain [-]",
    "sensor_offset_ue": "additive offset [microstrain]",
    "sensor_drift_ue": "baseline drift over the revolution, end to end [microstrain]",
    "trigger_jitter_deg": "angle error delta of the gauge's samples before the trigger; the recorded sample at "
                          "phi sees phi + delta [deg]",
    "trigger_shift_deg": "the stored sample at phi sees the contact-centred trace at phi + shift: delta plus the "
                         "detected passage (trigger passage) or delta (contact) [deg]",
    "sample_phase": "time-sampling phase in units of one sample period, 0 if not sampled [-]",
}


@dataclass(frozen=True)
class SensorModel:
    """Validated sensor settings; build from config with :meth:`from_config`.

    Attributes
    ----------
    noise_ue_rms : float
        White measurement noise [microstrain RMS], >= 0.
    gain_error_pct_rms : float
        Standard deviation of the gain error [%], >= 0.
    offset_ue_rms : float
        Standard deviation of the offset [microstrain], >= 0.
    drift_ue_rms : float
        Standard deviation of the end-to-end baseline drift over one revolution [microstrain].
    trigger_jitter_deg_rms : float
        Standard deviation of the angle-reference error [deg], >= 0.
    sample_rate_Hz : float or None
        Time-domain sampling rate [Hz]; None samples directly on the angle grid.
    trigger : str
        Angle reference of the stored traces, one of :data:`TRIGGERS` (module doc).
    """

    noise_ue_rms: float = 0.0
    gain_error_pct_rms: float = 0.0
    offset_ue_rms: float = 0.0
    drift_ue_rms: float = 0.0
    trigger_jitter_deg_rms: float = 0.0
    sample_rate_Hz: float | None = None
    trigger: str = "passage"

    @classmethod
    def from_config(cls, cfg, where: str = "sensor") -> SensorModel:
        """Check a ``sensor`` config section; negative levels raise :class:`ConfigError`.

        ``trigger`` may be left out (``passage``)."""
        keys = {"noise_ue_rms", "gain_error_pct_rms", "offset_ue_rms", "drift_ue_rms",
                "trigger_jitter_deg_rms", "sample_rate_Hz"}
        check_keys(cfg, where, keys, {"trigger"})
        trigger = cfg.get("trigger", cls.trigger)
        if trigger not in TRIGGERS:
            raise ConfigError(f"{where}.trigger = {trigger!r}: valid values are {', '.join(TRIGGERS)}")
        values = {k: number(cfg[k], f"{where}.{k}", 0.0, 1e6 if k.endswith("ue_rms") else 90.0)
                  for k in sorted(keys - {"sample_rate_Hz", "gain_error_pct_rms"})}
        g = number(cfg["gain_error_pct_rms"], f"{where}.gain_error_pct_rms", 0.0)
        if g > MAX_GAIN_ERROR_PCT:
            raise ConfigError(f"{where}.gain_error_pct_rms = {g:g} % must be in [0, {MAX_GAIN_ERROR_PCT:g}] %: "
                              f"the gain 1 + g, g ~ N(0, {where}.gain_error_pct_rms), must stay positive, which "
                              f"at {MAX_GAIN_ERROR_PCT:g} % needs a draw 10 sigma low")
        values["gain_error_pct_rms"] = g
        rate = cfg["sample_rate_Hz"]
        if rate is not None:
            rate = number(rate, f"{where}.sample_rate_Hz", 0.0, 1e8, low_open=True)
        return cls(sample_rate_Hz=rate, trigger=trigger, **values)

    @property
    def reference(self) -> str:
        """What phi = 0 of a stored trace is (manifests, data cards)."""
        return ("the detected contact passage (threshold-crossing midpoint, learn.dataset.passage)"
                if self.trigger == "passage" else "the contact centre (plus the trigger jitter)")

    def check_rate(self, max_revolution_Hz: float, min_revolution_Hz: float, n_modes: int,
                   where: str = "sensor", speed_key: str = "sampling.speed_kmh.min") -> None:
        """Require Nyquist for the model's highest harmonic at the fastest wheel.

        Parameters
        ----------
        max_revolution_Hz, min_revolution_Hz : float
            Extreme wheel revolution frequencies of the plan [Hz].
        n_modes : int
            Highest harmonic in the ring's strain [-].
        speed_key : str
            The config key of the plan's lowest speed (named when it is too low).
        """
        if self.sample_rate_Hz is None:
            return
        need = 2.0 * n_modes * max_revolution_Hz
        if self.sample_rate_Hz < need:
            raise ConfigError(
                f"{where}.sample_rate_Hz = {self.sample_rate_Hz:g} Hz is below the Nyquist rate "
                f"{need:.0f} Hz of harmonic {n_modes} at the plan's top speed"
            )
        if min_revolution_Hz <= 0 or self.sample_rate_Hz / min_revolution_Hz > 2e5:
            raise ConfigError(
                f"{where}.sample_rate_Hz needs {speed_key} > 0 and at most 200,000 "
                f"samples per revolution; raise {speed_key}"
            )

    def gain_offset(self, z_gain, z_offset) -> tuple[np.ndarray, np.ndarray]:
        """Gain factor 1 + g [-] and offset o [-] (strain) from standard-normal draws."""
        gain = 1.0 + np.asarray(z_gain) * (self.gain_error_pct_rms / 100.0)
        return gain, np.asarray(z_offset) * (self.offset_ue_rms * _UE)

    def apply(self, clean: np.ndarray, omega_rad_s: np.ndarray, rng: np.random.Generator,
              band_limit: int | None = None, gain: np.ndarray | None = None,
              offset: np.ndarray | None = None):
        """Measured traces and the drawn sensor values.

        Parameters
        ----------
        clean : ndarray (n, K)
            Clean liner strain on the grid phi_j = -pi + 2 pi j / K [-].
        omega_rad_s : ndarray (n,)
            Wheel angular speed of each trace [rad/s] (used with ``sample_rate_Hz``).
        rng : numpy.random.Generator
            The only source of randomness; draws happen in a fixed order.
        band_limit : int, optional
            Highest harmonic present in ``clean`` (the ring model's n_modes) [-]; the Fourier
            shift then skips the empty bins above it. None keeps every bin.
        gain, offset : ndarray (n,), optional
            Given gain factors 1 + g [-] and offsets [-] (strain) of the traces, e.g. one gauge
            per tyre over many revolutions (:meth:`gain_offset`); then they are not drawn and
            ``rng`` draws only the per-revolution terms (drift, jitter, phase, noise).

        The draws do not depend on ``trigger``; ``passage`` references the recorded revolutions
        at their detected passage afterwards (module doc).

        Returns
        -------
        measured : ndarray (n, K) float32
            Measured strain [-].
        labels : dict
            The drawn values, columns of :data:`SENSOR_LABEL_UNITS`.
        """
        n, K = clean.shape
        if gain is None and offset is None:
            gain, offset = self.gain_offset(rng.standard_normal(n), rng.standard_normal(n))
        elif gain is None or offset is None:
            raise ValueError("give both gain and offset, or neither")
        gain, offset = np.broadcast_to(gain, (n,)).astype(float), np.broadcast_to(offset, (n,)).astype(float)
        drift = rng.standard_normal(n) * (self.drift_ue_rms * _UE)
        jitter = rng.standard_normal(n) * math.radians(self.trigger_jitter_deg_rms)
        phase = rng.random(n) if self.sample_rate_Hz is not None else np.zeros(n)
        if self.sample_rate_Hz is None:
            measured = self._on_grid(clean, gain, offset, drift, jitter, rng, band_limit)
        else:
            measured = np.empty((n, K), dtype=np.float32)
            for s in range(0, n, _BLOCK):
                sl = slice(s, min(s + _BLOCK, n))
                measured[sl] = self._sampled(clean[sl], omega_rad_s[sl], gain[sl], offset[sl],
                                             drift[sl], jitter[sl], phase[sl], rng)
        total = jitter
        if self.trigger == "passage":
            measured, passage = self._at_passage(measured, drift)
            total = jitter + passage
        labels = {
            "sensor_gain": gain, "sensor_offset_ue": offset / _UE, "sensor_drift_ue": drift / _UE,
            "trigger_jitter_deg": np.degrees(jitter), "trigger_shift_deg": np.degrees(total), "sample_phase": phase,
        }
        return measured, labels

    @staticmethod
    def _at_passage(recorded, drift):
        """Recorded revolutions advanced to their detected passage, and its angle [rad] (module doc).

        The drift ramp is taken out before the shift and put back after it, in one pass each."""
        n, K = recorded.shape
        out = np.empty((n, K), np.float32)
        angle = np.empty(n)
        ramp = np.arange(K) / K - 0.5
        work = np.empty((min(n, _BLOCK), K))
        for s in range(0, n, _BLOCK):
            sl = slice(s, min(s + _BLOCK, n))
            angle[sl], _ = passage_angle(recorded[sl], THRESHOLD_FRACTION)
            y = work[:sl.stop - s]
            add_ramp(recorded[sl], drift[sl], ramp, -1.0, y)
            add_ramp(shift(y, angle[sl]), drift[sl], ramp, 1.0, out[sl])
        return out, angle

    def _on_grid(self, clean, gain, offset, drift, jitter, rng, band_limit):
        n, K = clean.shape
        if self.trigger_jitter_deg_rms > 0:
            # Exact shift of the band-limited trace; gain and offset ride on the coefficients.
            bins = K // 2 + 1 if band_limit is None else min(band_limit + 1, K // 2 + 1)
            X = np.fft.rfft(clean, axis=1)[:, :bins]
            X *= gain[:, None] * np.exp(1j * np.outer(jitter, np.arange(bins)))
            X[:, 0] += offset * K
            x = np.fft.irfft(X, n=K, axis=1)
        else:
            x = clean * gain[:, None] + offset[:, None]
        noise = np.empty((0, K), np.float32)
        if self.noise_ue_rms > 0:
            noise = rng.standard_normal((n, K), dtype=np.float32)
        # out = float32(x + drift ramp) + noise (noise_ue_rms [ue] as float32) in one pass
        out = np.empty((n, K), np.float32)
        record(x, drift, np.arange(K) / K - 0.5, noise, np.float32(self.noise_ue_rms * _UE), out)
        return out

    def _sampled(self, clean, omega, gain, offset, drift, jitter, phase, rng):
        """Time-domain sampling at sample_rate_Hz, then resampling to the angle grid."""
        n, K = clean.shape
        step = omega / self.sample_rate_Hz  # angle per sample [rad]
        per_rev = 2 * np.pi / step
        # Sample k (k = -1, 0, 1, ...) sits at angle -pi + (phase + k) step; grid point j lies
        # between samples k0 and k0 + 1 with k0 = floor((phi_j + pi) / step - phase).
        pos = (2 * np.pi * np.arange(K) / K)[None, :] / step[:, None] - phase[:, None]
        k0 = np.floor(pos).astype(np.int64)
        frac = pos - k0
        m = int(np.ceil(per_rev.max())) + 3
        noise = rng.standard_normal((n, m)) * (self.noise_ue_rms * _UE)
        fine = np.fft.irfft(np.fft.rfft(clean, axis=1), n=_UPSAMPLE * K, axis=1) * _UPSAMPLE
        rows = np.arange(n)[:, None]

        def sample(k):
            # Measured value of sample k: the true angle is off by the trigger error.
            theta = (phase[:, None] + k) * step[:, None] + jitter[:, None]  # from -pi [rad]
            t = theta / (2 * np.pi) * (_UPSAMPLE * K)
            i = np.floor(t).astype(np.int64)
            f = t - i
            i %= _UPSAMPLE * K
            value = (1 - f) * fine[rows, i] + f * fine[rows, (i + 1) % (_UPSAMPLE * K)]
            t_rev = (phase[:, None] + k) / per_rev[:, None]  # time since -pi [revolutions]
            return (gain[:, None] * value + offset[:, None] + drift[:, None] * (t_rev - 0.5)
                    + noise[rows, k + 1])

        return ((1 - frac) * sample(k0) + frac * sample(k0 + 1)).astype(np.float32)
