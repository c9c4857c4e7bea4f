"""Tyres and drives: what a drive dataset draws, and from which seeds.

A *tyre* keeps its nuisances over all its drives (:class:`TyrePlan`): one wear level, the
tyre-to-tyre stiffness spread, the footprint shape (Unitire factors), the belt damping, the
compound's mu_d / mu_s, and the installed gauge's gain and offset (its car and wheel position:
:mod:`learn.dataset.fleet`). A *drive* (:class:`DrivePlan`) is a window of a standard driving
cycle chosen by a driving style (:class:`DriverStyle`: the cycles it drives, a speed scale, a
smooth random perturbation, a top speed), with one pressure (cold or warm) and
piecewise-constant road friction; the wheel is sampled once per ``1 / revolution_rate_Hz``
while it turns faster than ``min_speed_kmh``.

Seeds: tyre ``j``'s values are row ``j`` of draws from ``SeedSequence(seed, (2, ...))`` (the
same for any number of tyres); drive ``d`` draws from ``SeedSequence(seed, (3, d))``, whatever
shard makes it. ``docs/dataset.md`` ("Drive datasets") gives the defaults and their reasoning.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, check_keys, integer, number, value_range
from .cycles import CYCLES, cycle_speed_kmh
from .sampling import STIFFNESS, check_unitire, wear_levels

__all__ = ["TyrePlan", "DrivePlan", "DriverStyle", "TYRE_RANGES", "PRESSURE_STATES"]

#: Per-tyre continuous ranges of the drive layout's ``sampling`` section.
TYRE_RANGES = ("mu_d_over_mu_s", "unitire_n", "unitire_lambda", "unitire_skew", "zeta")
_TYRE_LIMITS = {"mu_d_over_mu_s": (0, 1, True), "unitire_n": (0.5, 20, False),
                "unitire_lambda": (-1, 10, True), "unitire_skew": (-0.3, 0.3, False), "zeta": (0, 1, False)}
PRESSURE_STATES = ("cold", "warm")


@dataclass(frozen=True)
class TyrePlan:
    """Per-tyre draws (``sampling`` and ``tyres`` sections of ``conf/generate_drives.yaml``).

    Attributes
    ----------
    wear_levels_mm : tuple of float
        Discrete wear levels [mm]; each tyre has one.
    ranges : dict
        ``name -> (min, max)`` of :data:`TYRE_RANGES`, drawn uniformly per tyre.
    stiffness_variation_pct : dict
        ``field -> p`` [%]: the tyre's value times U[1 - p/100, 1 + p/100], per tyre.
    drives_per_tyre : int
        Drives made with each tyre [-]; drive ``d`` uses tyre ``d // drives_per_tyre``.
    """

    wear_levels_mm: tuple
    ranges: dict
    stiffness_variation_pct: dict
    drives_per_tyre: int

    @classmethod
    def from_config(cls, sampling, tyres, tire, where: str = "sampling") -> TyrePlan:
        check_keys(sampling, where, {"wear_levels_mm", "stiffness_variation_pct", *TYRE_RANGES})
        levels = wear_levels(sampling["wear_levels_mm"], f"{where}.wear_levels_mm", tire)
        ranges = {}
        for key in TYRE_RANGES:
            lo, hi, lo_open = _TYRE_LIMITS[key]
            ranges[key] = value_range(sampling[key], f"{where}.{key}", lo, hi, low_open=lo_open)
        check_unitire(ranges, where)
        var = sampling["stiffness_variation_pct"]
        check_keys(var, f"{where}.stiffness_variation_pct", set(STIFFNESS.values()))
        variation = {k: number(var[c], f"{where}.stiffness_variation_pct.{c}", 0, 50, high_open=True)
                     for k, c in STIFFNESS.items()}
        check_keys(tyres, "tyres", {"drives_per_tyre"})
        per = integer(tyres["drives_per_tyre"], "tyres.drives_per_tyre", 1, 1 << 20)
        return cls(levels, ranges, variation, per)

    def n_tyres(self, n_drives: int) -> int:
        """Tyres needed for ``n_drives`` drives [-]."""
        return -(-n_drives // self.drives_per_tyre)

    def table(self, tire, sensor, seed: int, n_tyres: int) -> dict:
        """Per-tyre columns (length ``n_tyres``): ids, wear, stiffness, footprint, gauge errors.

        Wear levels are dealt in blocks of one tyre per level (each block a seeded
        permutation), so counts per level differ by at most one and the first tyres' levels do
        not depend on how many tyres there are.
        """
        from scipy.special import ndtri  # scipy: imported where a drive layout needs it, not by the traces' workers

        L = len(self.wear_levels_mm)
        blocks = -(-n_tyres // L)
        level = np.concatenate([
            np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2, 1, b))).permutation(L)
            for b in range(blocks)])[:n_tyres]
        u = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2, 0))).random(
            (n_tyres, len(TYRE_RANGES) + len(STIFFNESS) + 2))
        levels = np.asarray(self.wear_levels_mm)
        out = {"tyre_id": np.arange(n_tyres, dtype=np.int64), "wear_level": level,
               "wear_mm": levels[level], "tread_depth_mm": np.round(tire.l * 1e3 - levels[level], 9)}
        for i, key in enumerate(TYRE_RANGES):
            lo, hi = self.ranges[key]
            out[key] = lo + u[:, i] * (hi - lo)
        for i, (field, column) in enumerate(STIFFNESS.items(), start=len(TYRE_RANGES)):
            p = self.stiffness_variation_pct[field] / 100.0
            out[column] = getattr(tire, field) * (1.0 + p * (2.0 * u[:, i] - 1.0))
        z = ndtri(np.clip(u[:, -2:], 1e-12, 1 - 1e-12))  # standard normal, one row per tyre
        out["sensor_gain"], offset = sensor.gain_offset(z[:, 0], z[:, 1])
        out["sensor_offset_ue"] = offset * 1e6
        return out


@dataclass(frozen=True)
class DriverStyle:
    """A driving style: the cycles it drives and how it varies them (one per drive, by weight).

    Attributes
    ----------
    name : str
        Label (``driving_style``).
    weight : float
        Probability of the style (normalised over the styles).
    cycles : tuple of (name, weight)
        Its driving cycles (:mod:`learn.dataset.cycles`) and their probabilities (normalised).
    speed_scale : (float, float)
        Range of the driver's speed factor per drive [-].
    perturbation_pct_rms, perturbation_time_s : float
        RMS [%] and time scale [s] (Gaussian kernel sigma) of the smooth relative perturbation.
    max_speed_kmh : float or None
        The driver's top speed [km/h]: faster samples are capped (None: no cap).
    """

    name: str
    weight: float
    cycles: tuple
    speed_scale: tuple
    perturbation_pct_rms: float
    perturbation_time_s: float
    max_speed_kmh: float | None = None

    @classmethod
    def from_config(cls, name, weight, cycles, drive, where: str) -> DriverStyle:
        names, weights = list(cycles["names"] or []), list(cycles["weights"] or [])
        if not names or len(names) != len(weights):
            raise ConfigError(f"{where}.names and {where}.weights must be non-empty lists of equal length, "
                              f"got {len(names)} name(s) and {len(weights)} weight(s)")
        for n in names:
            if n not in CYCLES:
                raise ConfigError(f"{where}.names: unknown cycle {n!r}; valid: {', '.join(CYCLES)}")
        w = [number(x, f"{where}.weights[{i}]", 0) for i, x in enumerate(weights)]
        if sum(w) <= 0:
            raise ConfigError(f"{where}.weights: at least one weight must be > 0")
        d = "drive" if where == "cycle" else where.rsplit(".", 1)[0]
        top = drive.get("max_speed_kmh")
        return cls(name, weight, tuple(zip(names, (x / sum(w) for x in w))),
                   value_range(drive["speed_scale"], f"{d}.speed_scale", 0.5, 1.5),
                   number(drive["perturbation_pct_rms"], f"{d}.perturbation_pct_rms", 0, 30),
                   number(drive["perturbation_time_s"], f"{d}.perturbation_time_s", 1, 600),
                   None if top is None else number(top, f"{d}.max_speed_kmh", 10, 400))


@dataclass(frozen=True)
class DrivePlan:
    """Per-drive draws and the revolutions of each drive (``cycle``, ``drive``, ``road``, ``pressure``,
    and the fleet's ``styles``).

    Attributes
    ----------
    styles : tuple of DriverStyle
        The drivers (one drawn per drive); without fleet styles, one style made of the ``cycle``
        section and the ``drive`` section's speed scale and perturbation.
    constant_speed_kmh : float
        Speed of the ``constant`` cycle [km/h].
    duration_s : float
        Length of a drive [s].
    revolution_rate_Hz : float
        Revolutions recorded per second [Hz].
    min_speed_kmh : float
        No revolution is recorded below this speed [km/h] (a standing wheel makes none).
    section_length_m, mu_s : (float, float)
        Ranges of the road sections' lengths [m] and static friction [-].
    cold_kPa, warm_rise_pct : (float, float)
        Ranges of the cold inflation pressure [kPa] and of the warm rise over it [%].
    warm_fraction : float
        Probability that a drive is made warm [-].
    """

    styles: tuple
    constant_speed_kmh: float
    duration_s: float
    revolution_rate_Hz: float
    min_speed_kmh: float
    section_length_m: tuple
    mu_s: tuple
    cold_kPa: tuple
    warm_rise_pct: tuple
    warm_fraction: float

    @classmethod
    def from_config(cls, cycle, drive, road, pressure, styles=None) -> DrivePlan:
        check_keys(cycle, "cycle", {"names", "weights", "constant_speed_kmh"})
        const = number(cycle["constant_speed_kmh"], "cycle.constant_speed_kmh", 0, 250, low_open=True)
        check_keys(drive, "drive", {"duration_s", "revolution_rate_Hz", "min_speed_kmh", "speed_scale",
                                    "perturbation_pct_rms", "perturbation_time_s"}, {"max_speed_kmh"})
        check_keys(road, "road", {"section_length_m", "mu_s"})
        check_keys(pressure, "pressure", {"cold_kPa", "warm_rise_pct", "warm_fraction"})
        if styles:
            drawn = []
            for name, st in styles.items():
                where = f"fleet.styles.{name}"
                check_keys(st, where, {"weight", "cycles", "speed_scale", "perturbation_pct_rms",
                                       "perturbation_time_s"}, {"max_speed_kmh"})
                check_keys(st["cycles"], f"{where}.cycles", {"names", "weights"})
                drawn.append(DriverStyle.from_config(name, number(st["weight"], f"{where}.weight", 0), st["cycles"],
                                                     st, f"{where}.cycles"))
            total = sum(s.weight for s in drawn)
            if total <= 0:
                raise ConfigError("fleet.styles: at least one style weight must be > 0")
            drawn = tuple(dataclasses.replace(s, weight=s.weight / total) for s in drawn)
        else:
            drawn = (DriverStyle.from_config("default", 1.0, cycle, drive, "cycle"),)
        min_speed = number(drive["min_speed_kmh"], "drive.min_speed_kmh", 0, 100, low_open=True)
        for s in drawn:  # a top speed at or below the recording threshold records nothing
            if s.max_speed_kmh is not None and s.max_speed_kmh <= min_speed:
                key = f"fleet.styles.{s.name}.max_speed_kmh" if styles else "drive.max_speed_kmh"
                raise ConfigError(f"{key} = {s.max_speed_kmh:g} km/h must be above drive.min_speed_kmh = "
                                  f"{min_speed:g} km/h (no revolution is recorded below it)")
        plan = cls(
            styles=drawn, constant_speed_kmh=const,
            duration_s=number(drive["duration_s"], "drive.duration_s", 1, 86400),
            revolution_rate_Hz=number(drive["revolution_rate_Hz"], "drive.revolution_rate_Hz", 0, 100,
                                      low_open=True),
            min_speed_kmh=min_speed,
            section_length_m=value_range(road["section_length_m"], "road.section_length_m", 10, 1e6),
            mu_s=value_range(road["mu_s"], "road.mu_s", 0, 3, low_open=True),
            cold_kPa=value_range(pressure["cold_kPa"], "pressure.cold_kPa", 50, 1000),
            warm_rise_pct=value_range(pressure["warm_rise_pct"], "pressure.warm_rise_pct", 0, 50),
            warm_fraction=number(pressure["warm_fraction"], "pressure.warm_fraction", 0, 1),
        )
        if plan.max_speed_kmh <= min_speed:
            raise ConfigError(f"drive.min_speed_kmh = {min_speed:g} km/h must be below {plan.max_speed_kmh:.4g} km/h, "
                              "the top speed of any drive (cycle maximum x speed_scale.max x perturbation): "
                              "no revolution would be recorded")
        return plan

    @property
    def cycle_names(self) -> tuple:
        """Every cycle any style drives, in order of first appearance (the ``cycle`` categories)."""
        return tuple(dict.fromkeys(n for s in self.styles for n, _ in s.cycles))

    @property
    def cycles(self) -> tuple:
        """(name, probability of a drive) of each cycle over all styles."""
        p = dict.fromkeys(self.cycle_names, 0.0)
        for s in self.styles:
            for n, w in s.cycles:
                p[n] += s.weight * w
        return tuple(p.items())

    @property
    def n_revolutions(self) -> int:
        """Sampling instants per drive, t = k / revolution_rate_Hz < duration_s [-]."""
        return max(1, math.ceil(self.duration_s * self.revolution_rate_Hz - 1e-9))

    @property
    def max_speed_kmh(self) -> float:
        """Upper bound of any drive's speed [km/h] (cycle maximum x scale x perturbation clip, or the cap)."""
        def top(s):
            v = max(float(cycle_speed_kmh(n, self.constant_speed_kmh).max()) for n, _ in s.cycles)
            v *= s.speed_scale[1] * (1 + 3 * s.perturbation_pct_rms / 100)
            return v if s.max_speed_kmh is None else min(v, s.max_speed_kmh)
        return max(top(s) for s in self.styles)

    def _sizes(self):
        n_1hz = math.ceil(self.duration_s) + 2  # 1 Hz samples covering [0, duration_s]
        margin = math.ceil(4 * max(s.perturbation_time_s for s in self.styles))
        n_sec = math.ceil(self.max_speed_kmh / 3.6 * self.duration_s / self.section_length_m[0]) + 1
        return n_1hz, margin, n_sec

    def draw(self, seed: int, drive_ids) -> tuple[dict, dict]:
        """Per-drive values and per-revolution columns of drives ``drive_ids``.

        Returns
        -------
        drives : dict
            Arrays of length n_drives: ``drive_id``, ``style`` (index into :attr:`styles`),
            ``cycle`` (index into :attr:`cycle_names`), ``cycle_offset_s``, ``speed_scale``,
            ``pressure_kPa``, ``pressure_state`` (index into :data:`PRESSURE_STATES`).
        revolutions : dict
            Arrays of length n (revolutions of all drives, drive by drive, in time order):
            ``drive`` (row in ``drives``), ``revolution`` (k of t = k / rate), ``time_s``,
            ``cycle_time_s``, ``speed_mps``, ``accel_mps2``, ``distance_m``, ``road_section``,
            ``mu_s``.
        """
        ids = np.asarray(drive_ids, dtype=np.int64)
        n_1hz, margin, n_sec = self._sizes()
        style_p = np.cumsum([s.weight for s in self.styles])
        names = self.cycle_names
        rows = {k: [] for k in ("style", "cycle", "offset", "scale", "pressure", "state", "speed", "noise",
                                "sec_len", "sec_mu")}
        for d in ids:
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3, int(d))))
            u = rng.random(7)
            k = int(min(np.searchsorted(style_p, u[6], side="right"), len(style_p) - 1))
            style = self.styles[k]
            probs = np.cumsum([w for _, w in style.cycles])
            c = int(min(np.searchsorted(probs, u[0], side="right"), len(probs) - 1))
            v_cycle = cycle_speed_kmh(style.cycles[c][0], self.constant_speed_kmh)
            offset = int(u[1] * len(v_cycle))
            cold = _uniform(self.cold_kPa, u[5])
            warm = u[3] < self.warm_fraction
            rows["style"].append(k)
            rows["cycle"].append(names.index(style.cycles[c][0]))
            rows["offset"].append(offset)
            rows["scale"].append(_uniform(style.speed_scale, u[2]))
            rows["pressure"].append(cold * (1 + _uniform(self.warm_rise_pct, u[4]) / 100) if warm else cold)
            rows["state"].append(int(warm))
            rows["speed"].append(v_cycle[(offset + np.arange(n_1hz)) % len(v_cycle)] / 3.6)
            rows["sec_len"].append(_uniform(self.section_length_m, rng.random(n_sec)))
            rows["sec_mu"].append(_uniform(self.mu_s, rng.random(n_sec)))
            rows["noise"].append(rng.standard_normal(n_1hz + 2 * margin))
        drives = {"drive_id": ids, "style": np.array(rows["style"], dtype=np.int64),
                  "cycle": np.array(rows["cycle"], dtype=np.int64),
                  "cycle_offset_s": np.array(rows["offset"], dtype=np.int64),
                  "speed_scale": np.array(rows["scale"]), "pressure_kPa": np.array(rows["pressure"]),
                  "pressure_state": np.array(rows["state"], dtype=np.int64)}
        revs = self._revolutions(drives, np.array(rows["speed"]).reshape(len(ids), n_1hz),
                                 np.array(rows["noise"]).reshape(len(ids), -1), margin,
                                 np.array(rows["sec_len"]).reshape(len(ids), n_sec),
                                 np.array(rows["sec_mu"]).reshape(len(ids), n_sec))
        return drives, revs

    def _speed_1hz(self, drives, v_cycle, noise, margin):
        """The drivers' speed samples at 1 Hz [m/s] (n_drives, n_1hz): cycle x scale x (1 + eps),
        eps the style's smooth relative perturbation (clipped at 3 sigma), capped at its top speed."""
        from scipy.signal import fftconvolve

        v = drives["speed_scale"][:, None] * v_cycle
        j = np.arange(-margin, margin + 1)
        for k, s in enumerate(self.styles):
            rows = drives["style"] == k
            sigma = s.perturbation_pct_rms / 100
            if rows.any() and sigma > 0:
                kernel = np.exp(-0.5 * (j / s.perturbation_time_s) ** 2)
                kernel /= np.sqrt(np.sum(kernel**2))  # unit variance of the smoothed white noise
                eps = sigma * fftconvolve(noise[rows], kernel[None, :], mode="valid", axes=1)
                v[rows] *= 1 + np.clip(eps, -3 * sigma, 3 * sigma)
            if rows.any() and s.max_speed_kmh is not None:
                v[rows] = np.minimum(v[rows], s.max_speed_kmh / 3.6)
        return v

    def _revolutions(self, drives, v_cycle, noise, margin, sec_len, sec_mu):
        from scipy.interpolate import PchipInterpolator

        t1 = np.arange(v_cycle.shape[1], dtype=float)
        v = self._speed_1hz(drives, v_cycle, noise, margin)
        profile = PchipInterpolator(t1, v.T, axis=0)  # C1, no overshoot: v >= 0 between samples
        t = np.arange(self.n_revolutions) / self.revolution_rate_Hz
        speed = profile(t).T  # (n_drives, n_rev)
        accel = profile.derivative()(t).T
        distance = profile.antiderivative()(t).T
        keep = speed * 3.6 >= self.min_speed_kmh
        drive, rev = np.nonzero(keep)
        bounds = np.cumsum(sec_len, axis=1)[drive]
        section = np.sum(bounds <= distance[drive, rev][:, None], axis=1)
        length = np.array([len(cycle_speed_kmh(self.cycle_names[c], self.constant_speed_kmh))
                           for c in drives["cycle"]], dtype=np.int64)
        return {
            "drive": drive, "revolution": rev.astype(np.int64), "time_s": t[rev],
            "cycle_time_s": np.mod(drives["cycle_offset_s"][drive] + t[rev], length[drive]),
            "speed_mps": speed[drive, rev], "accel_mps2": accel[drive, rev],
            "distance_m": distance[drive, rev], "road_section": section.astype(np.int64),
            "mu_s": sec_mu[drive, section],
        }


def _uniform(bounds, u):
    return bounds[0] + u * (bounds[1] - bounds[0])
