"""Checking the inputs of a prediction: traces, pressure, speed, angle grid.

Input files hold, per trace, one revolution of liner strain [-] (dimensionless, ~1e-3; not
microstrain, not percent) plus the inflation pressure [kPa] and the speed [km/h]:

- ``.npz``: arrays ``strain`` (N, K), ``pressure_kPa`` (N,) and ``speed_kmh`` (N,) (a scalar
  applies to every trace), optionally ``phi_rad`` (K,), the angle of each column.
- ``.csv`` / ``.parquet``: one row per trace, columns ``pressure_kPa``, ``speed_kmh`` and
  exactly ``strain_0`` .. ``strain_{K-1}`` (a missing or unexpected ``strain_*`` column is
  refused, by name: a gap would otherwise be read as a coarser grid).

Files are read in batches (:mod:`learn.deploy.sources`); :class:`InputChecker` checks each batch
and, at the end, the whole file (counts and extremes over every trace), so a bad value is
refused before any prediction. Pressure and speed outside :data:`learn.targets.PHYSICAL_LIMITS`
are unit slips (Pa for kPa, rpm for km/h) and are refused, naming the likely unit; values
merely outside the training range only warn (:func:`range_stats`).

Traces on another grid are resampled to the model's grid phi_k = -pi + 2 pi k / K_model:
without ``phi_rad`` the input is taken as uniform from -pi and resampled by FFT (exact for a
band-limited revolution; the ring model's traces are), with ``phi_rad`` by periodic linear
interpolation. Traces shorter than ``min_angles`` are refused. Every check raises
:class:`PredictInputError` naming the array and the valid range.
"""

from __future__ import annotations

import numpy as np

from ..signal.recording import INVERTED_RATIO, pulse_levels
from ..signal.settings import FrontEndSettings
from ..targets import KNOWN_INPUTS, MAX_ABS_STRAIN, PHYSICAL_LIMITS, TARGETS
from .sources import INPUT_SUFFIXES, PredictInputError, _bad, open_inputs, strain_columns

__all__ = ["PredictInputError", "OutOfRangeWarning", "InputChecker", "read_inputs", "validate_inputs",
           "resample_traces", "resample_message", "range_flags", "range_stats", "range_messages", "depth_flags",
           "strain_columns", "INPUT_SUFFIXES", "MAX_ABS_STRAIN", "DEFAULT_MIN_ANGLES"]

#: Fewest angles per revolution that are resampled to the model's grid.
DEFAULT_MIN_ANGLES = 256
_UNITS = {"pressure_kPa": "kPa", "speed_kmh": "km/h", "strain_peak_abs": "[-]", "tread_depth_mm": "mm"}
#: A trace whose contact pulse points down by at least this much [-] is refused (as a recording's is).
_MIN_PULSE = FrontEndSettings.min_level_ue * 1e-6
#: Other units a value may have been given in: (name, factor to the expected unit, typical range).
_GUESSES = {"pressure_kPa": ([("Pa", 1e-3), ("hPa (mbar)", 0.1), ("bar", 100.0), ("MPa", 1000.0)], (100, 500)),
            "speed_kmh": ([("m/h", 1e-3), ("m/min", 0.06), ("wheel rpm", 0.117)], (5, 250))}


class OutOfRangeWarning(UserWarning):
    """An input lies outside the range seen in training (the prediction extrapolates)."""


def _numeric(name, a):
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        _bad(f"{name} must be a real numeric array, got dtype {a.dtype}")
    return a.astype(np.float64)


def _unit_hint(key: str, value: float) -> str:
    candidates, (lo, hi) = _GUESSES[key]
    units = [f"{name} ({value:g} {name} = {value * f:.4g} {_UNITS[key]})" for name, f in candidates
             if lo <= abs(value) * f <= hi]
    return f": looks like {' or '.join(units[:2])}; convert to {_UNITS[key]}" if units else ""


def _strain_hint(peak: float) -> str:
    if peak <= 2.0:
        return "looks like percent (divide by 100)"
    if peak <= 100.0:
        return "looks like millistrain (divide by 1e3)"
    return "looks like microstrain (divide by 1e6)"


class InputChecker:
    """Checks input batches one by one (:meth:`add`) and then the whole file (:meth:`finish`).

    :meth:`add` refuses a structural problem at once (missing array, wrong shape or dtype) and
    returns the batch as float64 arrays, scalars broadcast; :meth:`finish` refuses value
    problems with their counts and extremes over every batch: non-finite values, pressure
    <= 0 kPa or outside :data:`PHYSICAL_LIMITS`, speed < 0 km/h or above them,
    |strain| > :data:`MAX_ABS_STRAIN`.
    """

    def __init__(self, source: str = "input"):
        self.source = source
        self.n = 0
        self.nonfinite: dict[str, list] = {}
        self.lo: dict[str, float] = {}
        self.hi: dict[str, float] = {}
        self.n_angles = None
        self.inverted: list = [0, [], 0.0, 0.0]  # count, first rows, dip and peak of the first [-]

    def add(self, data: dict) -> dict:
        if "strain" not in data:
            _bad(f"{self.source}: no 'strain' array (N traces x K angles, dimensionless strain [-]); "
                 f"found {sorted(data)}")
        strain = _numeric("strain", data["strain"])
        if strain.ndim != 2 or strain.shape[0] < 1 or strain.shape[1] < 1:
            _bad(f"strain must be a 2-D array [N traces, K angles] with N >= 1, got shape {strain.shape}")
        n = strain.shape[0]
        out = {"strain": strain}
        for key in KNOWN_INPUTS:
            if key not in data:
                _bad(f"{self.source}: missing known input {key!r} ([N] array or scalar in {_UNITS[key]}); "
                     f"every trace needs its {key.split('_')[0]}")
            a = _numeric(key, data[key])
            if a.ndim == 0 or a.shape == (1,):
                a = np.full(n, float(a.reshape(-1)[0]))
            if a.shape != (n,):
                _bad(f"{key} must have shape ({n},) to match strain's {n} traces, got {a.shape}")
            out[key] = a
        if "phi_rad" in data:
            phi = _numeric("phi_rad", data["phi_rad"])
            if phi.shape != (strain.shape[1],):
                _bad(f"phi_rad must have shape ({strain.shape[1]},) (one angle per strain column), got {phi.shape}")
            if not np.all(np.isfinite(phi)):
                _bad("phi_rad has non-finite values; all angles must be finite [rad]")
            if not np.all(np.diff(phi) > 0) or phi[-1] - phi[0] >= 2 * np.pi:
                _bad("phi_rad must be strictly increasing and span less than one revolution (2 pi rad)")
            gap, step = 2 * np.pi - (phi[-1] - phi[0]), float(np.diff(phi).max(initial=0.0))
            if len(phi) > 1 and gap > 2 * step + 1e-9:  # a uniform revolution leaves one step to wrap
                _bad(f"phi_rad must cover one revolution (a trace is one turn of the tyre): it spans "
                     f"{phi[-1] - phi[0]:.4g} of 2 pi rad, leaving a gap of {gap:.4g} rad > 2 x its largest step "
                     f"{step:.3g} rad")
            out["phi_rad"] = phi
        for key in TARGETS:  # optional truth (e.g. heldout_sample.npz): copied into the output
            if key in data and np.shape(data[key]) == (n,) and np.asarray(data[key]).dtype.kind in "fiu":
                out[f"true_{key}"] = np.asarray(data[key], np.float64)
        for key in ("strain", *KNOWN_INPUTS):
            a = out[key]
            bad = ~np.isfinite(a)
            if bad.any():
                rows = np.unique(np.nonzero(bad)[0]) + self.n
                entry = self.nonfinite.setdefault(key, [0, []])
                entry[0] += int(bad.sum())
                entry[1] = (entry[1] + rows[:10].tolist())[:10]
            finite = a[np.isfinite(a)]
            if finite.size:
                v = np.abs(finite) if key == "strain" else finite
                self.lo[key] = min(self.lo.get(key, np.inf), float(v.min()))
                self.hi[key] = max(self.hi.get(key, -np.inf), float(v.max()))
        up, down = pulse_levels(strain, axis=1)
        inv = np.flatnonzero((down > INVERTED_RATIO * up) & (down >= _MIN_PULSE))
        if inv.size:
            if not self.inverted[0]:
                self.inverted[2:] = float(down[inv[0]]), float(up[inv[0]])
            self.inverted[0] += inv.size
            self.inverted[1] = (self.inverted[1] + (inv[:10] + self.n).tolist())[:10]
        self.n += n
        return out

    def finish(self) -> int:
        """Refuse the value problems seen in any batch; return the number of traces."""
        if self.n == 0:
            _bad(f"{self.source} holds no traces (N = 0)")
        for key, (count, rows) in self.nonfinite.items():
            _bad(f"{key} has {count} non-finite value(s) (NaN or inf) in trace(s) {rows}"
                 f"{' ...' if count > len(rows) else ''}; all values must be finite")
        p_lo, p_hi = PHYSICAL_LIMITS["pressure_kPa"]
        if self.lo["pressure_kPa"] <= 0:
            _bad(f"pressure_kPa must be > 0 kPa (gauge inflation pressure), got min {self.lo['pressure_kPa']:g}")
        for key, (_, hi) in PHYSICAL_LIMITS.items():
            if self.hi[key] > hi:
                _bad(f"{key} must be <= {hi:g} {_UNITS[key]} for a road tyre, got max {self.hi[key]:g}"
                     f"{_unit_hint(key, self.hi[key])}")
        if self.lo["pressure_kPa"] < p_lo:
            _bad(f"pressure_kPa must be >= {p_lo:g} kPa for an inflated tyre, got min "
                 f"{self.lo['pressure_kPa']:g}{_unit_hint('pressure_kPa', self.lo['pressure_kPa'])}")
        if self.lo["speed_kmh"] < 0:
            _bad(f"speed_kmh must be >= 0 km/h, got min {self.lo['speed_kmh']:g}")
        peak = self.hi["strain"]
        if peak > MAX_ABS_STRAIN:
            _bad(f"strain must be dimensionless with |strain| <= {MAX_ABS_STRAIN} (liner strain is ~1e-3), "
                 f"got max |strain| {peak:g}: {_strain_hint(peak)}")
        count, rows, down, up = self.inverted
        if count:
            _bad(f"strain: the contact pulses of {count} trace(s) {rows}{' ...' if count > len(rows) else ''} point "
                 f"down (trace {rows[0]}: {-down:.3g} against {up:.3g} above the baseline): the gauge's sign is "
                 "inverted (tension is positive); multiply strain by -1")
        return self.n


def validate_inputs(data: dict, source: str = "input") -> dict:
    """Check one in-memory set of arrays (:class:`InputChecker`); return float64 arrays."""
    checker = InputChecker(source)
    out = checker.add(data)
    checker.finish()
    return out


def read_inputs(path) -> dict:
    """Read a whole input file into ``{"strain", "pressure_kPa", "speed_kmh"[, "phi_rad"]}`` arrays.

    Only reads (:func:`learn.deploy.sources.open_inputs`); :func:`validate_inputs` checks.
    """
    return open_inputs(path).read_all()


def resample_traces(strain, n_angles: int, phi_rad=None, min_angles: int = DEFAULT_MIN_ANGLES):
    """Traces (N, K) -> (N, n_angles) on the model grid phi_k = -pi + 2 pi k / n_angles [rad].

    Without ``phi_rad`` the input grid is taken as uniform from -pi (FFT resampling of the
    periodic trace); with it, periodic linear interpolation. K < ``min_angles`` is refused.
    """
    strain = np.asarray(strain, dtype=np.float64)
    k = strain.shape[1]
    target = -np.pi + 2 * np.pi * np.arange(n_angles) / n_angles
    if phi_rad is None and k == n_angles:
        return strain
    if phi_rad is not None and k == n_angles and np.allclose(phi_rad, target, atol=1e-9):
        return strain
    if k < min_angles:
        _bad(f"strain has {k} angles per trace; the model needs {n_angles} and traces with fewer "
             f"than min_angles={min_angles} are not resampled (too coarse to keep the contact "
             f"patch); give between {min_angles} and any number of angles per revolution")
    if phi_rad is None:
        from scipy.signal import resample

        return resample(strain, n_angles, axis=1)
    phi = np.mod(np.asarray(phi_rad, float) + np.pi, 2 * np.pi) - np.pi
    order = np.argsort(phi)
    phi, fp = phi[order], strain[:, order]
    xp = np.concatenate([phi[-1:] - 2 * np.pi, phi, phi[:1] + 2 * np.pi])
    fp = np.concatenate([fp[:, -1:], fp, fp[:, :1]], axis=1)
    hi = np.clip(np.searchsorted(xp, target, side="right"), 1, len(xp) - 1)
    w = (target - xp[hi - 1]) / (xp[hi] - xp[hi - 1])
    return fp[:, hi - 1] * (1 - w) + fp[:, hi] * w


def resample_message(n_in: int, n_angles: int, phi_given: bool) -> str:
    """The warning that traces were resampled: a table missing its last strain column looks like a coarser grid."""
    how = "periodic linear interpolation on phi_rad" if phi_given else "FFT, the input taken as uniform from -pi"
    return (f"strain: traces resampled from {n_in} to {n_angles} samples per revolution ({how}); check that "
            f"{n_in} is the input's grid (a dropped last column strain_{n_in} would read as a coarser grid)")


#: A depth beyond 0 .. the new depth by more than this [mm] (or 3 of its own standard deviations) is
#: flagged: closer to the range it is the estimator's ordinary error on a new or a bald tyre.
DEPTH_MARGIN_MM = 1.0


def depth_flags(depth_mm, ranges: dict, flags, stats: dict, std_mm=None) -> np.ndarray:
    """Add ``tread_depth_mm`` to the flags of predictions outside the physical range 0 .. the new depth
    (the card's largest training depth plus its smallest wear) by more than max(DEPTH_MARGIN_MM, 3 std):
    the trace is unlike any training one (an inverted or foreign signal), not just a noisy estimate."""
    if "tread_depth_mm" not in ranges:
        return flags
    new = float(ranges["tread_depth_mm"][1]) + float((ranges.get("wear_mm") or [0.0])[0])
    v = np.asarray(depth_mm, float)
    margin = DEPTH_MARGIN_MM if std_mm is None else np.maximum(DEPTH_MARGIN_MM, 3 * np.asarray(std_mm, float))
    out = (v < -margin) | (v > new + margin)
    s = stats.setdefault("tread_depth_mm", {"n_out": 0, "min": np.inf, "max": -np.inf, "range": [0.0, new]})
    s["n_out"] += int(out.sum())
    s["min"], s["max"] = min(s["min"], float(v.min())), max(s["max"], float(v.max()))
    return np.array([f"{f};tread_depth_mm" if o and f else "tread_depth_mm" if o else f for f, o in zip(flags, out)],
                    dtype=object)


def range_stats(inputs: dict, ranges: dict, stats: dict | None = None) -> tuple[np.ndarray, dict]:
    """Per-trace names of inputs outside ``ranges`` (the card's), and running counts / extremes.

    ``ranges`` maps ``pressure_kPa``, ``speed_kmh`` [their units] and ``strain_peak_abs`` [-]
    (per-trace max |strain|) to ``[low, high]``. ``stats`` (from an earlier batch) is updated:
    ``{key: {"n_out", "min", "max"}, "n": traces}``.
    """
    n = len(inputs["strain"])
    stats = stats if stats is not None else {"n": 0}
    values = {"pressure_kPa": inputs["pressure_kPa"], "speed_kmh": inputs["speed_kmh"],
              "strain_peak_abs": np.abs(inputs["strain"]).max(axis=1)}
    flags = [[] for _ in range(n)]
    for key, v in values.items():
        if key not in ranges:
            continue
        lo, hi = (float(x) for x in ranges[key])
        out = (v < lo) | (v > hi)
        s = stats.setdefault(key, {"n_out": 0, "min": np.inf, "max": -np.inf})
        s["n_out"] += int(out.sum())
        s["min"], s["max"] = min(s["min"], float(v.min())), max(s["max"], float(v.max()))
        for i in np.nonzero(out)[0]:
            flags[i].append(key)
    stats["n"] += n
    return np.array([";".join(f) for f in flags], dtype=object), stats


def range_messages(stats: dict, ranges: dict) -> list[str]:
    """One message per input with traces outside its training range (:func:`range_stats`)."""
    messages = []
    for key in ("pressure_kPa", "speed_kmh", "strain_peak_abs", "tread_depth_mm"):
        s = stats.get(key)
        if not s or not s["n_out"]:
            continue
        if key == "tread_depth_mm":  # an output: the physical range, not a training one
            messages.append(f"tread_depth_mm: {s['n_out']} of {stats['n']} prediction(s) outside the physical range "
                            f"[0, {s['range'][1]:.6g}] mm by more than max({DEPTH_MARGIN_MM:g} mm, 3 std) (got "
                            f"{s['min']:.6g} .. {s['max']:.6g}): their traces are unlike any training trace (a "
                            "foreign or inverted signal?), so these depths are not estimates")
            continue
        lo, hi = (float(x) for x in ranges[key])
        messages.append(f"{key}: {s['n_out']} of {stats['n']} trace(s) outside the training range "
                        f"[{lo:.6g}, {hi:.6g}] {_UNITS[key]} (got {s['min']:.6g} .. {s['max']:.6g}); "
                        "their predictions extrapolate")
    return messages


def range_flags(inputs: dict, ranges: dict) -> tuple[np.ndarray, list[str]]:
    """Per-trace names of inputs outside ``ranges`` (the card's) and one message per input."""
    flags, stats = range_stats(inputs, ranges)
    return flags, range_messages(stats, ranges)
