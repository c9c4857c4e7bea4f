"""Where the front end's passage lies on the model's tyres: from the contact centre and on the stored traces.

    python scripts/calibrate_reference.py [--tyres 400] [--seed 1] [--threshold-fraction 0.3] [overrides ...]

Draws ``--tyres`` tyres of conf/generate_drives.yaml (TyrePlan: wear, stiffness spread, footprint,
damping; any override of that config applies, ``sensor.trigger=contact`` too) at random operating
points (static wheel load +-10 %, the plan's pressures, 10-130 km/h, slip -0.01 .. 0.02), simulates
one clean revolution each and measures with the detector of the sensor model and the front end
(:func:`learn.dataset.passage.passage_angle`: the midpoint of the crossings of baseline + fraction x
(peak - baseline), baseline the median):

1. on the clean revolution (band-limited, upsampled to 16,384 points), in degrees from the contact
   centre (phi = 0 of the physics): where the passage lies on the tyre;
2. on the traces as the dataset stores them (the config's sensor model, seeded: noise, gain,
   offset, drift, jitter and its ``trigger``): where the front end's passage lies on the
   training traces' grid. ``frontend.reference_offset_deg`` should move its mean onto 0; with
   ``sensor.trigger=passage`` (the default) it is 0 by construction, up to the detector's noise.

Prints the mean, spread and quantiles of both and the suggested ``frontend.reference_offset_deg``
(docs/export.md, "Predict on a recording").
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tyres", type=int, default=400)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threshold-fraction", type=float, default=0.3)
    ap.add_argument("overrides", nargs="*", help="conf/generate_drives.yaml overrides (sampling.*, tire.*)")
    args = ap.parse_args(argv)

    import numpy as np

    from learn.dataset.drive_job import build_drive_job
    from learn.dataset.generate import compose_drives_config
    from learn.dataset.passage import passage_angle
    from learn.dataset.sampling import STIFFNESS
    from physics import simulate_batch

    job, _ = build_drive_job(compose_drives_config(["out_dir=unused", f"seed={args.seed}", *args.overrides]))
    n = args.tyres
    tyres = job.tyre_table(n)
    rng = np.random.default_rng(args.seed)
    static = float(job.vehicle.instrumented(10.0, 0.0)[0][0])
    lo, hi = job.drive_plan.cold_kPa
    kw = {"load_N": static * rng.uniform(0.9, 1.1, n), "pressure_Pa": rng.uniform(lo, hi * 1.15, n) * 1e3,
          "speed_mps": rng.uniform(10, 130, n) / 3.6, "slip_ratio": rng.uniform(-0.01, 0.02, n),
          "wear_m": tyres["wear_mm"] * 1e-3, **{k: tyres[k] for k in ("unitire_n", "unitire_lambda", "unitire_skew",
                                                                      "zeta")},
          **{f: tyres[c] for f, c in STIFFNESS.items()}}
    res = simulate_batch(job.tire, n_angles=job.n_angles, load_grid=job.load_grid, **kw)
    m = 16384  # band-limited upsampling: 0.022 deg per point
    fine = np.fft.irfft(np.fft.rfft(res.strain, axis=1)[:, :job.tire.n_modes + 1], n=m, axis=1) * m / job.n_angles
    centre = np.degrees(passage_angle(fine, args.threshold_fraction)[0])
    stored, _ = job.sensor.apply(res.strain, res.omega_rad_s, np.random.default_rng(args.seed + 1),
                                 band_limit=job.tire.n_modes)
    grid = np.degrees(passage_angle(stored, args.threshold_fraction)[0])
    for name, mid in (("from the contact centre (clean revolution)", centre),
                      (f"on the stored traces (sensor.trigger={job.sensor.trigger})", grid)):
        q = np.percentile(mid, [5, 50, 95])
        print(f"{n} tyres, threshold fraction {args.threshold_fraction:g}: midpoint {mid.mean():+.3f} "
              f"+- {mid.std():.3f} deg {name} (5/50/95 %: {q[0]:+.3f} / {q[1]:+.3f} / {q[2]:+.3f})")
    r = np.corrcoef(centre, tyres["unitire_skew"])[0, 1]
    print(f"correlation of the midpoint from the centre with the footprint skew: {r:+.2f}")
    print(f"frontend.reference_offset_deg={-grid.mean():.3f} moves the mean onto the stored traces' phi = 0"
          + (" (0 by construction for sensor.trigger=passage)" if job.sensor.trigger == "passage" else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
