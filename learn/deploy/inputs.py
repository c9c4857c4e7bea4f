"""Reading and checking the inputs of a prediction: traces, pressure, speed, angle grid.

Input files hold, per trace, one revolution of liner strain [-] (dimensionless, ~1e-3; not
microstrain) plus the inflation pressure [kPa] and the speed [km/h]:

- ``.npz``: arrays ``strain`` (N, K), ``pressure_kPa`` (N,) and ``speed_kmh`` (N,) (a scalar
  applies to every trace), optionally ``phi_rad`` (K,), the angle of each column.
- ``.csv`` / ``.parquet``: one row per trace, columns ``pressure_kPa``, ``speed_kmh`` and
  ``strain_0`` .. ``strain_{K-1}``.

Traces on another grid are resampled to the model's grid phi_k = -pi + 2 pi k / K_model:
without ``phi_rad`` the input is taken as uniform from -pi and resampled by FFT (exact for a
band-limited revolution; the ring model's traces are), with ``phi_rad`` by periodic linear
interpolation. Traces shorter than ``min_angles`` are refused. Every check raises
:class:`PredictInputError` naming the array and the valid range, before any prediction.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from ..targets import KNOWN_INPUTS, TARGETS

__all__ = ["PredictInputError", "OutOfRangeWarning", "read_inputs", "validate_inputs",
           "resample_traces", "range_flags", "INPUT_SUFFIXES", "MAX_ABS_STRAIN", "DEFAULT_MIN_ANGLES"]

INPUT_SUFFIXES = (".npz", ".csv", ".parquet")
#: |strain| above this [-] (10 %) cannot be a liner gauge: most likely microstrain was passed.
MAX_ABS_STRAIN = 0.1
#: Fewest angles per revolution that are resampled to the model's grid.
DEFAULT_MIN_ANGLES = 256


class PredictInputError(ValueError):
    """An input file, array or model path that cannot be used (message says which and why)."""


class OutOfRangeWarning(UserWarning):
    """An input lies outside the range seen in training (the prediction extrapolates)."""


def _bad(msg):
    raise PredictInputError(msg)


def read_inputs(path) -> dict:
    """Read an input file into ``{"strain", "pressure_kPa", "speed_kmh"[, "phi_rad"]}`` arrays.

    Only reads; :func:`validate_inputs` checks shapes and values.
    """
    path = Path(path)
    if path.suffix not in INPUT_SUFFIXES:
        _bad(f"input={str(path)!r}: expected a file ending in {', '.join(INPUT_SUFFIXES)}")
    if not path.is_file():
        _bad(f"input={str(path)!r} does not exist")
    if path.suffix == ".npz":
        try:
            z = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            _bad(f"input={str(path)!r} is not a readable .npz archive ({type(exc).__name__}: {exc})")
        if not isinstance(z, np.lib.npyio.NpzFile):
            _bad(f"input={str(path)!r} holds a single array, not an .npz archive of named arrays "
                 "(strain, pressure_kPa, speed_kmh)")
        try:
            with z:
                data = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
            _bad(f"input={str(path)!r} is not an .npz archive of numeric arrays "
                 f"({type(exc).__name__}: {exc})")
        return data
    try:
        frame = pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)
    except Exception as exc:
        _bad(f"input={str(path)!r} is not a readable {path.suffix} table "
             f"({type(exc).__name__}: {exc})")
    cols = [c for c in frame.columns if str(c).startswith("strain_")]
    try:
        cols.sort(key=lambda c: int(str(c)[len("strain_"):]))
    except ValueError:
        _bad(f"input={str(path)!r}: strain columns must be named strain_0 .. strain_<K-1>")
    data = {k: frame[k].to_numpy() for k in KNOWN_INPUTS if k in frame.columns}
    if cols:
        data["strain"] = frame[cols].to_numpy()
    return data


def _numeric(name, a):
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        _bad(f"{name} must be a real numeric array, got dtype {a.dtype}")
    return a.astype(np.float64)


def validate_inputs(data: dict, source: str = "input") -> dict:
    """Check the arrays of :func:`read_inputs`; return float64 arrays with scalars broadcast.

    Raises :class:`PredictInputError` for a missing array, a wrong shape or dtype, a
    non-finite value, pressure <= 0 kPa, speed < 0 km/h, or |strain| > MAX_ABS_STRAIN.
    """
    if "strain" not in data:
        _bad(f"{source}: no 'strain' array (N traces x K angles, dimensionless strain [-]); "
             f"found {sorted(data)}")
    strain = _numeric("strain", data["strain"])
    if strain.ndim != 2 or strain.shape[0] < 1 or strain.shape[1] < 1:
        _bad(f"strain must be a 2-D array [N traces, K angles] with N >= 1, got shape "
             f"{strain.shape}")
    n = strain.shape[0]
    out = {"strain": strain}
    units = {"pressure_kPa": "kPa", "speed_kmh": "km/h"}
    for key in KNOWN_INPUTS:
        if key not in data:
            _bad(f"{source}: missing known input {key!r} ([N] array or scalar in {units[key]}); "
                 f"every trace needs its {key.split('_')[0]}")
        a = _numeric(key, data[key])
        if a.ndim == 0 or a.shape == (1,):
            a = np.full(n, float(a.reshape(-1)[0]))
        if a.shape != (n,):
            _bad(f"{key} must have shape ({n},) to match strain's {n} traces, got {a.shape}")
        out[key] = a
    for key, a in out.items():
        bad = ~np.isfinite(a)
        if bad.any():
            rows = np.unique(np.nonzero(bad)[0])
            _bad(f"{key} has {int(bad.sum())} non-finite value(s) (NaN or inf) in trace(s) "
                 f"{rows[:10].tolist()}{' ...' if len(rows) > 10 else ''}; all values must be finite")
    if np.any(out["pressure_kPa"] <= 0):
        _bad(f"pressure_kPa must be > 0 kPa (gauge inflation pressure), got min "
             f"{out['pressure_kPa'].min():g}")
    if np.any(out["speed_kmh"] < 0):
        _bad(f"speed_kmh must be >= 0 km/h, got min {out['speed_kmh'].min():g}")
    peak = float(np.abs(strain).max())
    if peak > MAX_ABS_STRAIN:
        _bad(f"strain must be dimensionless with |strain| <= {MAX_ABS_STRAIN} (liner strain is "
             f"~1e-3), got max |strain| {peak:g}: pass strain, not microstrain (divide by 1e6)")
    if "phi_rad" in data:
        phi = _numeric("phi_rad", data["phi_rad"])
        if phi.shape != (strain.shape[1],):
            _bad(f"phi_rad must have shape ({strain.shape[1]},) (one angle per strain column), "
                 f"got {phi.shape}")
        if not np.all(np.isfinite(phi)):
            _bad("phi_rad has non-finite values; all angles must be finite [rad]")
        if not np.all(np.diff(phi) > 0) or phi[-1] - phi[0] >= 2 * np.pi:
            _bad("phi_rad must be strictly increasing and span less than one revolution "
                 "(2 pi rad)")
        out["phi_rad"] = phi
    for key in TARGETS:  # optional truth (e.g. heldout_sample.npz): copied into the output
        if key in data and np.shape(data[key]) == (n,) and np.asarray(data[key]).dtype.kind in "fiu":
            out[f"true_{key}"] = np.asarray(data[key], np.float64)
    return out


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


def range_flags(inputs: dict, ranges: dict) -> tuple[np.ndarray, list[str]]:
    """Per-trace names of inputs outside ``ranges`` (the card's) and one message per input.

    ``ranges`` maps ``pressure_kPa``, ``speed_kmh`` [their units] and ``strain_peak_abs`` [-]
    (per-trace max |strain|) to ``[low, high]``.
    """
    n = len(inputs["strain"])
    values = {"pressure_kPa": inputs["pressure_kPa"], "speed_kmh": inputs["speed_kmh"],
              "strain_peak_abs": np.abs(inputs["strain"]).max(axis=1)}
    units = {"pressure_kPa": "kPa", "speed_kmh": "km/h", "strain_peak_abs": "[-]"}
    flags = [[] for _ in range(n)]
    messages = []
    for key, v in values.items():
        if key not in ranges:
            continue
        lo, hi = (float(x) for x in ranges[key])
        out = (v < lo) | (v > hi)
        if out.any():
            for i in np.nonzero(out)[0]:
                flags[i].append(key)
            messages.append(f"{key}: {int(out.sum())} of {n} trace(s) outside the training range "
                            f"[{lo:g}, {hi:g}] {units[key]} (got {v.min():g} .. {v.max():g}); "
                            "their predictions extrapolate")
    return np.array([";".join(f) for f in flags], dtype=object), messages
