"""Settings of the stream front end (``frontend`` in conf/predict.yaml and conf/evaluate.yaml).

Every value is a property of the gauge signal or of the vehicle, not of a model; the defaults and
their reasoning are in docs/export.md ("Predict on a recording").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from ..config import ConfigError, check_keys, integer, number
from ..dataset.passage import THRESHOLD_FRACTION

__all__ = ["FrontEndSettings"]


@dataclass(frozen=True)
class FrontEndSettings:
    """Validated front-end settings.

    Attributes
    ----------
    threshold_fraction : float
        Passage threshold: this fraction of the peak level above the baseline [-] (the running
        level finds the pulses, each pulse's own peak times it: :mod:`learn.dataset.passage`).
        The default is the sensor model's (:data:`learn.dataset.passage.THRESHOLD_FRACTION`,
        0.3: the steep flanks of the pulse); another value references the revolutions
        differently from the training traces (+-0.05 moves the passage by ~0.03 deg).
    level_passages : int
        The running peak level is the median peak of this many last passages [-].
    min_level_ue : float
        No passage is sought while the peak level is below this [microstrain] (standstill).
    min_pulse_s, max_pulse_s : float
        Shortest and longest time above the threshold of a passage [s]: shorter is a spike
        (never under 4 samples), longer a wheel standing on the sensor.
    min_peak_fraction : float
        A passage's peak must reach this fraction of the level [-] (a wheel creeping to a stop
        with the gauge at the threshold makes short runs of noise above it).
    spike_sigma, spike_fraction : float
        A sample is a spike when it departs from the median of itself and its neighbours by more
        than ``spike_sigma`` noise RMS and ``spike_fraction`` of the peak level [-].
    min_period_s, max_period_s : float
        Plausible revolution periods [s] (0.02 s: 350 km/h; 1.5 s: about 4.6 km/h, below which
        the drive datasets record no revolution).
    max_accel_mps2, max_speed_change : float
        Largest change of the wheel speed between consecutive intervals: as a vehicle
        acceleration [m/s^2], but never more than this relative change [-] (a missed passage
        halves it, a false one doubles it), plus 3 % for the timing noise.
    duty_tolerance : float
        A passage whose duration / period departs from the running median by more than this
        relative amount marks a missed or a false passage [-].
    rolling_radius_m : float
        Effective rolling radius that turns the wheel's period into a speed when the recording
        has no speed channel [m] (the model tyre: 0.308 m at 4 kN, 230 kPa).
    reference_offset_deg : float
        Where the training traces' phi = 0 lies after the threshold midpoint [deg of rotation];
        the cut grid and the passage times are moved by it. 0 (by construction) for models
        trained on ``sensor.trigger=passage`` data, whose revolutions are referenced at this
        detector's passage. For ``sensor.trigger=contact`` data (phi = 0 at the contact centre)
        a constant cannot match: the midpoint lies 0.46 +- 0.36 deg before the centre, by the
        tyre's footprint skew (``scripts/calibrate_reference.py`` measures both).
    """

    threshold_fraction: float = THRESHOLD_FRACTION
    level_passages: int = 8
    min_level_ue: float = 300.0
    min_pulse_s: float = 0.0004
    max_pulse_s: float = 0.5
    min_peak_fraction: float = 0.5
    spike_sigma: float = 10.0
    spike_fraction: float = 0.05
    min_period_s: float = 0.02
    max_period_s: float = 1.5
    max_accel_mps2: float = 10.0
    max_speed_change: float = 0.3
    duty_tolerance: float = 0.25
    rolling_radius_m: float = 0.308
    reference_offset_deg: float = 0.0

    @classmethod
    def from_config(cls, cfg=None, where: str = "frontend") -> FrontEndSettings:
        """A ``frontend`` mapping (any subset of the fields) -> checked settings."""
        if cfg is not None and not isinstance(cfg, Mapping):  # dict(5): "'int' object is not iterable"
            raise ConfigError(f"{where} must be a mapping of front-end settings (e.g. {where}.min_level_ue=200 "
                              f"or {where}={{}}), got {cfg!r}")
        cfg = dict(cfg or {})
        check_keys(cfg, where, set(), {f.name for f in dataclasses.fields(cls)})
        v = {f.name: cfg.get(f.name, f.default) for f in dataclasses.fields(cls)}
        out = {"level_passages": integer(v["level_passages"], f"{where}.level_passages", 1, 1000)}
        for key, lo, hi in (("threshold_fraction", 0.05, 0.95), ("min_level_ue", 0, 1e6), ("min_pulse_s", 0, 0.1),
                            ("max_pulse_s", 0.001, 10), ("min_peak_fraction", 0, 1), ("max_speed_change", 0.01, 10),
                            ("spike_sigma", 1, 1e6), ("spike_fraction", 0, 1),
                            ("min_period_s", 0.001, 10), ("max_period_s", 0.01, 100), ("max_accel_mps2", 0, 100),
                            ("duty_tolerance", 0.01, 10), ("rolling_radius_m", 0.05, 2),
                            ("reference_offset_deg", -10, 10)):
            out[key] = number(v[key], f"{where}.{key}", lo, hi, low_open=key == "min_level_ue")
        if out["min_period_s"] >= out["max_period_s"]:
            number(out["min_period_s"], f"{where}.min_period_s", 0, out["max_period_s"], high_open=True)
        return cls(**out)
