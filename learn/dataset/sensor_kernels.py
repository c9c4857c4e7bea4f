"""Compiled per-trace loops of the sensor model and the passage detector (numba).

Each kernel does, row by row, the arithmetic of the numpy code it replaces, operation by
operation in float64 (float32 only where that code rounds to float32), so its results are the
same bits; tests compare them:

- :func:`passage_rows`: the peak, the median baseline and the threshold crossings of each periodic
  revolution, as :func:`learn.dataset.passage.crossings` finds them on the revolution rolled so
  that its peak sits at column K // 2 (:func:`learn.dataset.passage.passage_crossings`);
- :func:`record`, :func:`detrend`, :func:`retrend`: the sensor model's elementwise passes
  (:class:`learn.dataset.sensor.SensorModel`): drift ramp, float32 rounding and noise in one pass.

Strains are [-]; angles are grid indices here (the callers turn them into radians).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["passage_rows", "record", "add_ramp"]


@njit(cache=True)
def passage_rows(x, fraction, lag, rise, fall, found):
    """Crossings of each row of ``x`` (n, K), finite, read as periodic; False if a sample is not finite.

    Fills ``lag`` (the peak's column minus K // 2: rolled column c is column (c + lag) mod K),
    ``rise`` and ``fall`` (crossing positions in rolled columns, fractional) and ``found`` (both
    crossings found; otherwise they are placed half a sample outside the last sample above, as
    :func:`learn.dataset.passage.crossings` does). The baseline is the row's median, the
    threshold baseline + fraction (peak - baseline).
    """
    n, K = x.shape
    row = np.empty(K, np.float64)
    for i in range(n):
        peak = 0
        top = np.float64(x[i, 0])
        for j in range(K):
            v = np.float64(x[i, j])
            if not np.isfinite(v):
                return False
            row[j] = v
            if v > top:
                top = v
                peak = j
        lg = peak - K // 2
        # The peak of the rolled row: its first largest sample in rolled order.
        pk = 0
        top = row[lg % K]
        for c in range(1, K):
            v = row[(c + lg) % K]
            if v > top:
                top = v
                pk = c
        base = np.median(row)
        thr = base + fraction * (top - base)
        before = -1
        for c in range(pk - 1, -1, -1):
            if not row[(c + lg) % K] > thr:
                before = c
                break
        after = K
        for c in range(pk + 1, K):
            if not row[(c + lg) % K] > thr:
                after = c
                break
        ok = before >= 0 and after < K
        lag[i] = lg
        found[i] = ok
        if ok:
            a1 = min(before + 1, K - 1)
            b1 = max(after - 1, 0)
            xa, xb = row[(before + lg) % K], row[(after + lg) % K]
            xa1, xb1 = row[(a1 + lg) % K], row[(b1 + lg) % K]
            rise[i] = before + (thr - xa) / (xa1 - xa)
            fall[i] = b1 + (xb1 - thr) / (xb1 - xb)
        else:
            rise[i] = before + 0.5
            fall[i] = after - 0.5
    return True


@njit(cache=True)
def record(x, drift, ramp, noise, scale, out):
    """``out = float32(x + drift ramp) + noise * scale`` (float32 noise and scale), row by row.

    ``noise`` may have no rows (no noise)."""
    n, K = x.shape
    with_noise = noise.shape[0] > 0
    for i in range(n):
        d = drift[i]
        for j in range(K):
            v = np.float32(x[i, j] + d * ramp[j])
            if with_noise:
                v = v + noise[i, j] * scale
            out[i, j] = v


@njit(cache=True)
def add_ramp(x, drift, ramp, sign, out):
    """``out = x + sign drift ramp``, rounded to ``out``'s dtype: with sign -1 into float64 the drift
    taken out of each row before its shift, with +1 into float32 put back after it."""
    n, K = x.shape
    for i in range(n):
        d = sign * drift[i]
        for j in range(K):
            out[i, j] = np.float64(x[i, j]) + d * ramp[j]
