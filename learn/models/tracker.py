"""Tyre-life tracker: tread depth, wear rate and the odometer at the wear limits, drive by drive.

A per-tyre linear-Gaussian state model, filtered in closed form (numpy: a 5-state Kalman filter is
a few lines and runs torch-free; filterpy has had no release since 2018). After drive k, at x_k [km]:

    s = (d, m, delta, u, beta):  tread depth d [mm]; the tyre's mean wear rate m and the current
    deviation delta from it [mm per 1000 km] (rate r = m + delta); the drive estimator's error
    line of this tyre, u + beta w at wear w (u [mm] when new, beta [mm per mm of wear])

The rate varies slowly around the tyre's own mean (load, route and season change it by some
per cent over thousands of km): delta is an Ornstein-Uhlenbeck process of stationary standard
deviation ``rate_deviation_std_mm_per_1000km`` and correlation length ``rate_correlation_km``,
m is constant, and the depth falls by the integrated rate (exact discretisation:
:func:`learn.models.tracker_model.transition`). A drive's estimate m_k with standard deviation
s_k (the drive estimator, ``learn/models/drive.py``) at wear w_k measures

    m_k = d_k + g(w_k) + u + beta w_k + e_k,   e_k ~ N(0, sigma_e^2 + max(s_k^2 - tau^2, 0))

tau (``tyre_std_mm``; ``fallback_tyre_std_mm`` for drives the fusion answered) is the part of s_k
that no drive length averages away; the drive estimator cannot split it (its fitting tyres have
one drive each) into the tyre's own error (the states u, beta) and a drive-to-drive part sigma_e
(``drive_std_mm``); g is the estimator's bias common to all tyres. The split, g and the prior of
(u, beta) are fitted on calibration tyres of known depth (:meth:`TrackerConfig.calibrated`,
:func:`learn.models.tracker_model.fit_error_model`); w_k is the predicted wear.

**Installation calibration**: a tyre is new at its first drive (depth ``new_depth_mm``, the
model's bristle length tire.l) unless an installed depth is given; with that known depth the first
drives pin u (its standard deviation falls about as sigma_e / sqrt(drives)). beta stays near its
prior (a slope of the error in wear is confounded with the wear rate), so the tracked depth's
interval widens with wear by slope_std x w. Without installation calibration
(``installation=False``) the first depth has a broad prior and u stays at its prior: the tracked
depth keeps the estimator's tyre-level error.

**Monotone depth**: wear never reverses, so the rate is non-negative. After each update the
posterior is truncated to r = m + delta >= 0 (and m >= 0) by moment matching (D. Simon, IET
Control Theory Appl. 4, 1303, 2010). The model's depth path is then non-increasing, and so is
the smoothed path of :meth:`TyreTracker.smooth`; the filtered depth E[d_k | m_1..m_k] may be
revised upwards by a later drive within its interval.

**Forecast**: every depth path is monotone, so the odometer X at a limit d_L has P(X <= x) =
P(d(x) <= d_L); with d(x) ~ N(mu(x), sigma(x)^2) its quantile q solves mu(x) + Phi^-1(q) sigma(x)
= d_L (median and 90 % interval per limit). A limit beyond the drive model's 0-6 mm (6.4 mm) is
forecast by extrapolating the tracked rate, with the rate's uncertainty and future variation.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import UserError
from ..io import write_json
from . import tracker_model as tm
from .tracker_model import N_STATE, RATE, B, D, M, U

__all__ = ["TrackerConfig", "TyreState", "TyreTracker", "TrackerFileError", "Z90", "TRACKER_FORMAT", "limit_columns"]

Z90 = 1.6448536269514722
TRACKER_FORMAT = 1


class TrackerFileError(UserError, ValueError):
    """A tracker or tyre-state file that cannot be used (the message names it and says why)."""


_ERROR_MODEL = ("offset_mean_mm", "offset_std_mm", "slope_mean", "slope_std", "offset_slope_corr", "drive_std_mm",
                "bias_wear_mm", "bias_mm")


@dataclass(frozen=True)
class TrackerConfig:
    """The tracker's settings (``tracker.json``; ``life.tracker`` in ``conf/evaluate.yaml``).

    Attributes
    ----------
    new_depth_mm : float
        Tread depth of a new tyre in the drive model's units (the bristle length tire.l) [mm].
    tyre_std_mm : float
        tau: the drive estimator's tyre-level error, the part of its std that no drive length
        averages away [mm]; s^2 - tau^2 is a drive's per-revolution error variance.
    fallback_tyre_std_mm : float, optional
        tau of the fallback (``fusion``) for the drives it answered (column ``estimator``) [mm].
    limits_wear_mm : tuple of float
        Wear limits [mm]; the first is the replacement limit (the life of the evaluation).
    rate_prior_mm_per_1000km : (float, float)
        Mean and standard deviation of the tyre's mean wear rate m before any drive [mm per 1000 km].
    rate_deviation_std_mm_per_1000km : float
        sig: stationary standard deviation of the rate's deviation from the tyre's mean [mm per 1000 km].
    rate_correlation_km : float
        ell: correlation length of the deviation [km].
    new_depth_std_mm, installed_depth_std_mm, uninstalled_wear_mm, uninstalled_wear_std_mm : float
        Uncertainty of the new and of a given installed depth; the prior of the wear at the first
        drive without installation calibration [mm].
    min_drive_std_mm : float
        Floor of a drive's independent error [mm].
    offset_mean_mm, offset_std_mm, slope_mean, slope_std, offset_slope_corr : float
        The estimator's error line of a tyre, u + beta w: mean and std of u [mm] and of beta
        [mm/mm], their correlation (:func:`~.tracker_model.fit_error_model` on calibration tyres; offset_std_mm
        None: tau, the rest 0: a constant offset).
    drive_std_mm : float
        sigma_e: the drive-to-drive error that longer drives do not average away [mm] (0: all of
        tau is shared by the tyre's drives).
    bias_wear_mm, bias_mm : tuple of float
        The estimator's common bias g(w) at these wears [mm] (linear in between, flat beyond;
        :func:`~.tracker_model.fit_error_model`), subtracted from every estimate; empty: none.
    """

    new_depth_mm: float
    tyre_std_mm: float
    fallback_tyre_std_mm: float | None = None
    limits_wear_mm: tuple = (5.0, 6.4)
    rate_prior_mm_per_1000km: tuple = (0.12, 0.06)
    rate_deviation_std_mm_per_1000km: float = 0.015
    rate_correlation_km: float = 10000.0
    new_depth_std_mm: float = 0.0
    installed_depth_std_mm: float = 0.1
    uninstalled_wear_mm: float = 3.0
    uninstalled_wear_std_mm: float = 3.0
    min_drive_std_mm: float = 0.02
    offset_mean_mm: float = 0.0
    offset_std_mm: float | None = None
    slope_mean: float = 0.0
    slope_std: float = 0.0
    offset_slope_corr: float = 0.0
    drive_std_mm: float = 0.0
    bias_wear_mm: tuple = ()
    bias_mm: tuple = ()

    def __post_init__(self):
        if self.offset_std_mm is None:
            object.__setattr__(self, "offset_std_mm", float(self.tyre_std_mm))
        if self.fallback_tyre_std_mm is None:
            object.__setattr__(self, "fallback_tyre_std_mm", float(self.tyre_std_mm))
        checks = {"new_depth_mm": (0, 100), "tyre_std_mm": (0, 10), "fallback_tyre_std_mm": (0, 10),
                  "rate_deviation_std_mm_per_1000km": (0, 10), "rate_correlation_km": (1, 1e7),
                  "new_depth_std_mm": (0, 10), "installed_depth_std_mm": (0, 10),
                  "uninstalled_wear_mm": (0, 100), "uninstalled_wear_std_mm": (1e-6, 100),
                  "min_drive_std_mm": (1e-6, 10), "offset_mean_mm": (-10, 10), "offset_std_mm": (0, 10),
                  "slope_mean": (-10, 10), "slope_std": (0, 10), "offset_slope_corr": (-1, 1), "drive_std_mm": (0, 10)}
        for key, (lo, hi) in checks.items():
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo <= v <= hi:
                raise ValueError(f"tracker.{key} must lie in [{lo:g}, {hi:g}], got {v!r}")
        limits = tuple(float(w) for w in self.limits_wear_mm)
        if not limits or any(not 0 < w < self.new_depth_mm for w in limits):
            raise ValueError(f"tracker.limits_wear_mm must be wear values in (0, {self.new_depth_mm:g}) mm, "
                             f"got {list(self.limits_wear_mm)}")
        mean, std = (float(v) for v in self.rate_prior_mm_per_1000km)
        if not (0 <= mean <= 10 and 0 < std <= 10):
            raise ValueError(f"tracker.rate_prior_mm_per_1000km must be (mean >= 0, std > 0), got "
                             f"{list(self.rate_prior_mm_per_1000km)}")
        knots, bias = tuple(float(x) for x in self.bias_wear_mm), tuple(float(x) for x in self.bias_mm)
        if len(knots) != len(bias) or np.any(np.diff(knots) <= 0) or any(abs(b) > 10 for b in bias):
            raise ValueError("tracker.bias_wear_mm must be increasing wears with one tracker.bias_mm "
                             "(|b| <= 10 mm) each")
        object.__setattr__(self, "bias_wear_mm", knots)
        object.__setattr__(self, "bias_mm", bias)
        object.__setattr__(self, "limits_wear_mm", limits)
        object.__setattr__(self, "rate_prior_mm_per_1000km", (mean, std))

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def taus(self, drives: pd.DataFrame) -> np.ndarray:
        """tau [mm] of each drive: the fallback's where it answered (column ``estimator``)."""
        tau = np.full(len(drives), float(self.tyre_std_mm))
        if "estimator" in drives:
            tau[drives["estimator"].astype(str).to_numpy() == "fusion"] = self.fallback_tyre_std_mm
        return tau

    def calibrated(self, est: pd.DataFrame, true_depth_mm) -> TrackerConfig:
        """This config with the error model fitted (:func:`~.tracker_model.fit_error_model`) on the drives ``est``
        (``tyre_id``, ``tread_depth_mm``, ``tread_depth_std_mm``) of calibration tyres whose true
        depth per drive is ``true_depth_mm``; returns the new config (``n_tyres`` / ``n_drives``
        used are in :attr:`calibration` of the result's dict form)."""
        true_depth_mm = np.asarray(true_depth_mm, float)
        error = est["tread_depth_mm"].to_numpy(float) - true_depth_mm
        fit = tm.fit_error_model(error, self.new_depth_mm - true_depth_mm, est["tyre_id"].to_numpy(),
                                 est["tread_depth_std_mm"].to_numpy(float), self.taus(est))
        return TrackerConfig(**{**asdict(self), **{k: fit[k] for k in _ERROR_MODEL}})


def limit_columns(wear_mm: float) -> tuple[str, str, str]:
    """Output columns of the forecast odometer at a wear limit: median, 5 % and 95 % quantiles [km]."""
    w = f"{wear_mm:g}"
    return (f"odometer_at_wear_{w}mm_km", f"odometer_at_wear_{w}mm_lo_km", f"odometer_at_wear_{w}mm_hi_km")


@dataclass
class TyreState:
    """A tyre's filter state after its last drive (saved and resumed as JSON)."""

    tyre_id: str
    odometer_km: float
    mean: np.ndarray
    cov: np.ndarray
    n_drives: int = 0
    installation: bool = True
    first_odometer_km: float = 0.0
    history: list = field(default_factory=list)  # (odometer_km, mean, cov) of each drive, for smoothing
    last_drive_id: str | None = None  # the drive of odometer_km: a resumed run refuses it a second time

    def to_dict(self) -> dict:
        return {"tyre_id": self.tyre_id, "odometer_km": self.odometer_km, "mean": self.mean.tolist(),
                "cov": self.cov.tolist(), "n_drives": self.n_drives, "installation": self.installation,
                "first_odometer_km": self.first_odometer_km, "last_drive_id": self.last_drive_id,
                "history": [[x, m.tolist(), c.tolist()] for x, m, c in self.history]}

    @classmethod
    def from_dict(cls, d: dict) -> TyreState:
        return cls(str(d["tyre_id"]), float(d["odometer_km"]), np.asarray(d["mean"], float),
                   np.asarray(d["cov"], float), int(d["n_drives"]), bool(d["installation"]),
                   float(d.get("first_odometer_km", 0.0)),
                   [(float(x), np.asarray(m, float), np.asarray(c, float)) for x, m, c in d.get("history", [])],
                   d.get("last_drive_id"))


class TyreTracker:
    """The filter of the module doc for any number of tyres (one :class:`TyreState` each).

    Parameters
    ----------
    config : TrackerConfig
    """

    def __init__(self, config: TrackerConfig):
        self.config = config
        self.ell = config.rate_correlation_km / 1000.0             # [1000 km]
        self.sig2 = config.rate_deviation_std_mm_per_1000km ** 2

    # ---------------------------------------------------------------------------- one tyre

    def start(self, tyre_id, odometer_km: float, installation: bool = True,
              installed_depth_mm: float | None = None) -> TyreState:
        """The prior at a tyre's first drive: new (or ``installed_depth_mm``) with installation
        calibration, a broad depth prior without; offset N(0, tau^2); rate prior truncated to >= 0."""
        c = self.config
        if not installation:
            d, sd = c.new_depth_mm - c.uninstalled_wear_mm, c.uninstalled_wear_std_mm
        elif installed_depth_mm is not None and np.isfinite(installed_depth_mm):
            d, sd = float(installed_depth_mm), c.installed_depth_std_mm
        else:
            d, sd = c.new_depth_mm, c.new_depth_std_mm
        r, sr = c.rate_prior_mm_per_1000km
        mean = np.array([d, r, 0.0, c.offset_mean_mm, c.slope_mean])
        cov = np.diag([sd**2, sr**2, self.sig2, c.offset_std_mm**2, c.slope_std**2])
        cov[U, B] = cov[B, U] = c.offset_slope_corr * c.offset_std_mm * c.slope_std
        mean, cov = tm.truncate_rate(mean, cov)
        return TyreState(str(tyre_id), float(odometer_km), mean, cov, 0, bool(installation), float(odometer_km))

    def step(self, state: TyreState, odometer_km: float, estimate_mm: float, std_mm: float,
             keep_history: bool = False, tyre_std_mm: float | None = None) -> TyreState:
        """Predict to the drive's odometer, update with its estimate (mean, std [mm]; tau of the
        estimator that answered, default ``tyre_std_mm``), truncate."""
        delta = (float(odometer_km) - state.odometer_km) / 1000.0
        if delta < 0:
            raise ValueError(f"tyre {state.tyre_id}: odometer_km {odometer_km:g} is before its last drive "
                             f"({state.odometer_km:g} km); drives must come in odometer order")
        F, Q = tm.transition(delta, self.ell, self.sig2)
        mean, cov = F @ state.mean, F @ state.cov @ F.T + Q
        c = self.config
        tau = c.tyre_std_mm if tyre_std_mm is None else float(tyre_std_mm)
        r = max(max(float(std_mm) ** 2 - tau**2, 0.0) + c.drive_std_mm**2, c.min_drive_std_mm**2)
        wear = c.new_depth_mm - mean[D]  # the predicted wear
        h = tm.measurement_row(wear)
        s = float(h @ cov @ h) + r
        gain = cov @ h / s
        bias = float(tm.bias_at(wear, c.bias_wear_mm, c.bias_mm))
        mean = mean + gain * (float(estimate_mm) - bias - float(h @ mean))
        ikh = np.eye(N_STATE) - np.outer(gain, h)
        cov = ikh @ cov @ ikh.T + r * np.outer(gain, gain)  # Joseph form: symmetric, positive
        mean, cov = tm.truncate_rate(mean, cov)
        history = state.history + [(float(odometer_km), mean, cov)] if keep_history else state.history
        return TyreState(state.tyre_id, float(odometer_km), mean, cov, state.n_drives + 1, state.installation,
                         state.first_odometer_km, history)

    # ------------------------------------------------------------------------ many drives

    def track(self, drives: pd.DataFrame, states: dict | None = None, installation: bool = True,
              keep_history: bool = False) -> tuple[pd.DataFrame, dict]:
        """Filter the drives of any number of tyres; return one row per drive and the states.

        Parameters
        ----------
        drives : DataFrame
            ``tyre_id``, ``drive_id``, ``odometer_km`` and the drive estimator's
            ``tread_depth_mm`` and ``tread_depth_std_mm`` [mm]; optional ``installed_depth_mm``
            (a tyre's first drive) and ``estimator`` (who answered: its tau); in odometer order per tyre.
        states : dict, optional
            ``{tyre_id (str): TyreState}`` to resume from (:meth:`load_states`); tyres without a
            state start new at their first drive. Not modified.
        installation : bool
            Installation calibration (the known depth at the first drive); False: a broad prior.

        Returns
        -------
        (frame, states)
            The rows of :meth:`rows` in input order, and the states after each tyre's last drive.
        """
        missing = [c for c in ("tyre_id", "drive_id", "odometer_km", "tread_depth_mm", "tread_depth_std_mm")
                   if c not in drives]
        if missing:
            raise ValueError(f"tracker input lacks column(s) {missing}")
        states = dict(states or {})
        order = np.lexsort((drives["odometer_km"].to_numpy(), drives["tyre_id"].astype(str).to_numpy()))
        tyre = drives["tyre_id"].astype(str).to_numpy()
        odo = drives["odometer_km"].to_numpy(float)
        est, sd, tau = (drives["tread_depth_mm"].to_numpy(float), drives["tread_depth_std_mm"].to_numpy(float),
                        self.config.taus(drives))
        installed = (drives["installed_depth_mm"].to_numpy(float) if "installed_depth_mm" in drives
                     else np.full(len(drives), np.nan))
        means, covs = np.empty((len(drives), N_STATE)), np.empty((len(drives), N_STATE, N_STATE))
        for i in order:
            st = states.get(tyre[i])
            if st is None:
                st = self.start(tyre[i], odo[i], installation, installed[i])
            st = self.step(st, odo[i], est[i], sd[i], keep_history, tau[i])
            states[tyre[i]] = st
            means[i], covs[i] = st.mean, st.cov
        out = self.rows(means, covs, odo)
        out.insert(0, "drive_id", drives["drive_id"].to_numpy())
        out.insert(0, "tyre_id", drives["tyre_id"].to_numpy())
        out.insert(2, "odometer_km", odo)
        return out, states

    def rows(self, means: np.ndarray, covs: np.ndarray, odometer_km) -> pd.DataFrame:
        """Per posterior: depth and its 90 % interval, wear rate, offset, and per limit the
        forecast odometer (median, 5 %, 95 %) [km]."""
        c = self.config
        sd = np.sqrt(np.maximum(covs[:, D, D], 0.0))
        wear = np.maximum(c.new_depth_mm - means[:, D], 0.0)
        off = np.zeros((len(means), N_STATE))  # the estimator's current error u + beta w
        off[:, U], off[:, B] = 1.0, wear
        out = {"tread_depth_mm": means[:, D], "tread_depth_lo_mm": means[:, D] - Z90 * sd,
               "tread_depth_hi_mm": means[:, D] + Z90 * sd, "tread_depth_std_mm": sd,
               "wear_rate_mm_per_1000km": means @ RATE,
               "wear_rate_std_mm_per_1000km": np.sqrt(np.maximum(np.einsum("i,nij,j->n", RATE, covs, RATE), 0)),
               "mean_wear_rate_mm_per_1000km": means[:, M],
               "offset_mm": np.einsum("ni,ni->n", off, means),
               "offset_std_mm": np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", off, covs, off), 0.0))}
        for w in c.limits_wear_mm:
            at = tm.forecast_odometer(means, covs, odometer_km, c.new_depth_mm - w, self.ell, self.sig2,
                                      (0.0, -Z90, Z90))
            out.update(zip(limit_columns(w), at, strict=True))
        return pd.DataFrame(out)

    def smooth(self, state: TyreState) -> pd.DataFrame:
        """Rauch-Tung-Striebel smoothing of a tyre's history (``keep_history=True``): per drive, given
        all its drives, ``odometer_km``, ``tread_depth_mm``, ``tread_depth_std_mm`` and
        ``wear_rate_mm_per_1000km`` (:func:`learn.models.tracker_model.rts_smooth`: non-increasing)."""
        if not state.history:
            raise ValueError(f"tyre {state.tyre_id}: no history kept (track(..., keep_history=True))")
        return pd.DataFrame(tm.rts_smooth(state.history, self.ell, self.sig2))

    # ---------------------------------------------------------------------------- files

    def save(self, path, **extra) -> Path:
        """Write the tracker's settings (``tracker.json``) with ``extra`` entries (its source, metrics)."""
        return write_json(Path(path), {**extra, "format": TRACKER_FORMAT, "kind": "tyre_tracker",
                                       **self.config.as_dict()})

    @classmethod
    def load(cls, path) -> TyreTracker:
        """Read ``tracker.json``; :class:`TrackerFileError` naming the file when it is not one."""
        try:
            blob = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise TrackerFileError(f"tracker={str(path)!r} cannot be read as a tracker file ({err})") from None
        if not isinstance(blob, dict) or blob.get("kind") != "tyre_tracker" or blob.get("format") != TRACKER_FORMAT:
            raise TrackerFileError(f"tracker={str(path)!r} is not a tracker.json (format {TRACKER_FORMAT})")
        keys = set(TrackerConfig.__dataclass_fields__)
        try:
            return cls(TrackerConfig(**{k: v for k, v in blob.items() if k in keys}))
        except (TypeError, ValueError) as err:
            raise TrackerFileError(f"tracker={str(path)!r}: {err}") from None

    @staticmethod
    def save_states(states: dict, path) -> Path:
        """Write tyre states (``{tyre_id: TyreState}``) as JSON, to resume later."""
        return write_json(Path(path), {"format": TRACKER_FORMAT, "kind": "tyre_states",
                                       "tyres": [s.to_dict() for s in states.values()]})

    @staticmethod
    def load_states(path) -> dict:
        """Read the states written by :meth:`save_states`; :class:`TrackerFileError` when it is not one."""
        try:
            blob = json.loads(Path(path).read_text())
            if blob.get("kind") != "tyre_states":
                raise TrackerFileError(f"state_in={str(path)!r} is not a tyre-state file (a state_out of predict.py)")
            return {str(d["tyre_id"]): TyreState.from_dict(d) for d in blob["tyres"]}
        except TrackerFileError:
            raise
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError, KeyError, TypeError,
                ValueError) as err:
            raise TrackerFileError(f"state_in={str(path)!r} cannot be read as tyre states ({err})") from None
