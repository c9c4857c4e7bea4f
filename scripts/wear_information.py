"""How much tread-depth information one trace carries: the Cramér-Rao bound against slip ratio.

    python scripts/wear_information.py [--out runs/information] [--noise-ue 5] [--tire paper_exact]
                                       [--grid-check 65536]

For an operating point the liner trace is linearised (central finite differences of
``physics.simulate_batch``) in the unknowns: wear, load, slip ratio, and the nuisances of the
default dataset with Gaussian priors of the same spread as its uniform ranges (friction,
footprint factors, damping, tyre-to-tyre stiffness including the tread moduli E_tread and G_t,
gauge gain, offset, drift and the angle reference). The reference is the dataset's
``sensor.trigger``: ``passage`` (default) references every simulated trace at its own detected
passage before the finite differences (the passage moves with every parameter), and the
remaining shift is the detector's error from the noise (:func:`learn.dataset.passage.timing_noise`,
~0.003 deg), the jitter being taken out by the trigger; ``contact`` keeps the contact-centred
traces with the jitter as the shift. With white gauge noise the Fisher information gives the
lowest standard deviation any unbiased estimator of the wear can reach from that one trace. With
the paper's slip-only brush (``--tire paper_exact``) a trace near free rolling says little about
the tread (wear acts only through the bristle moment l * tau, Eq. 57, and tau vanishes with the
slip); in the default model the tread depth also sets the tread layer's radial stiffness, the
free-rolling shear and k_x(l) (docs/physics.md, Secs. 5.4, 6, 11).

The finite differences cross the stick-to-slip transition of the brush and the contact edges;
the default model places both between grid points, so the bound converges with the load grid
except near kappa = +0.003 (docs/physics.md, Sec. 11: 11 % between 4096 and 8192 points there,
at most 5 % elsewhere). The derivatives use a 4096-point grid; ``--grid-check N`` recomputes the
first case on an N-point load grid and reports the largest relative change (written to the JSON
as ``grid_check``).
Writes ``wear_information.png`` and ``wear_information.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from physics import PAPER_205_55R16, PAPER_EXACT, simulate_batch  # noqa: E402

SQ12 = np.sqrt(12.0)


def dataset_priors(overrides=()) -> tuple[dict, dict]:
    """Priors of the default dataset, read from its configs (conf/generate.yaml and groups).

    Returns ``(priors, sensor)``: ``priors`` maps each nuisance to (nominal value, standard
    deviation): a uniform range [a, b] of ``sampling`` to ((a + b) / 2, (b - a) / sqrt(12)), a
    stiffness spread of p % to the tyre's value and 2 p / 100 / sqrt(12) of it. ``sensor`` holds
    the gauge's noise, gain error, offset, drift and jitter RMS and its trigger. (With the load-dependent
    footprint unitire_n is the law's flattest uniformity and unitire_lambda its offset.)
    """
    from omegaconf import OmegaConf

    from learn.dataset.generate import compose_config
    from learn.dataset.sampling import STIFFNESS
    from physics import tire_from_config

    cfg = OmegaConf.to_container(compose_config(list(overrides)), resolve=True)
    sampling, sensor = cfg["sampling"], cfg["sensor"]
    tire = tire_from_config({k: v for k, v in cfg["tire"].items() if v is not None})
    priors = {k: ((sampling[k]["min"] + sampling[k]["max"]) / 2, (sampling[k]["max"] - sampling[k]["min"]) / SQ12)
              for k in ("mu_s", "unitire_n", "unitire_lambda", "unitire_skew", "zeta", "footprint_centre_ratio")
              if k in sampling}
    for field, column in STIFFNESS.items():
        value = getattr(tire, field)
        priors[field] = (value, value * 2 * sampling["stiffness_variation_pct"][column] / 100 / SQ12)
    return priors, {"noise_ue": sensor["noise_ue_rms"], "gain_pct": sensor["gain_error_pct_rms"],
                    "offset_ue": sensor["offset_ue_rms"], "drift_ue": sensor["drift_ue_rms"],
                    "jitter_deg": sensor["trigger_jitter_deg_rms"], "trigger": sensor.get("trigger", "passage")}


#: Nuisance priors and gauge settings of the default dataset (not a copy: read from conf/).
PRIORS, SENSOR = dataset_priors()
#: Central-difference half steps of the estimated quantities (wear [m], load [N], slip [-]) and
#: of the nuisances (in prior standard deviations). Large enough that the fixed point's
#: tolerance (about 1e-9 strain) stays far below the strain changes they cause.
STEPS = {"wear_m": 1e-4, "load_N": 5.0, "slip_ratio": 2e-4}
NUISANCE_STEP_SD = 0.05
#: Load grid of the finite differences [points per revolution]: twice the simulation default
#: (``--grid-check``: within 5 % of 8192 points except near kappa = +0.003, 11 %).
LOAD_GRID = 4096
SLIPS = [-0.08, -0.05, -0.03, -0.02, -0.01, -0.005, -0.003, -0.002, -0.001, -0.0005,
         0.0, 0.0005, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03, 0.04]


def wear_bound(slip_ratio, *, load_N=4500.0, pressure_Pa=2.4e5, speed_mps=70 / 3.6, wear_m=0.003,
               noise_ue=SENSOR["noise_ue"], gain_pct=SENSOR["gain_pct"], offset_ue=SENSOR["offset_ue"],
               drift_ue=SENSOR["drift_ue"], jitter_deg=SENSOR["jitter_deg"], trigger=SENSOR["trigger"],
               nuisances=True, params=PAPER_205_55R16, load_grid=LOAD_GRID):
    """Cramér-Rao bounds (wear [mm], load [N]) for one trace at one operating point."""
    from learn.dataset.passage import passage_angle, shift, timing_noise

    nominal = {"load_N": load_N, "slip_ratio": slip_ratio, "wear_m": wear_m, **{k: v for k, (v, _) in PRIORS.items()}}
    steps = dict(STEPS)
    if nuisances:
        steps.update({k: NUISANCE_STEP_SD * sd for k, (_, sd) in PRIORS.items()})
    rows = [dict(nominal)]
    for name, step in steps.items():
        for sign in (1.0, -1.0):
            rows.append({**nominal, name: nominal[name] + sign * step})
    cols = {k: np.array([r[k] for r in rows]) for k in nominal}
    kw = {k: cols[k] for k in PRIORS}
    kw["mu_d"] = 0.8 * kw["mu_s"]
    traces = simulate_batch(params, cols["load_N"], pressure_Pa, speed_mps, cols["slip_ratio"], cols["wear_m"],
                            load_grid=load_grid, **kw).strain
    if trigger == "passage":  # every trace on its own passage; the shift left: the detector's noise error
        traces = shift(traces, passage_angle(traces)[0])
        jitter_deg = float(np.degrees(timing_noise(traces[:1], noise_ue * 1e-6)[0]))
    base = traces[0]
    K = base.size
    scale = {"wear_m": 1e-3}  # per mm
    J_cols, prior_sd = [], []
    for i, name in enumerate(steps):
        d = (traces[1 + 2 * i] - traces[2 + 2 * i]) / (2 * steps[name])
        J_cols.append(d * scale.get(name, 1.0))
        prior_sd.append(PRIORS[name][1] if name in PRIORS else None)  # estimated quantities: no prior
    n = np.fft.rfftfreq(K, 1.0 / K)
    phi = -np.pi + 2 * np.pi * np.arange(K) / K
    sensor = [(base, gain_pct / 100), (np.ones(K), offset_ue * 1e-6), (phi / (2 * np.pi), drift_ue * 1e-6),
              (np.fft.irfft(1j * n * np.fft.rfft(base), K), np.radians(jitter_deg))]
    for col, sd in sensor:
        if sd > 0:
            J_cols.append(col)
            prior_sd.append(sd)
    J = np.stack(J_cols, axis=1)
    fisher = J.T @ J / (noise_ue * 1e-6) ** 2
    for i, sd in enumerate(prior_sd):
        if sd:
            fisher[i, i] += 1.0 / sd**2
    cov = np.linalg.inv(fisher)
    return float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))


CASES = {
    "default data": {},
    "no tyre or footprint spread": {"nuisances": False},
    "ideal gauge (0.5 ue noise only)": {"noise_ue": 0.5, "gain_pct": 0, "offset_ue": 0, "drift_ue": 0,
                                        "jitter_deg": 0, "trigger": "contact", "nuisances": False},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/information")
    ap.add_argument("--noise-ue", type=float, default=SENSOR["noise_ue"],
                    help="white gauge noise [microstrain RMS] (default: conf/sensor/default.yaml)")
    ap.add_argument("--tire", choices=("default", "paper_exact"), default="default",
                    help="the default model or the paper's (fixed footprint, slip-only brush)")
    ap.add_argument("--grid-check", type=int, default=0, metavar="N",
                    help="also compute the first case on an N-point load grid (0: skip)")
    args = ap.parse_args()
    params = PAPER_EXACT if args.tire == "paper_exact" else PAPER_205_55R16
    slips = np.array(SLIPS)
    table = {}
    for name, kw in CASES.items():
        kw = dict(kw)
        noise = kw.pop("noise_ue", args.noise_ue)
        table[name] = [wear_bound(s, noise_ue=noise, params=params, **kw) for s in slips]
    result = {"tire": args.tire, "slip_ratio": slips.tolist(),
              "wear_std_mm": {k: [r[0] for r in v] for k, v in table.items()},
              "load_std_N": {k: [r[1] for r in v] for k, v in table.items()}}
    if args.grid_check:
        fine = [wear_bound(s, noise_ue=args.noise_ue, params=params, load_grid=args.grid_check)[0] for s in slips]
        coarse = np.array(result["wear_std_mm"]["default data"])
        result["grid_check"] = {"load_grid": [LOAD_GRID, args.grid_check], "wear_std_mm_fine": fine,
                                "max_rel_diff": float(np.max(np.abs(coarse - fine) / np.array(fine)))}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, rows in table.items():
        ax.semilogy(slips, [r[0] for r in rows], "o-", label=name)
    ax.axhline(0.3, color="k", ls="--", lw=0.8, label="0.3 mm")
    ax.set_xlabel("slip ratio [-] (> 0 driving, 0 free rolling)")
    ax.set_ylabel("lowest wear std from one trace [mm]")
    ax.set_title(f"Cramér-Rao bound of the wear, 4.5 kN, 240 kPa, 70 km/h ({args.tire})")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "wear_information.png", dpi=120)
    (out / "wear_information.json").write_text(json.dumps(result, indent=2))
    print(f"{'slip ratio':>10} " + " ".join(f"{k[:24]:>26}" for k in table))
    for i, s in enumerate(slips):
        print(f"{s:10.4f} " + " ".join(f"{table[k][i][0]:23.3f} mm" for k in table))
    if args.grid_check:
        g = result["grid_check"]
        print(f"\nload grid {LOAD_GRID} vs {args.grid_check}: largest relative change of the bound "
              f"{g['max_rel_diff']:.3f}")
    print(f"\nfigure and table in {out}")


if __name__ == "__main__":
    main()
