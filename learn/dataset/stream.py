"""Continuous gauge signals of a drive dataset (``stream`` in conf/generate_drives.yaml; docs/dataset.md).

With ``stream=true`` (or ``stream.enabled=true`` and any key below), every shard of a drive dataset
also holds, per drive, the signal the gauge's ADC records over the whole drive
(``shard-NNNNN.stream.npy``: float32 (drives, samples) strain [-], NaN where packets were lost),
one label row per true revolution of those signals (``shard-NNNNN.stream.parquet``,
:data:`STREAM_LABEL_UNITS`) and their dropouts and spikes (``shard-NNNNN.stream_events.parquet``).
:func:`write_streams` is the one hook that :mod:`learn.dataset.drive_shard` calls.

How every revolution gets its physics: the wheel angle is integrated from the drive's speed
profile (:class:`DrivePlan`'s PCHIP, sampled at :data:`KNOT_RATE_HZ`) times omega / v of the
drive's recorded revolutions (slip and rolling radius); revolution j is the angle interval
[2 pi j - pi, 2 pi j + pi), its contact centre at 2 pi j (``passage_time_s``), and its reference
(``reference_time_s``, phi = 0 of the dataset's recorded revolutions under ``sensor.trigger``) where
the detector of :mod:`learn.dataset.passage` finds the passage on the revolution's noise-free
signal through the gauge's band limit (or the centre, for ``contact``). Each revolution is simulated
(:func:`physics.simulate_batch`, in batches) at its own operating point: the speed at its passage
from the profile; load, slip ratio and the other per-trace inputs interpolated linearly in time
between the drive's recorded revolutions (which carry the vehicle dynamics and the slip
inversion), friction held from the last one, all held beyond the first and last. So the cost is
one simulation per revolution (~4,000 per 10-minute drive, ~0.4 s at ~10,000 traces/s) and no slip
iteration; standstill makes no revolution (the angle stands still, the signal holds).

Seeds: ``SeedSequence(seed, (5, drive_id))`` draws the drive's initial wheel angle, offset wander,
spikes and packet losses; ``(5, drive_id, 1 + c)`` the white noise of sample chunk c of
:data:`CHUNK` samples. The bytes do not depend on workers or shards.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from physics import simulate_batch

from .job import PHYSICS_LABELS
from .passage import passage_angle
from .sampling import STIFFNESS
from .stream_sensor import (
    FINE_TABLE,
    KNOT_RATE_HZ,
    SPIKE_SHAPE,
    StreamModel,
    WheelAngle,
    adc,
    draw_events,
    render,
    revolution_tables,
    wander,
)

__all__ = ["write_streams", "STREAM_LABEL_UNITS", "STREAM_EVENT_UNITS", "CHUNK"]

#: Samples per synthesis chunk (fixed: part of the data's definition, bounds the memory).
CHUNK = 1 << 18
STREAM_SEED_KEY = 5
_BATCH = 512  # revolutions per simulate_batch call
_MIN_SPEED_MPS = 0.1  # physics floor for a partial revolution that starts at a standstill
_UE = 1e-6
_TWO_PI = 2 * math.pi

#: Label columns of ``shard-NNNNN.stream.parquet`` (one row per true revolution of a stream).
STREAM_LABEL_UNITS = {
    "drive_id": "drive [-]", "tyre_id": "tyre [-]",
    "revolution": "revolution of the stream, 0 = the one at its first sample [-]",
    "passage_time_s": "time the gauge passes the contact centre [s]; NaN outside the stream",
    "reference_time_s": "time the gauge passes phi = 0 of the dataset's traces (sensor.trigger): passage: the "
                        "detector's threshold midpoint on the revolution's noise-free signal through the gauge's "
                        "band limit (learn.dataset.passage); contact: the contact centre [s]; NaN outside the stream",
    "start_time_s": "revolution start, gauge at phi = -pi [s]; NaN before the stream",
    "end_time_s": "revolution end, gauge at phi = +pi [s]; NaN after the stream",
    "sample_start": "first sample of the revolution [-]", "sample_end": "one past its last sample [-]",
    "complete": "the whole revolution lies in the stream",
    "speed_kmh": "vehicle speed at the passage [km/h]", "load_N": "wheel load of its physics [N]",
    "pressure_kPa": "inflation pressure [kPa]", "slip_ratio": "slip ratio of its physics [-]",
    "mu_s": "static friction [-]", "mu_d": "sliding friction [-]",
    "wear_level": "index of the wear level [-]", "wear_mm": "tread wear [mm]",
    "tread_depth_mm": "remaining tread thickness [mm]",
    **{k: f"physics output: {k}" for k in PHYSICS_LABELS},
    "sensor_gain": "gauge gain of the tyre [-]", "sensor_offset_ue": "gauge offset of the tyre [microstrain]",
    "has_dropout": "a packet loss hits the revolution", "has_saturation": "a sample is at the ADC's range",
    "has_spike": "an impulsive spike hits the revolution",
}
#: Columns of ``shard-NNNNN.stream_events.parquet``.
STREAM_EVENT_UNITS = {"drive_id": "drive [-]",
                      "kind": "'stream' (one per drive, in the order of the shard's stream rows), 'dropout' "
                              "(samples NaN) or 'spike'",
                      "sample": "first sample [-]", "n_samples": "samples [-]",
                      "amplitude_ue": "spike amplitude [microstrain] (NaN for a dropout)"}


def write_streams(job, writer, drives: dict, revs: dict, tyres: dict, tyre_of_drive, inputs: dict,
                  slip_ratio, omega_rad_s) -> None:
    """The shard's streams into ``writer`` (a :class:`ShardWriter`): array ``stream`` and two tables.

    ``drives``, ``revs``, ``tyres``, ``tyre_of_drive``: as in the drive shard; ``inputs`` (the
    :func:`simulate_batch` keywords), ``slip_ratio`` and ``omega_rad_s`` of its recorded revolutions.
    """
    from threadpoolctl import threadpool_limits

    model = StreamModel(**job.data_config["stream"])
    n = model.n_samples(job.drive_plan.duration_s)
    out = writer.add_array("stream", (len(drives["drive_id"]), n))
    labels, events = [], []
    with threadpool_limits(1):
        for i, d in enumerate(drives["drive_id"]):
            rows = np.flatnonzero(revs["drive"] == i)
            t = int(tyre_of_drive[i])
            rec = {k: np.asarray(v)[rows] for k, v in inputs.items()}
            if rows.size == 0:  # never above min_speed_kmh: the tyre's values, the shard's typical load
                rec = _fallback(job, tyres, t, inputs, drives["pressure_kPa"][i] * 1e3)
            rec_t = revs["time_s"][rows] if rows.size else np.zeros(1)
            rec_slip = np.asarray(slip_ratio)[rows] if rows.size else np.zeros(1)
            rec_g = (np.asarray(omega_rad_s)[rows] / rec["speed_mps"]) if rows.size else _free_rolling(job, rec)
            lab, ev = _drive_stream(job, model, int(d), rec, rec_t, rec_slip, rec_g, n, out[i],
                                    float(tyres["sensor_gain"][t]), float(tyres["sensor_offset_ue"][t]) * _UE)
            lab.update(drive_id=np.full(len(lab["revolution"]), d), tyre_id=np.full(len(lab["revolution"]), t),
                       pressure_kPa=np.full(len(lab["revolution"]), drives["pressure_kPa"][i]),
                       **{k: np.full(len(lab["revolution"]), tyres[k][t]) for k in
                          ("wear_level", "wear_mm", "tread_depth_mm", "sensor_gain", "sensor_offset_ue")})
            labels.append(pd.DataFrame({k: lab[k] for k in STREAM_LABEL_UNITS}))
            ev["drive_id"] = np.full(len(ev["kind"]), d)
            events.append(pd.DataFrame({k: ev[k] for k in STREAM_EVENT_UNITS}))
    writer.tables["stream_revolutions"] = pd.concat(labels, ignore_index=True)
    writer.tables["stream_events"] = pd.concat(events, ignore_index=True)


def _fallback(job, tyres, t, inputs, pressure_Pa) -> dict:
    rec = {"load_N": np.median(inputs["load_N"]) if len(inputs["load_N"]) else 4000.0, "pressure_Pa": pressure_Pa,
           "speed_mps": 1.0, "wear_m": tyres["wear_mm"][t] * 1e-3,
           "mu_s": np.median(inputs["mu_s"]) if len(inputs["mu_s"]) else 1.0}
    rec["mu_d"] = rec["mu_s"] * tyres["mu_d_over_mu_s"][t]
    rec.update({k: tyres[k][t] for k in ("unitire_n", "unitire_lambda", "unitire_skew", "zeta")})
    rec.update({field: tyres[column][t] for field, column in STIFFNESS.items()})
    return {k: np.atleast_1d(np.asarray(v, float)) for k, v in rec.items()}


def _free_rolling(job, rec) -> np.ndarray:
    res = simulate_batch(job.tire, slip_ratio=np.zeros(1), n_angles=2 * job.tire.n_modes + 2,
                         load_grid=job.load_grid, **rec)
    return res.omega_rad_s / rec["speed_mps"]


def _wheel(job, d, rec_t, rec_g, theta0):
    """The wheel angle and the knots' times and speeds [m/s] of drive ``d``."""
    plan = dataclasses.replace(job.drive_plan, revolution_rate_Hz=KNOT_RATE_HZ, min_speed_kmh=-math.inf)
    _, kin = plan.draw(job.seed, [d])  # the drive's own speed profile, every knot (standstill too)
    t, v, dist = kin["time_s"], kin["speed_mps"], kin["distance_m"]
    g = np.interp(t, rec_t, rec_g)  # omega / v [rad/m]: rolling radius and slip of the recorded revolutions
    theta = theta0 + np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(dist))])
    return WheelAngle(0.0, 1.0 / KNOT_RATE_HZ, theta, g * v), t, v


def _operating_points(rec, rec_t, rec_slip, t_op, speed):
    """Per-revolution :func:`simulate_batch` keywords at times ``t_op`` (module doc)."""
    last = np.clip(np.searchsorted(rec_t, t_op, side="right") - 1, 0, len(rec_t) - 1)
    ops = {}
    for k, v in rec.items():
        if k == "speed_mps":
            ops[k] = np.maximum(speed, _MIN_SPEED_MPS)
        elif k in ("mu_s", "mu_d"):
            ops[k] = v[last]  # piecewise-constant road friction
        else:
            ops[k] = np.full(t_op.shape, v[0]) if np.all(v == v[0]) else np.interp(t_op, rec_t, v)
    return ops, np.interp(t_op, rec_t, rec_slip)


class _Tables:
    """Fine tables of contiguous revolution rows, simulated once each as the stream moves forward."""

    def __init__(self, job, model, ops, slip, gain):
        self.job, self.model, self.ops, self.slip, self.gain = job, model, ops, slip, gain
        self.first, self.done = 0, 0
        self.tab = np.empty((0, FINE_TABLE), np.float32)
        self.physics = {k: np.full(len(slip), np.nan) for k in PHYSICS_LABELS}
        self.passage = np.zeros(len(slip))  # angle of each revolution's detected passage [rad]

    def rows(self, lo: int, hi: int) -> tuple[np.ndarray, int]:
        """Tables of rows ``lo .. hi`` (both included) and the row of the first one."""
        keep = self.tab[max(lo - self.first, 0):]
        new = []
        for a in range(self.done, hi + 1, _BATCH):
            b = min(a + _BATCH, hi + 1)
            res = simulate_batch(self.job.tire, slip_ratio=self.slip[a:b], n_angles=self.job.n_angles,
                                 load_grid=self.job.load_grid, **{k: v[a:b] for k, v in self.ops.items()})
            for column, (attr, scale) in PHYSICS_LABELS.items():
                self.physics[column][a:b] = getattr(res, attr) * scale
            new.append(revolution_tables(res.strain, res.omega_rad_s, self.gain, self.model.bandwidth_Hz,
                                         self.job.tire.n_modes, self.model.filter_order))
            if self.job.sensor.trigger == "passage":
                self.passage[a:b] = passage_angle(new[-1])[0]
        self.first, self.done = max(lo, self.first), max(self.done, hi + 1)
        self.tab = np.concatenate([keep, *new]) if new else keep
        return self.tab, self.first


def _drive_stream(job, model, d, rec, rec_t, rec_slip, rec_g, n, out, gain, offset):
    """Write drive ``d``'s stream into ``out`` (n samples); return its revolution labels and events."""
    fs = model.sample_rate_Hz
    rng = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=(STREAM_SEED_KEY, d)))
    wheel, t_knot, v_knot = _wheel(job, d, rec_t, rec_g, _TWO_PI * rng.random())
    t_last = (n - 1) / fs
    th = wheel(np.array([0.0, t_last]))
    j = np.arange(math.floor(th[0] / _TWO_PI + 0.5), math.floor(th[1] / _TWO_PI + 0.5) + 1)
    inside = lambda x: np.where(x <= t_last, x, np.nan)  # noqa: E731
    passage = inside(wheel.inverse(_TWO_PI * j))
    start, end = inside(wheel.inverse(_TWO_PI * j - math.pi)), inside(wheel.inverse(_TWO_PI * j + math.pi))
    t_op = np.where(np.isfinite(passage), passage, np.where(j == j[0], 0.0, t_last))
    speed = np.interp(t_op, t_knot, v_knot)
    ops, slip = _operating_points(rec, rec_t, rec_slip, t_op, speed)
    ev = draw_events(rng, n, fs, model.spike_rate_Hz, model.spike_amplitude_ue * _UE, model.dropout_rate_Hz,
                     model.dropout_length_s, model.packet_samples)
    w_t, w_v = wander(rng, n / fs, model.offset_wander_ue_rms * _UE, model.offset_wander_time_s)
    tables = _Tables(job, model, ops, slip, gain)
    flags = np.zeros((3, len(j)))  # dropout, saturation, spike samples per revolution
    spike_at = (ev["spike_sample"][:, None] + np.arange(len(SPIKE_SHAPE))).ravel()
    spike_val = (ev["spike_amplitude"][:, None] * SPIKE_SHAPE).ravel()
    loss_start, loss_stop = ev["dropout_start"], ev["dropout_start"] + ev["dropout_samples"]
    floor = -math.inf
    for c, n0 in enumerate(range(0, n, CHUNK)):
        n1 = min(n0 + CHUNK, n)
        t = np.arange(n0, n1) / fs
        theta = np.maximum.accumulate(np.maximum(wheel(t), floor)) - _TWO_PI * j[0]  # never backwards
        floor = theta[-1] + _TWO_PI * j[0]
        row = np.clip(np.floor(theta / _TWO_PI + 0.5).astype(np.int64), 0, len(j) - 1)
        tab, first = tables.rows(max(int(row[0]) - 1, 0), min(int(row[-1]) + 1, len(j) - 1))
        x = render(theta, tab, first, len(j)).astype(np.float64)
        noise = np.random.default_rng(np.random.SeedSequence(job.seed, spawn_key=(STREAM_SEED_KEY, d, 1 + c)))
        x += offset + np.interp(t, w_t, w_v) + noise.standard_normal(n1 - n0) * (model.noise_ue_rms * _UE)
        hit = (spike_at >= n0) & (spike_at < n1)
        np.add.at(x, spike_at[hit] - n0, spike_val[hit])
        q, saturated = adc(x, model.adc_range_ue * _UE, model.adc_bits)
        gone = np.zeros(n1 - n0, bool)
        for a, b in zip(loss_start, loss_stop, strict=True):  # a few losses per chunk
            if a < n1 and b > n0:
                gone[max(a, n0) - n0:min(b, n1) - n0] = True
        q[gone] = np.nan
        out[n0:n1] = q
        spiky = np.zeros(n1 - n0, bool)
        spiky[spike_at[hit] - n0] = True
        for f, mask in enumerate((gone, saturated, spiky)):
            flags[f] += np.bincount(row, weights=mask, minlength=len(j))
    reference = inside(wheel.inverse(_TWO_PI * j + tables.passage)) if job.sensor.trigger == "passage" else passage
    lab = {"revolution": j - j[0], "passage_time_s": passage, "reference_time_s": reference,
           "start_time_s": start, "end_time_s": end,
           "sample_start": np.clip(np.ceil(np.nan_to_num(start, nan=0.0) * fs), 0, n).astype(np.int64),
           "sample_end": np.clip(np.ceil(np.nan_to_num(end, nan=t_last + 1 / fs) * fs), 0, n).astype(np.int64),
           "complete": np.isfinite(start) & np.isfinite(end), "speed_kmh": speed * 3.6,
           "load_N": ops["load_N"], "slip_ratio": slip, "mu_s": ops["mu_s"], "mu_d": ops["mu_d"],
           **tables.physics, "has_dropout": flags[0] > 0, "has_saturation": flags[1] > 0, "has_spike": flags[2] > 0}
    n_drop, n_spike = len(ev["dropout_start"]), len(ev["spike_sample"])
    events = {"kind": ["stream"] + ["dropout"] * n_drop + ["spike"] * n_spike,
              "sample": np.concatenate([[0], ev["dropout_start"], ev["spike_sample"]]),
              "n_samples": np.concatenate([[n], ev["dropout_samples"], np.full(n_spike, len(SPIKE_SHAPE))]),
              "amplitude_ue": np.concatenate([np.full(1 + n_drop, np.nan), ev["spike_amplitude"] / _UE])}
    return lab, events
