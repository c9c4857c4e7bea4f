"""How much tread-depth information one trace carries: the Cramér-Rao bound against slip ratio.

    python scripts/wear_information.py [--out runs/information] [--noise-ue 5]

For an operating point the liner trace is linearised (finite differences of
``physics.simulate_batch``) in the unknowns: wear, load, slip ratio, and the nuisances of the
default dataset with Gaussian priors of the same spread as its uniform ranges (friction,
Unitire shape factors, damping, tyre-to-tyre stiffness, gauge gain, offset, drift and trigger
jitter). With white gauge noise the Fisher information gives the lowest standard deviation any
unbiased estimator of the wear can reach from that one trace. It shows why traces near free
rolling cannot be read for wear (the bristle moment l * tau vanishes with the longitudinal
stress, Eq. 57), and what a per-trace estimator can at best achieve on the default data.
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

from physics import PAPER_205_55R16, simulate_batch  # noqa: E402

SQ12 = np.sqrt(12.0)
#: Nuisance parameters: nominal value and prior standard deviation (uniform ranges of
#: conf/sampling/default.yaml turned into their standard deviation).
PRIORS = {
    "mu_s": (0.9, 0.4 / SQ12), "unitire_n": (2.25, 1.5 / SQ12), "unitire_lambda": (0.15, 0.3 / SQ12),
    "unitire_skew": (0.05, 0.1 / SQ12), "zeta": (0.045, 0.03 / SQ12),
    "k_w": (9.5e5, 9.5e5 * 0.1 / SQ12), "k_v": (2.1e5, 2.1e5 * 0.1 / SQ12),
    "E": (6.0e8, 6.0e8 * 0.1 / SQ12), "k_x": (9.0e6, 9.0e6 * 0.2 / SQ12),
}


def wear_bound(slip_ratio, *, load_N=4500.0, pressure_Pa=2.4e5, speed_mps=70 / 3.6, wear_m=0.003,
               noise_ue=5.0, gain_pct=1.0, offset_ue=20.0, drift_ue=2.0, jitter_deg=0.2,
               nuisances=True, params=PAPER_205_55R16):
    """Cramér-Rao bounds (wear [mm], load [N]) for one trace at one operating point."""
    nominal = {k: v for k, (v, _) in PRIORS.items()}

    def trace(**change):
        kw = {**nominal, **{k: v for k, v in change.items() if k in PRIORS}}
        kw["mu_d"] = 0.8 * kw["mu_s"]
        return simulate_batch(params, change.get("load_N", load_N), pressure_Pa, speed_mps,
                              change.get("slip_ratio", slip_ratio), change.get("wear_m", wear_m), **kw).strain[0]

    base = trace()
    K = base.size
    cols, prior_sd = [], []
    for name, step, scale in (("wear_m", 1e-4, 1e-3), ("load_N", 5.0, 1.0), ("slip_ratio", 1e-4, 1.0)):
        value = {"wear_m": wear_m, "load_N": load_N, "slip_ratio": slip_ratio}[name]
        cols.append((trace(**{name: value + step}) - base) / step * scale)
        prior_sd.append(None)  # what is being estimated has no prior
    if nuisances:
        for name, (value, sd) in PRIORS.items():
            cols.append((trace(**{name: value + 0.01 * sd}) - base) / (0.01 * sd))
            prior_sd.append(sd)
    n = np.fft.rfftfreq(K, 1.0 / K)
    phi = -np.pi + 2 * np.pi * np.arange(K) / K
    sensor = [(base, gain_pct / 100), (np.ones(K), offset_ue * 1e-6), (phi / (2 * np.pi), drift_ue * 1e-6),
              (np.fft.irfft(1j * n * np.fft.rfft(base), K), np.radians(jitter_deg))]
    for col, sd in sensor:
        if sd > 0:
            cols.append(col)
            prior_sd.append(sd)
    J = np.stack(cols, axis=1)
    fisher = J.T @ J / (noise_ue * 1e-6) ** 2
    for i, sd in enumerate(prior_sd):
        if sd:
            fisher[i, i] += 1.0 / sd**2
    cov = np.linalg.inv(fisher)
    return float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/information")
    ap.add_argument("--noise-ue", type=float, default=5.0, help="white gauge noise [microstrain RMS]")
    args = ap.parse_args()
    slips = np.array([-0.08, -0.05, -0.03, -0.02, -0.01, -0.005, -0.003, -0.002, -0.001, -0.0005,
                      0.0005, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03, 0.04])
    cases = {
        "default data": {},
        "no tyre or footprint spread": {"nuisances": False},
        "ideal gauge (0.5 ue noise only)": {"noise_ue": 0.5, "gain_pct": 0, "offset_ue": 0, "drift_ue": 0,
                                            "jitter_deg": 0, "nuisances": False},
    }
    table = {name: [wear_bound(s, noise_ue=kw.pop("noise_ue", args.noise_ue), **kw) for s in slips]
             for name, kw in ((k, dict(v)) for k, v in cases.items())}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, rows in table.items():
        ax.semilogy(slips, [r[0] for r in rows], "o-", label=name)
    ax.axhline(0.3, color="k", ls="--", lw=0.8, label="0.3 mm")
    ax.set_xlabel("slip ratio [-] (> 0 driving)")
    ax.set_ylabel("lowest wear std from one trace [mm]")
    ax.set_title("Cramér-Rao bound of the wear, 4.5 kN, 240 kPa, 70 km/h")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "wear_information.png", dpi=120)
    result = {"slip_ratio": slips.tolist(),
              "wear_std_mm": {k: [r[0] for r in v] for k, v in table.items()},
              "load_std_N": {k: [r[1] for r in v] for k, v in table.items()}}
    (out / "wear_information.json").write_text(json.dumps(result, indent=2))
    print(f"{'slip ratio':>10} " + " ".join(f"{k[:24]:>26}" for k in table))
    for i, s in enumerate(slips):
        print(f"{s:10.4f} " + " ".join(f"{table[k][i][0]:23.3f} mm" for k in table))
    print(f"\nfigure and table in {out}")


if __name__ == "__main__":
    main()
