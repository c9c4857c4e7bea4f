"""How the ring-brush fixed point fares on a nearly worn tread: traces that raise, and traces that
converge only at a lowered static friction (docs/physics.md, Sec. 6.4).

    python scripts/check_worn_tread.py                         # 400 heavy points at 1.0, 0.8, 0.5 mm
    python scripts/check_worn_tread.py --left-mm 1.6 0.3 --n 200 --seed 3

Random operating points (load 2-7 kN, pressure 180-260 kPa, speed 1-40 m/s, slip ratio +-0.15, the
default tyre), each solved alone (one trace per call, so that a failure is that trace's own), at
every tread depth left [mm]; prints the counts per depth.
"""

from __future__ import annotations

import argparse

import numpy as np

from physics import TireParameters, simulate_batch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--left-mm", type=float, nargs="+", default=[1.0, 0.8, 0.5], help="tread left [mm]")
    ap.add_argument("--n", type=int, default=400, help="operating points")
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args(argv)
    P = TireParameters()
    rng = np.random.default_rng(args.seed)
    n = args.n
    load, pressure = rng.uniform(2000, 7000, n), rng.uniform(1.8e5, 2.6e5, n)
    speed, kappa = rng.uniform(1, 40, n), rng.uniform(-0.15, 0.15, n)
    for left in args.left_mm:
        if not 0 < left <= P.l * 1e3:
            ap.error(f"--left-mm {left:g} must lie in (0, {P.l * 1e3:g}] mm")
        raised = lowered = 0
        for i in range(n):
            try:
                r = simulate_batch(P, load[i], pressure[i], speed[i], kappa[i], P.l - left * 1e-3, n_angles=128)
                lowered += int(r.static_friction_used[0] < P.mu_s)
            except RuntimeError:
                raised += 1
        print(f"{left:g} mm of tread left: {raised} of {n} raise RuntimeError, {lowered} converge at a lowered "
              "static friction", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
