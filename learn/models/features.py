"""Hand-crafted features of liner strain traces, vectorised over traces.

A trace from a gauge at the inner liner (``physics.simulate_batch``) has, as the sensor passes
the footprint (leading edge first, phi < 0), a leading compressive peak, a tensile peak near
the contact centre and a trailing compressive peak. The classic intelligent-tyre features
(e.g. Park et al., Sensors 2023; the strain-feature SVM literature) describe that shape:

========================  ==========================================================  =======
feature                   definition                                                  unit
========================  ==========================================================  =======
tensile_peak_ue           max of the (smoothed) strain near the contact centre        ue
tensile_angle_rad         its angle (parabolic sub-sample refinement)                 rad
lead_peak_ue              min of the strain before the tensile peak                   ue
lead_angle_rad            its angle                                                   rad
trail_peak_ue             min of the strain after the tensile peak                    ue
trail_angle_rad           its angle                                                   rad
peak_spacing_rad          trail_angle - lead_angle: contact-length proxy              rad
peak_to_peak_ue           tensile_peak - mean(lead_peak, trail_peak)                  ue
asymmetry_ue              lead_peak - trail_peak: the longitudinal-force signature    ue
centre_offset_rad         tensile_angle - (lead_angle + trail_angle) / 2              rad
tensile_width_rad         width of the tensile peak at half of its height             rad
zero_cross_width_rad      width between the zero crossings around the tensile peak    rad
tensile_area_ue_rad       integral of the positive strain in the contact window       ue rad
lead_area_ue_rad          integral of the negative strain before the tensile peak     ue rad
trail_area_ue_rad         integral of the negative strain after the tensile peak      ue rad
area_asymmetry            (lead_area - trail_area) / (lead_area + trail_area)         -
rise_slope_ue_per_rad     steepest rise, leading peak -> tensile peak                 ue/rad
fall_slope_ue_per_rad     steepest fall, tensile peak -> trailing peak                ue/rad
slope_ratio               rise_slope / -fall_slope                                    -
baseline_ue               mean strain away from the footprint (|phi| > pi/2)          ue
rms_ue                    RMS of the whole trace                                      ue
========================  ==========================================================  =======

plus the inputs a car knows: ``pressure_kPa`` (TPMS) and ``speed_kmh``. ue = microstrain.

The hot path is pure NumPy on (n, n_angles) arrays; :func:`strain_features` checks its inputs
and works in chunks so that memory-mapped datasets of any size stream through it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.ndimage import uniform_filter1d

from ..targets import KNOWN_INPUTS

__all__ = ["FEATURE_NAMES", "KNOWN_INPUTS", "FEATURE_COLUMNS", "strain_features", "feature_frame"]

FEATURE_NAMES = (
    "tensile_peak_ue", "tensile_angle_rad", "lead_peak_ue", "lead_angle_rad", "trail_peak_ue",
    "trail_angle_rad", "peak_spacing_rad", "peak_to_peak_ue", "asymmetry_ue", "centre_offset_rad",
    "tensile_width_rad", "zero_cross_width_rad", "tensile_area_ue_rad", "lead_area_ue_rad",
    "trail_area_ue_rad", "area_asymmetry", "rise_slope_ue_per_rad", "fall_slope_ue_per_rad",
    "slope_ratio", "baseline_ue", "rms_ue",
)
#: Columns a feature model takes: the strain features, then the known scalars (pressure, speed).
FEATURE_COLUMNS = (*FEATURE_NAMES, *KNOWN_INPUTS)

_CONTACT_WINDOW_RAD = 0.8  # footprint + compressive peaks lie well inside |phi| < 0.8 rad
_CHUNK = 4096


def _refine(values, idx):
    """Parabolic sub-sample offset (in samples, -0.5..0.5) of an extremum at idx."""
    rows = np.arange(values.shape[0])
    k = values.shape[1]
    y0 = values[rows, np.clip(idx - 1, 0, k - 1)]
    y1 = values[rows, idx]
    y2 = values[rows, np.clip(idx + 1, 0, k - 1)]
    den = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(np.abs(den) > 0, 0.5 * (y0 - y2) / den, 0.0)
    return np.clip(off, -0.5, 0.5), y1 - 0.25 * (y0 - y2) * off


def _crossing(values, level, start, step):
    """Fractional index where values first drop below level walking from start by step (+-1).

    ``values`` (n, k), ``level`` (n,), ``start`` (n,) int. Linear interpolation between the
    last sample above and the first below; the window edge if no crossing.
    """
    n, k = values.shape
    cols = np.arange(k)
    below = values < level[:, None]
    if step > 0:
        mask = below & (cols[None, :] > start[:, None])
        first = np.where(mask.any(1), mask.argmax(1), k - 1)
        prev = np.maximum(first - 1, 0)
    else:
        mask = below & (cols[None, :] < start[:, None])
        last = np.where(mask.any(1), k - 1 - mask[:, ::-1].argmax(1), 0)
        first, prev = last, np.minimum(last + 1, k - 1)
    rows = np.arange(n)
    y_prev, y_first = values[rows, prev], values[rows, first]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(y_prev != y_first, (y_prev - level) / (y_prev - y_first), 0.0)
    return prev + step * np.clip(frac, 0.0, 1.0)


def _features_core(eps, phi, smooth_samples):
    """Features of microstrain traces eps (n, k) on the uniform grid phi (k,) [rad]."""
    n, k = eps.shape
    dphi = float(phi[1] - phi[0])
    if smooth_samples > 1:
        eps = uniform_filter1d(eps, size=smooth_samples, axis=1, mode="wrap")
    win = np.flatnonzero(np.abs(phi) < _CONTACT_WINDOW_RAD)
    w = eps[:, win]
    pw = phi[win]
    kw = w.shape[1]
    cols = np.arange(kw)[None, :]
    rows = np.arange(n)

    # Tensile peak: the global max inside the window (the footprint centre).
    i_t = w.argmax(1)
    off_t, peak_t = _refine(w, i_t)
    ang_t = pw[0] + (i_t + off_t) * dphi
    # Compressive peaks: minima before / after the tensile peak.
    big = np.finfo(float).max
    i_l = np.where(cols < i_t[:, None], w, big).argmin(1)
    i_r = np.where(cols > i_t[:, None], w, big).argmin(1)
    off_l, peak_l = _refine(w, i_l)
    off_r, peak_r = _refine(w, i_r)
    ang_l = pw[0] + (i_l + off_l) * dphi
    ang_r = pw[0] + (i_r + off_r) * dphi

    # Widths: half height of the tensile peak and zero crossings.
    half = 0.5 * peak_t
    width_half = (_crossing(w, half, i_t, +1) - _crossing(w, half, i_t, -1)) * dphi
    zero = np.zeros(n)
    width_zero = (_crossing(w, zero, i_t, +1) - _crossing(w, zero, i_t, -1)) * dphi

    # Areas (rectangle rule on the uniform grid).
    pos = np.clip(w, 0, None).sum(1) * dphi
    neg = np.clip(-w, 0, None)
    lead_area = np.where(cols < i_t[:, None], neg, 0).sum(1) * dphi
    trail_area = np.where(cols > i_t[:, None], neg, 0).sum(1) * dphi
    with np.errstate(divide="ignore", invalid="ignore"):
        area_asym = np.where(lead_area + trail_area > 0,
                             (lead_area - trail_area) / (lead_area + trail_area), 0.0)

    # Slopes between the compressive peaks and the tensile peak.
    d = np.diff(w, axis=1) / dphi  # d[:, j] between samples j and j+1
    dc = cols[:, :-1]
    rise = np.where((dc >= i_l[:, None]) & (dc < i_t[:, None]), d, -big).max(1)
    fall = np.where((dc >= i_t[:, None]) & (dc < i_r[:, None]), d, big).min(1)
    rise = np.where(rise == -big, 0.0, rise)
    fall = np.where(fall == big, 0.0, fall)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope_ratio = np.where(fall < 0, rise / -fall, 0.0)

    far = np.abs(phi) > np.pi / 2
    out = {
        "tensile_peak_ue": peak_t, "tensile_angle_rad": ang_t,
        "lead_peak_ue": peak_l, "lead_angle_rad": ang_l,
        "trail_peak_ue": peak_r, "trail_angle_rad": ang_r,
        "peak_spacing_rad": ang_r - ang_l,
        "peak_to_peak_ue": peak_t - 0.5 * (peak_l + peak_r),
        "asymmetry_ue": peak_l - peak_r,
        "centre_offset_rad": ang_t - 0.5 * (ang_l + ang_r),
        "tensile_width_rad": width_half, "zero_cross_width_rad": width_zero,
        "tensile_area_ue_rad": pos, "lead_area_ue_rad": lead_area, "trail_area_ue_rad": trail_area,
        "area_asymmetry": area_asym,
        "rise_slope_ue_per_rad": rise, "fall_slope_ue_per_rad": fall, "slope_ratio": slope_ratio,
        "baseline_ue": eps[:, far].mean(1), "rms_ue": np.sqrt((eps**2).mean(1)),
    }
    del rows
    return np.stack([out[name] for name in FEATURE_NAMES], axis=1)


def strain_features(strain, phi, smooth_samples: int = 5, chunk: int = _CHUNK) -> np.ndarray:
    """Shape features of strain traces.

    Parameters
    ----------
    strain : array_like (n, n_angles)
        Liner strain [-] (not microstrain), e.g. a memory-mapped ``open_dataset(...).strain``.
    phi : array_like (n_angles,)
        Uniform, increasing angle grid [rad], contact centre at 0.
    smooth_samples : int
        Width of the periodic moving average applied before peak picking [samples], >= 1
        (1 = no smoothing). Damps sensor noise in peaks and slopes.
    chunk : int
        Traces per vectorised block (bounds memory), >= 1.

    Returns
    -------
    ndarray (n, len(FEATURE_NAMES))
        Columns in :data:`FEATURE_NAMES` order, units in their names.

    Examples
    --------
    >>> import physics
    >>> r = physics.simulate_batch(physics.TireParameters(), 4000.0, 230e3, 16.7, 0.0, 0.0)
    >>> f = strain_features(r.strain, r.phi)
    >>> bool(f[0, FEATURE_NAMES.index("tensile_peak_ue")] > 5000)
    True
    """
    phi = np.asarray(phi, dtype=float)
    if phi.ndim != 1 or phi.size < 16:
        raise ValueError(f"phi must be a 1-D grid of >= 16 angles, got shape {phi.shape}")
    step = np.diff(phi)
    if not np.allclose(step, step[0], rtol=1e-6, atol=0) or step[0] <= 0:
        raise ValueError("phi must be uniform and increasing")
    if strain.ndim != 2 or strain.shape[1] != phi.size:
        raise ValueError(
            f"strain must have shape (n, {phi.size}) to match phi, got {tuple(strain.shape)}")
    if isinstance(smooth_samples, bool) or int(smooth_samples) != smooth_samples or smooth_samples < 1:
        raise ValueError(f"smooth_samples must be an integer >= 1, got {smooth_samples!r}")
    if int(chunk) != chunk or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    n = strain.shape[0]
    out = np.empty((n, len(FEATURE_NAMES)))
    for start in range(0, n, int(chunk)):
        block = np.asarray(strain[start:start + int(chunk)], dtype=float) * 1e6
        if not np.all(np.isfinite(block)):
            raise ValueError(f"strain has non-finite values in traces {start}..{start + len(block) - 1}")
        out[start:start + len(block)] = _features_core(block, phi, int(smooth_samples))
    return out


def feature_frame(dataset, index=None, smooth_samples: int = 5) -> pd.DataFrame:
    """Strain features plus :data:`KNOWN_INPUTS` for (a subset of) a dataset.

    Parameters
    ----------
    dataset : object
        With ``strain`` (n, n_angles) [-], ``phi`` (n_angles,) [rad] and ``labels``
        (DataFrame with ``pressure_kPa``, ``speed_kmh``), e.g. ``learn.data.open_dataset``.
    index : array_like of int, optional
        Trace indices (sorted for memory-mapped reads); all traces if None.
    smooth_samples : int
        See :func:`strain_features`.
    """
    labels = dataset.labels
    missing = [c for c in KNOWN_INPUTS if c not in labels.columns]
    if missing:
        raise ValueError(f"dataset labels lack the known input column(s) {missing}")
    if index is None:
        index = np.arange(len(labels))
    index = np.asarray(index, dtype=np.int64)
    strain = dataset.strain
    feats = np.empty((len(index), len(FEATURE_NAMES)))
    for start in range(0, len(index), _CHUNK):
        idx = index[start:start + _CHUNK]
        feats[start:start + len(idx)] = strain_features(
            np.asarray(strain[idx]), dataset.phi, smooth_samples=smooth_samples)
    frame = pd.DataFrame(feats, columns=list(FEATURE_NAMES))
    for c in KNOWN_INPUTS:
        frame[c] = labels[c].to_numpy(dtype=float)[index]
    return frame
