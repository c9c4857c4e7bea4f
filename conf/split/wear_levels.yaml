# Whole wear levels held out (learn/experiment/splits.py). interpolation: inner levels never seen in
# training; extrapolation: the most worn level. Validation (early stopping, checkpoint choice,
# sweeps) = a stratified share of the remaining training levels.
_target_: learn.experiment.splits.WearLevelSplit
name: wear_levels
heldout:
  interpolation: [1.5, 3.0, 4.5]
  extrapolation: [6.0]
val_fraction: 0.1
seed: ${seed}
