"""Detections against the truth of a stream: precision, recall and the timing error of the passages.

A detection matches the nearest true passage within a quarter of that revolution's period, each at
most once. The true passage is the stream's reference (``reference_time_s`` of its revolution
labels: phi = 0 of the dataset's recorded revolutions, the detected passage under
``sensor.trigger=passage``), or another column (``passage_time_s``: the contact centre). Recall counts the true
passages that are sought and can be seen: those of revolutions no longer than ``max_period_s``
(the front end's plausible periods) whose contact pulse (+-20 deg around the passage) is not hit
by a packet loss (those are ``lost_to_dropouts``). The timing error is the offset of a timed
detection (both threshold crossings seen) from its true passage, in degrees of wheel rotation
(360 x offset / period).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["match_passages", "PULSE_HALF_WIDTH"]

#: Half-width of the contact pulse for the visibility of a passage [fraction of a revolution].
PULSE_HALF_WIDTH = 20.0 / 360.0


def match_passages(detected_s, truth: pd.DataFrame, events: pd.DataFrame | None, sample_rate_Hz: float,
                   timed=None, max_period_s: float = 1.5, reference: str | None = None) -> dict:
    """Match detected passage times [s] with one stream's true revolutions (``truth``) and losses (``events``).

    ``timed`` (bool per detection, default all) selects the detections of the timing error;
    ``reference`` names the truth's column of the true passages (default: ``reference_time_s``,
    else ``passage_time_s`` for streams made before that column).

    Returns ``n_true``, ``n_visible``, ``lost_to_dropouts``, ``n_detected``, ``n_matched``, ``n_recalled``,
    ``precision``, ``recall``, ``timing_error_deg_rms``, ``timing_bias_deg``, the matched
    ``errors_deg`` (array) and ``detection_error_deg`` (per detection, in the order given; NaN if
    unmatched or untimed).
    """
    det = np.asarray(detected_s, float)
    timed = np.ones(len(det), bool) if timed is None else np.asarray(timed, bool)
    order = np.argsort(det)
    det, timed = det[order], timed[order]
    per_detection = np.full(len(det), np.nan)
    if reference is None:
        reference = "reference_time_s" if "reference_time_s" in truth else "passage_time_s"
    t = truth[reference].to_numpy(float)
    period = (truth["end_time_s"] - truth["start_time_s"]).to_numpy(float)
    period = np.where(np.isfinite(period), period, 2 * np.pi / truth["omega_rad_s"].to_numpy(float))
    ok = np.isfinite(t)
    t, period = t[ok], period[ok]
    visible = np.ones(len(t), bool)
    if events is not None and len(events):
        loss = events[events["kind"] == "dropout"]
        a = loss["sample"].to_numpy() / sample_rate_Hz
        b = (loss["sample"] + loss["n_samples"]).to_numpy() / sample_rate_Hz
        lo, hi = t - PULSE_HALF_WIDTH * period, t + PULSE_HALF_WIDTH * period
        by_start = np.argsort(a)
        a, b = a[by_start], b[by_start]
        hit = np.searchsorted(a, hi, side="left") - np.searchsorted(b, lo, side="right")
        visible = hit <= 0
    n_lost = int((~visible).sum())
    visible &= period <= max_period_s
    matched_true = np.zeros(len(t), bool)
    used = np.zeros(len(det), bool)
    errors = np.full(len(t), np.nan)
    if len(det) and len(t):
        j = np.clip(np.searchsorted(det, t), 1, len(det) - 1) if len(det) > 1 else np.zeros(len(t), int)
        cand = np.stack([j - 1, j]) if len(det) > 1 else np.stack([j, j])
        dist = np.abs(det[cand] - t)
        best = cand[np.argmin(dist, axis=0), np.arange(len(t))]
        off = det[best] - t
        close = np.abs(off) <= 0.25 * period
        for i in np.flatnonzero(close)[np.argsort(np.abs(off[close]))]:  # each detection at most once
            if not used[best[i]]:
                used[best[i]], matched_true[i] = True, True
                if timed[best[i]]:
                    errors[i] = per_detection[best[i]] = 360.0 * off[i] / period[i]
    n_vis = int(visible.sum())
    err = errors[np.isfinite(errors)]
    return {"n_true": int(len(t)), "n_visible": n_vis, "lost_to_dropouts": n_lost,
            "n_detected": int(len(det)), "n_matched": int(used.sum()),
            "n_recalled": int((matched_true & visible).sum()),
            "precision": float(used.sum() / len(det)) if len(det) else float("nan"),
            "recall": float((matched_true & visible).sum() / n_vis) if n_vis else float("nan"),
            "timing_error_deg_rms": float(np.sqrt(np.mean(err**2))) if err.size else float("nan"),
            "timing_bias_deg": float(err.mean()) if err.size else float("nan"), "errors_deg": err,
            "detection_error_deg": per_detection[np.argsort(order)]}
