# The paper's three studies at 40 km/h (Wang et al. 2025, Sec. 4.2 and 5), recomputed.
# python scripts/reproduce_paper.py out_dir=DIR [slip_ratio=...] [tire.zeta=...]
out_dir: runs/paper
speed_kmh: 40.0
# Longitudinal condition of all three studies: slip ratio kappa = (Omega R_e - V)/V [-],
# > 0 driving. The paper gives none; wear only acts through the longitudinal stress, and its
# Fig. 13 trend (all peaks shrink with wear) holds for moderate driving slip (docs/physics.md).
slip_ratio: 0.02
n_angles: 1024
# Overrides of physics.TireParameters fields [SI], e.g. +tire.zeta=0.05; empty = the paper's tyre.
tire: {}
fig11: {pressure_kPa: 210.0, load_N: [3000.0, 3400.0, 3800.0, 4200.0, 4600.0], wear_mm: 0.0}
fig12: {load_N: 3400.0, pressure_kPa: [190.0, 210.0, 230.0], wear_mm: 0.0}
fig13: {load_N: 3800.0, pressure_kPa: 210.0, wear_mm: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]}
# Slip ratios at which every stated trend is re-checked (summary.json "trends").
trend_slip_ratios: [-0.05, -0.02, 0.0, 0.02, 0.05]

hydra:
  run:
    dir: ${out_dir}
  output_subdir: .hydra
  job:
    chdir: false
