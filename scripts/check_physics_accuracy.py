"""Accuracy and speed of the default physics against a stored reference solve, on a random operating mix.

    python scripts/check_physics_accuracy.py --save REF.npz     # store this code's solve
    python scripts/check_physics_accuracy.py --reference REF.npz  # compare this code's solve with it

The operating mix is drawn (seeded) uniformly over the ranges of conf/sampling/default.yaml: load
1.5-7 kN, pressure 170-320 kPa, speed 5-160 km/h, the slip regimes (cruising +-0.003, driving and
braking to +-0.08), wear 0-6 mm in 0.5 mm, mu_s 0.5-1.1 with mu_d / mu_s 0.7-0.9, damping ratio
0.03-0.06 and the tyre-to-tyre stiffness spread (k_w, k_v, E, k_x, E_tread, G_t). It is solved in
one ``simulate_batch`` call with the default tyre (conforming contact, kinematic tread shear).
The comparison prints the largest strain difference [-] (the speed work's acceptance: 1e-8), and
those of F_x, R_e, the contact half-length and the deflection, and the CPU time of both solves.
A reference is a file of this script (strain as its Fourier coefficients, exact for the
band-limited traces, plus the diagnostics and the CPU time).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import yaml

from physics import TireParameters, simulate_batch

SAMPLING = Path(__file__).resolve().parents[1] / "conf" / "sampling" / "default.yaml"
DIAGNOSTICS = ("Fx_N", "rolling_radius_m", "contact_half_length_m", "deflection_m", "sliding_fraction")
_STIFFNESS = {"k_w_N_m2": "k_w", "k_v_N_m2": "k_v", "E_Pa": "E", "k_x_N_m2": "k_x", "E_tread_Pa": "E_tread",
              "G_t_Pa": "G_t"}


def operating_mix(n: int, seed: int = 0) -> dict:
    """Per-trace inputs of simulate_batch drawn over conf/sampling/default.yaml's ranges."""
    s = yaml.safe_load(SAMPLING.read_text())
    rng = np.random.default_rng(seed)
    p = TireParameters()

    def u(key, scale=1.0):
        return rng.uniform(s[key]["min"], s[key]["max"], n) * scale

    regimes = s["slip_ratio"]
    names = list(regimes)
    w = np.array([regimes[k]["weight"] for k in names], dtype=float)
    pick = rng.choice(len(names), n, p=w / w.sum())
    lo = np.array([regimes[k]["min"] for k in names])[pick]
    hi = np.array([regimes[k]["max"] for k in names])[pick]
    wl = s["wear_levels_mm"]
    levels = np.arange(wl["min"], wl["max"] + 0.5 * wl["step"], wl["step"])
    mu_s = u("mu_s")
    inputs = dict(load_N=u("load_N"), pressure_Pa=u("pressure_kPa", 1e3), speed_mps=u("speed_kmh", 1 / 3.6),
                  slip_ratio=rng.uniform(lo, hi), wear_m=rng.choice(levels, n) * 1e-3, mu_s=mu_s,
                  mu_d=mu_s * u("mu_d_over_mu_s"), zeta=u("zeta"))
    for key, name in _STIFFNESS.items():
        pct = s["stiffness_variation_pct"][key] / 100.0
        inputs[name] = getattr(p, name) * rng.uniform(1 - pct, 1 + pct, n)
    return inputs


def solve(n: int, seed: int, n_angles: int):
    inputs = operating_mix(n, seed)
    simulate_batch(TireParameters(), **{k: v[:64] for k, v in inputs.items()})  # compile / warm caches
    t = time.process_time()
    r = simulate_batch(TireParameters(), n_angles=n_angles, **inputs)
    return r, time.process_time() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--traces", type=int, default=4096)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-angles", type=int, default=1024)
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="store this code's solve here (.npz)")
    group.add_argument("--reference", type=Path, help="compare with a stored solve (.npz)")
    args = ap.parse_args()
    if args.reference is not None:
        ref = np.load(args.reference)
        args.traces, args.seed, args.n_angles = (int(ref[k]) for k in ("traces", "seed", "n_angles"))
    r, cpu = solve(args.traces, args.seed, args.n_angles)
    spectrum = np.fft.rfft(r.strain, axis=1)[:, :TireParameters().n_modes + 1]
    if args.save is not None:
        np.savez_compressed(args.save, traces=args.traces, seed=args.seed, n_angles=args.n_angles, spectrum=spectrum,
                            cpu_s=cpu, **{k: getattr(r, k) for k in DIAGNOSTICS})
        print(f"saved {args.traces} traces (seed {args.seed}) to {args.save}; CPU {cpu:.2f} s "
              f"({1e6 * cpu / args.traces:.0f} us per trace)")
        return
    full = np.zeros((args.traces, args.n_angles // 2 + 1), complex)
    full[:, :spectrum.shape[1]] = ref["spectrum"]
    strain_ref = np.fft.irfft(full, n=args.n_angles, axis=1)
    d = np.abs(r.strain - strain_ref)
    worst = int(np.argmax(d.max(axis=1)))
    print(f"{args.traces} traces (seed {args.seed}): max |strain - reference| = {d.max():.2e} "
          f"(peak strain {np.abs(strain_ref).max():.2e}; worst trace {worst})")
    for k in DIAGNOSTICS:
        print(f"  max |{k} - reference| = {np.abs(getattr(r, k) - ref[k]).max():.2e}")
    ref_cpu = float(ref["cpu_s"])
    print(f"CPU: {cpu:.2f} s now ({1e6 * cpu / args.traces:.0f} us per trace), reference {ref_cpu:.2f} s "
          f"(stored, another run: compare only on a quiet machine)")


if __name__ == "__main__":
    main()
