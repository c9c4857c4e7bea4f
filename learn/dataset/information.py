"""How much tread-depth information a drive carries: the Cramér-Rao bound with shared nuisances.

The measured trace of revolution i is (sensor model, :mod:`learn.dataset.sensor`)

    m_i(phi) = (1 + g) eps_i(phi + delta_i) + o + d_i ((phi + pi) / (2 pi) - 1/2) + noise,

where eps_i is the physics (:func:`physics.simulate_batch`) at that revolution's operating
point. The unknowns split in two:

- **shared by the drive** (one tyre, one installed gauge): the wear, the tyre-to-tyre
  stiffnesses k_w, k_v, E, k_x, the footprint shape (Unitire n, lambda, skew), the gauge gain g
  and offset o. Their priors are the dataset's spreads (uniform ranges as standard deviations);
  the wear has none;
- **per revolution**: load, slip ratio (both unknown to the estimator, weak priors), drift d_i
  and an angle shift delta_i of the reference (prior: below).

The reference follows the sensor's ``trigger``. ``contact``: eps_i is centred on the contact
centre and delta_i is the trigger jitter (prior: its RMS). ``passage``: the stored trace is the
revolution advanced to its detected passage, so eps_i is the physics *referenced at its own
passage* (:func:`learn.dataset.passage.passage_angle` and an exact shift, applied to every
simulated trace before the finite differences: the passage moves with every parameter, and that
information is gone), the jitter is taken out by the trigger, and delta_i is the detector's own
error from the white noise (prior: :func:`learn.dataset.passage.timing_noise`, about 0.003 deg
at 5 microstrain), treated as independent of the noise that stays in the trace.

With white noise of standard deviation sigma, revolution i contributes the Fisher matrix
J_i = D_i^T D_i / sigma^2 of the derivatives D_i of m_i (finite differences of the physics,
analytic for the sensor terms). Its per-revolution unknowns are eliminated by the Schur
complement, the contributions add over the drive, and the bound on the wear is
sqrt((J^-1)_{wear, wear}). Linearised at the true parameters: a bound on unbiased estimators.
"""

from __future__ import annotations

import math

import numpy as np

from physics import TireParameters, simulate_batch

from .passage import passage_angle, shift, timing_noise
from .sampling import STIFFNESS, physics_inputs

__all__ = ["SHARED", "drive_bound", "dataset_priors", "dataset_drive_bound"]

_UE = 1e-6
#: Shared unknowns with physics finite-difference steps (relative for stiffnesses) [own units].
_PHYS_SHARED = {"wear_m": 5e-5, "k_w": 0.01, "k_v": 0.01, "E": 0.01, "k_x": 0.01,
                "unitire_n": 0.02, "unitire_lambda": 0.01, "unitire_skew": 0.005}
SHARED = (*_PHYS_SHARED, "gain", "offset")
_PHYS_LOCAL = {"load_N": 10.0, "slip_ratio": 2e-4}


def _strain(tire, kw, n_angles, load_grid, trigger):
    """Clean traces [-] on the stored reference: the contact centre, or each one's own passage."""
    x = simulate_batch(tire, n_angles=n_angles, load_grid=load_grid, **kw).strain
    return shift(x, passage_angle(x)[0]) if trigger == "passage" else x


def _perturbed(tire, inputs, name, step, n_angles, load_grid, trigger):
    """Central difference of the strain in ``name``: per relative change for a stiffness [-],
    else per unit of the input."""
    kw = dict(inputs)
    delta = inputs[name] * step if name in STIFFNESS else step
    kw[name] = inputs[name] + delta
    plus = _strain(tire, kw, n_angles, load_grid, trigger)
    kw[name] = inputs[name] - delta
    minus = _strain(tire, kw, n_angles, load_grid, trigger)
    return (plus - minus) / (2 * step)


def drive_bound(tire: TireParameters, labels: dict, *, noise_ue: float, prior_sd: dict,
                drift_ue: float, jitter_deg: float, n_angles: int = 1024, load_grid: int = 8192,
                weight: float = 1.0, trigger: str = "contact") -> float:
    """Cramér-Rao bound [mm] on the wear of one drive from the label columns of its traces.

    Parameters
    ----------
    labels : dict of arrays
        One entry per revolution: the physics inputs (``physics_inputs`` columns) and
        ``sensor_gain``.
    noise_ue, drift_ue, jitter_deg : float
        White noise [microstrain], drift RMS [microstrain], trigger jitter RMS [deg] (used with
        ``trigger="contact"``).
    prior_sd : dict
        Prior standard deviation of each shared nuisance of :data:`SHARED` except the wear, in
        its own unit (stiffnesses relative [-], gain [-], offset [microstrain]).
    load_grid : int
        Contact-load grid of the derivatives; finer than the dataset's so that the finite
        differences across the adhesion/sliding transition have converged.
    weight : float
        Information multiplier: each given revolution stands for ``weight`` revolutions (a
        subsample of the drive).
    trigger : str
        The sensor's ``trigger`` (module doc): ``passage`` or ``contact``.
    """
    inputs = physics_inputs(labels)
    inputs["wear_m"] = np.asarray(inputs["wear_m"], float)
    base = _strain(tire, inputs, n_angles, load_grid, trigger)
    n, K = base.shape
    gain = np.asarray(labels.get("sensor_gain", np.ones(n)), float)[:, None]
    phi = -math.pi + 2 * math.pi * np.arange(K) / K
    padded = np.concatenate([base[:, -1:], base, base[:, :1]], axis=1)  # periodic
    d_phi = np.gradient(padded, axis=1)[:, 1:-1] / (2 * math.pi / K)
    shared = [gain * _perturbed(tire, inputs, name, step, n_angles, load_grid, trigger)
              for name, step in _PHYS_SHARED.items()]
    shared += [base, np.full((n, K), _UE)]  # gain, offset [per microstrain]
    local = [gain * _perturbed(tire, inputs, name, step, n_angles, load_grid, trigger)
             for name, step in _PHYS_LOCAL.items()]
    local += [np.broadcast_to(((phi + math.pi) / (2 * math.pi) - 0.5) * _UE, (n, K)),  # drift [per ue]
              gain * d_phi * math.radians(1.0)]                                      # shift [per deg]
    G = np.stack(shared, axis=2)      # (n, K, p)
    Lc = np.stack(local, axis=2)      # (n, K, q)
    s2 = (noise_ue * _UE) ** 2
    A = np.einsum("nkp,nkr->npr", G, G) / s2
    B = np.einsum("nkp,nkq->npq", G, Lc) / s2
    C = np.einsum("nkq,nkr->nqr", Lc, Lc) / s2
    load = np.asarray(labels["load_N"], float)
    shift_deg = (np.degrees(timing_noise(gain * base, noise_ue * _UE)) if trigger == "passage"
                 else np.full(n, jitter_deg))
    local_sd = np.stack([0.2 * load, np.full(n, 0.05), np.full(n, max(drift_ue, 1e-6)),
                         np.maximum(np.nan_to_num(shift_deg), 1e-6)], axis=1)
    C = C + np.einsum("nq,qr->nqr", 1.0 / local_sd**2, np.eye(local_sd.shape[1]))
    J = weight * (A - np.einsum("npq,nqr,nsr->nps", B, np.linalg.inv(C), B)).sum(0)
    for j, name in enumerate(SHARED):
        if name != "wear_m":
            J[j, j] += 1.0 / prior_sd[name] ** 2
    return float(math.sqrt(np.linalg.inv(J)[0, 0]) * 1e3)


def dataset_priors(manifest: dict) -> dict:
    """Prior standard deviations of :data:`SHARED` and the sensor settings from a manifest's config:
    a uniform range [a, b] has the standard deviation (b - a) / sqrt(12)."""
    cfg = manifest["config"]
    sampling, sensor = cfg["sampling"], cfg["sensor"]
    sq12 = math.sqrt(12.0)
    prior = {field: 2 * sampling["stiffness_variation_pct"][col] / 100 / sq12 for field, col in STIFFNESS.items()}
    for key in ("unitire_n", "unitire_lambda", "unitire_skew"):
        prior[key] = max((sampling[key]["max"] - sampling[key]["min"]) / sq12, 1e-9)
    prior["gain"] = max(sensor["gain_error_pct_rms"] / 100, 1e-9)
    prior["offset"] = max(sensor["offset_ue_rms"], 1e-9)
    return {"prior_sd": prior, "noise_ue": sensor["noise_ue_rms"], "drift_ue": sensor["drift_ue_rms"],
            "jitter_deg": sensor["trigger_jitter_deg_rms"],
            "trigger": sensor.get("trigger", "contact")}  # (datasets before the key: contact)


def dataset_drive_bound(ds, rows, *, max_traces: int = 60, load_grid: int = 8192) -> float:
    """:func:`drive_bound` [mm] of the drive made of dataset rows ``rows`` (a subsample of at most
    ``max_traces`` revolutions, evenly spread in time, each standing for its share)."""
    rows = np.asarray(rows)
    stride = max(1, int(math.ceil(len(rows) / max_traces)))
    sub = rows[::stride]
    labels = {c: ds.labels[c].to_numpy()[sub] for c in ds.labels.columns}
    tire = TireParameters(**ds.manifest["tire_parameters"])
    return drive_bound(tire, labels, n_angles=int(ds.manifest["n_angles"]), load_grid=load_grid,
                       weight=len(rows) / len(sub), **dataset_priors(ds.manifest))
