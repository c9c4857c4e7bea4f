"""Sampling plan: which operating points, tyres and wear levels a dataset covers.

One row per trace. Wear takes discrete levels (default 0 to 6 mm every 0.5 mm, the paper's
range) so that whole levels can be held out. Everything else is continuous and drawn from one
scrambled Sobol' sequence (:class:`scipy.stats.qmc.Sobol`) that runs through the whole dataset:
trace ``i`` is point ``i`` of the sequence, whatever shard or worker computes it. A shard of
2^m traces starting at a multiple of 2^m is then itself a balanced (t, m, s)-net, so every shard
covers the whole design space evenly. ``design: random`` uses independent uniforms instead.

Every drawn value is returned as a label column; :data:`LABEL_UNITS` lists them with units.
``docs/dataset.md`` gives the defaults and their reasoning.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from physics import TireParameters, simulate_batch
from physics.contact import unitire_coefficients

from ..config import ConfigError, check_keys, number, value_range

__all__ = ["SamplingPlan", "LABEL_UNITS", "physics_inputs", "wear_levels", "check_unitire", "corner_failure",
           "STIFFNESS"]

#: Order of the design dimensions; fixed, so that a dataset never depends on dict order.
DIMENSIONS = (
    "wear", "load_N", "pressure_kPa", "speed_kmh", "regime", "slip_ratio", "mu_s",
    "mu_d_over_mu_s", "unitire_n", "unitire_lambda", "unitire_skew", "zeta",
    "k_w", "k_v", "E", "k_x", "footprint_centre_ratio", "E_tread", "G_t",
)
#: Tyre-to-tyre stiffness variation: TireParameters field -> config key and label column (the
#: tyre config's unit-suffixed name, :data:`learn.dataset.schema.TIRE_KEYS`).
STIFFNESS = {"k_w": "k_w_N_m2", "k_v": "k_v_N_m2", "E": "E_Pa", "k_x": "k_x_N_m2", "E_tread": "E_tread_Pa",
             "G_t": "G_t_Pa"}
REGIMES = ("cruising", "accelerating", "braking")
#: Closest wear levels [mm] and most levels: the manifest keys levels by 6 significant digits.
MIN_WEAR_SPACING_MM = 1e-3
MAX_WEAR_LEVELS = 1000
_RANGES = ("load_N", "pressure_kPa", "speed_kmh", "mu_s", "mu_d_over_mu_s", "unitire_n",
           "unitire_lambda", "unitire_skew", "zeta", "footprint_centre_ratio")

#: Label columns drawn by the plan, with their units.
LABEL_UNITS = {
    "trace_id": "index of the trace in the dataset [-]",
    "wear_level": "index into the plan's wear levels [-]",
    "wear_mm": "tread wear [mm]",
    "tread_depth_mm": "remaining tread thickness l - wear [mm]",
    "load_N": "vertical wheel load [N]",
    "pressure_kPa": "inflation pressure [kPa]",
    "speed_kmh": "forward speed [km/h]",
    "slip_ratio": "longitudinal slip ratio, > 0 driving, < 0 braking [-]",
    "regime": "slip regime the trace was drawn from (cruising/accelerating/braking)",
    "mu_s": "static friction coefficient [-]",
    "mu_d": "sliding friction coefficient [-]",
    "unitire_n": "Unitire uniformity factor [-]",
    "unitire_lambda": "Unitire concave-convex factor [-]",
    "unitire_skew": "Unitire skew Delta/a [-]",
    "zeta": "modal damping ratio [-]",
    "k_w_N_m2": "radial foundation stiffness [N/m^2]",
    "k_v_N_m2": "tangential foundation stiffness [N/m^2]",
    "E_Pa": "ring Young's modulus [Pa]",
    "k_x_N_m2": "tread longitudinal stiffness of the new tread [N/m^2]",
    "E_tread_Pa": "tread compression modulus [Pa]",
    "G_t_Pa": "tread block shear modulus [Pa]",
    "footprint_centre_ratio": "centre line load of the prescribed load-dependent footprint over p0 b [-]",
}


@dataclass(frozen=True)
class SamplingPlan:
    """Validated sampling plan; build it with :meth:`from_config`.

    Attributes
    ----------
    design : {'sobol', 'random'}
        Scrambled Sobol' sequence over the dataset, or independent uniforms per shard.
    wear_levels_mm : tuple of float
        Discrete wear levels [mm], ascending, each below the new tread thickness.
    ranges : dict
        ``name -> (min, max)`` for load [N], pressure [kPa], speed [km/h], friction mu_s [-],
        mu_d / mu_s [-], Unitire factors [-], damping ratio [-] and the prescribed footprint's
        centre ratio c0 [-]; each drawn uniformly.
    regimes : tuple of (name, weight, min, max)
        Slip-ratio regimes [-]: a trace picks a regime with probability weight / sum(weights)
        and then a slip ratio uniformly in [min, max].
    stiffness_variation_pct : dict
        ``field -> p``: the field is the tyre's value times a uniform factor in [1 - p/100,
        1 + p/100] (tyre-to-tyre variation) [%].
    """

    design: str
    wear_levels_mm: tuple
    ranges: dict
    regimes: tuple
    stiffness_variation_pct: dict

    @classmethod
    def from_config(cls, cfg, tire: TireParameters, where: str = "sampling") -> SamplingPlan:
        """Check a ``sampling`` config section against ``tire`` and build the plan.

        Raises
        ------
        ConfigError
            Naming the first bad key: unknown keys, min > max, a wear level at or above the
            tread thickness, a slip ratio outside (-1, 1), Unitire factors that allow negative
            pressure, or a load / pressure corner whose contact exceeds the model's limit.
        """
        check_keys(cfg, where, {"design", "wear_levels_mm", "slip_ratio",
                                "stiffness_variation_pct", *_RANGES})
        design = cfg["design"]
        if design not in ("sobol", "random"):
            raise ConfigError(f"{where}.design must be 'sobol' or 'random', got {design!r}")
        levels = wear_levels(cfg["wear_levels_mm"], f"{where}.wear_levels_mm", tire)
        limits = {
            "load_N": (0, math.inf, True), "pressure_kPa": (0, math.inf, True),
            "speed_kmh": (0, 400, False), "mu_s": (0, 5, True), "mu_d_over_mu_s": (0, 1, True),
            "unitire_n": (0.5, 20, False), "unitire_lambda": (-1, 10, True),
            "unitire_skew": (-0.3, 0.3, False), "zeta": (0, 1, False),
            "footprint_centre_ratio": (0.5, 2.0, False),
        }
        ranges = {}
        for key in _RANGES:
            lo, hi, lo_open = limits[key]
            ranges[key] = value_range(cfg[key], f"{where}.{key}", lo, hi, low_open=lo_open)
        regimes = _regimes(cfg["slip_ratio"], f"{where}.slip_ratio")
        var = cfg["stiffness_variation_pct"]
        check_keys(var, f"{where}.stiffness_variation_pct", set(STIFFNESS.values()))
        variation = {k: number(var[c], f"{where}.stiffness_variation_pct.{c}", 0, 50, high_open=True)
                     for k, c in STIFFNESS.items()}
        plan = cls(design, levels, ranges, regimes, variation)
        check_unitire(plan.ranges, where)
        plan._check_contact(tire, where)
        return plan

    @property
    def n_dimensions(self) -> int:
        """Number of design dimensions (columns of the unit hypercube) [-]."""
        return len(DIMENSIONS)

    def unit_points(self, seed: int, start: int, n: int, shard: int) -> np.ndarray:
        """Design points ``start .. start + n - 1`` in the unit hypercube, shape (n, d).

        ``sobol``: points of one scrambled sequence seeded by ``seed`` (identical for any
        shard layout of the same traces). ``random``: uniforms from (seed, shard).
        """
        if self.design == "sobol":
            from scipy.stats import qmc  # scipy.stats: ~1 s of import, only where points are drawn

            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
            engine = qmc.Sobol(self.n_dimensions, scramble=True, seed=rng)
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*balance properties.*")
                if start:
                    engine.fast_forward(start)
                return engine.random(n)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, shard)))
        return rng.random((n, self.n_dimensions))

    def draw(self, tire: TireParameters, seed: int, start: int, n: int, shard: int, points=None) -> dict:
        """Label columns (name -> array of length n) for traces ``start .. start + n - 1``.

        ``points``: their :meth:`unit_points` when the caller has drawn them already."""
        points = self.unit_points(seed, start, n, shard) if points is None else points
        u = dict(zip(DIMENSIONS, np.asarray(points).T, strict=True))
        levels = np.asarray(self.wear_levels_mm)
        level = np.minimum((u["wear"] * len(levels)).astype(np.int64), len(levels) - 1)
        out = {"trace_id": np.arange(start, start + n, dtype=np.int64), "wear_level": level,
               "wear_mm": levels[level], "tread_depth_mm": np.round(tire.l * 1e3 - levels[level], 9)}
        for key in ("load_N", "pressure_kPa", "speed_kmh"):
            out[key] = self._uniform(key, u[key])
        weights = np.array([w for _, w, _, _ in self.regimes])
        edges = np.cumsum(weights) / weights.sum()
        regime = np.minimum(np.searchsorted(edges, u["regime"], side="right"), len(weights) - 1)
        lo = np.array([r[2] for r in self.regimes])[regime]
        hi = np.array([r[3] for r in self.regimes])[regime]
        out["slip_ratio"] = lo + u["slip_ratio"] * (hi - lo)
        out["regime"] = np.array([r[0] for r in self.regimes], dtype=object)[regime]
        out["mu_s"] = self._uniform("mu_s", u["mu_s"])
        out["mu_d"] = out["mu_s"] * self._uniform("mu_d_over_mu_s", u["mu_d_over_mu_s"])
        for key in ("unitire_n", "unitire_lambda", "unitire_skew", "zeta", "footprint_centre_ratio"):
            out[key] = self._uniform(key, u[key])
        for field, column in STIFFNESS.items():
            p = self.stiffness_variation_pct[field] / 100.0
            out[column] = getattr(tire, field) * (1.0 + p * (2.0 * u[field] - 1.0))
        return out

    def _uniform(self, key, u):
        lo, hi = self.ranges[key]
        return lo + u * (hi - lo)

    def _check_contact(self, tire, where):
        """Simulate the hardest corners so that no shard fails later: the highest load at the lowest
        pressure on the softest tyre, with the extreme slip ratios of both signs (and 0), both ends of the
        speed, friction and wear ranges (a solve that does not converge raises RuntimeError)."""
        soft = {f: getattr(tire, f) * (1 - self.stiffness_variation_pct[f] / 100) for f in ("k_w", "E")}
        drawn = [r for r in self.regimes if r[1] > 0]
        slips = (min(r[2] for r in drawn), 0.0, max(r[3] for r in drawn))
        r = self.ranges

        def solve(wear_m):
            slip, speed, mu_s, ratio, wear = (g.ravel() for g in np.meshgrid(
                slips, r["speed_kmh"], r["mu_s"], r["mu_d_over_mu_s"], wear_m, indexing="ij"))
            simulate_batch(tire, r["load_N"][1], r["pressure_kPa"][0] * 1e3, speed / 3.6, slip, wear,
                           n_angles=2 * tire.n_modes + 2, mu_s=mu_s, mu_d=mu_s * ratio, **soft)

        failure = corner_failure(solve, self.wear_levels_mm, f"{where}.wear_levels_mm", tire)
        if failure:
            raise ConfigError(
                f"{where}.load_N.max = {r['load_N'][1]:g} N is too high for {where}.pressure_kPa.min = "
                f"{r['pressure_kPa'][0]:g} kPa (slip ratios {slips[0]:g} to {slips[2]:g}): {failure}")


def corner_failure(solve, wear_levels_mm, wear_key: str, tire: TireParameters) -> str | None:
    """None if ``solve(wear_m)`` runs at the shallowest and the deepest wear level, else the first line
    of its error, naming the deepest level when a new tread solves (the wear's share of the failure)."""
    try:
        solve(np.array([wear_levels_mm[0], wear_levels_mm[-1]]) * 1e-3)
        return None
    except (ValueError, RuntimeError) as err:  # RuntimeError: the contact solve does not converge
        failure = str(err).splitlines()[0]
    try:
        solve(np.zeros(1))
    except (ValueError, RuntimeError):
        return failure
    left_mm = tire.l * 1e3 - wear_levels_mm[-1]
    return (f"{failure}, at the deepest wear level {wear_levels_mm[-1]:g} mm of {wear_key} ({left_mm:.3g} mm of "
            f"tread left; a new tread solves): lower that level, or the load")


def check_unitire(ranges: dict, where: str) -> None:
    """|B| <= 1 over the whole (n, lambda, skew) box of ``ranges``, else the pressure turns negative.

    With the load-dependent footprint ``unitire_n`` is the flattest uniformity n_max and the law
    moves n between 1 and it, so the box starts at n = 1.
    """
    n_lo, n_hi = ranges["unitire_n"]
    grid = [np.linspace(min(1.0, n_lo), n_hi, 9), np.linspace(*ranges["unitire_lambda"], 9),
            np.linspace(*ranges["unitire_skew"], 9)]
    n, lam, skew = np.meshgrid(*grid, indexing="ij")
    _, B = unitire_coefficients(n, lam, skew)
    if np.max(np.abs(B)) > 1.0:
        raise ConfigError(
            f"{where}.unitire_skew range {ranges['unitire_skew']} is too wide for "
            f"{where}.unitire_n {ranges['unitire_n']} and {where}.unitire_lambda "
            f"{ranges['unitire_lambda']}: the Unitire pressure would turn negative "
            f"(|B| = {np.max(np.abs(B)):.3g} > 1); keep |skew| below about 0.15"
        )


def wear_levels(cfg, key: str, tire: TireParameters) -> tuple:
    """Check a ``wear_levels_mm`` section ({min, max, step} or ``values``); the levels [mm], ascending."""
    check_keys(cfg, key, {"min", "max", "step"}, {"values"})
    l_mm = tire.l * 1e3
    if cfg.get("values") is not None:
        values = cfg["values"]
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"{key}.values must be a non-empty list of wear levels [mm] or null")
        levels = [number(v, f"{key}.values[{i}]", 0) for i, v in enumerate(values)]
        if len(set(levels)) != len(levels):
            raise ConfigError(f"{key}.values must not repeat a level, got {levels}")
        levels = sorted(levels)
        if len(levels) > MAX_WEAR_LEVELS:
            raise ConfigError(f"{key}.values: {len(levels)} levels, at most {MAX_WEAR_LEVELS}")
        gaps = np.diff(levels)
        if len(gaps) and gaps.min() < MIN_WEAR_SPACING_MM - 1e-9:
            i = int(np.argmin(gaps))
            raise ConfigError(f"{key}.values: levels {levels[i]!r} and {levels[i + 1]!r} mm are closer than "
                              f"{MIN_WEAR_SPACING_MM:g} mm (the manifest and the splits tell levels apart to that)")
    else:
        lo, hi = value_range({"min": cfg["min"], "max": cfg["max"]}, key, 0)
        step = number(cfg["step"], f"{key}.step", 0, low_open=True)
        count = int(math.floor((hi - lo) / step + 1e-9)) + 1
        if (count > 1 and step < MIN_WEAR_SPACING_MM - 1e-9) or count > MAX_WEAR_LEVELS:
            raise ConfigError(f"{key}.step = {step:g} mm gives {count} levels from {lo:g} to {hi:g} mm: the step must "
                              f"be >= {MIN_WEAR_SPACING_MM:g} mm and give at most {MAX_WEAR_LEVELS} levels")
        levels = [round(lo + i * step, 9) for i in range(count)]
    if levels[-1] >= l_mm:
        which = f"{key}.values" if cfg.get("values") is not None else f"{key}.max"
        raise ConfigError(
            f"{which}: wear level {levels[-1]:g} mm must be below the new tread thickness "
            f"tire.l_m = {l_mm:g} mm"
        )
    return tuple(levels)


def _regimes(cfg, key):
    check_keys(cfg, key, set(REGIMES))
    regimes = []
    for name in REGIMES:
        section = cfg[name]
        check_keys(section, f"{key}.{name}", {"weight", "min", "max"})
        weight = number(section["weight"], f"{key}.{name}.weight", 0)
        lo, hi = value_range({"min": section["min"], "max": section["max"]}, f"{key}.{name}",
                             -1, 1, low_open=True, high_open=True)
        regimes.append((name, weight, lo, hi))
    if sum(r[1] for r in regimes) <= 0:
        raise ConfigError(f"{key}: at least one regime weight must be > 0")
    return tuple(regimes)


def physics_inputs(labels: dict) -> dict:
    """Keyword arguments of :func:`physics.simulate_batch` (SI) from drawn label columns."""
    out = {
        "load_N": labels["load_N"], "pressure_Pa": labels["pressure_kPa"] * 1e3,
        "speed_mps": labels["speed_kmh"] / 3.6, "slip_ratio": labels["slip_ratio"],
        "wear_m": labels["wear_mm"] * 1e-3,
    }
    for key in ("mu_s", "mu_d", "unitire_n", "unitire_lambda", "unitire_skew", "zeta"):
        out[key] = labels[key]
    if "footprint_centre_ratio" in labels:  # drawn per trace (not in the drive layout: the tyre's value)
        out["footprint_centre_ratio"] = labels["footprint_centre_ratio"]
    for field, column in STIFFNESS.items():
        out[field] = labels[column]
    return out
