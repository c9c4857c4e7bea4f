# @package _global_
# The `make run` settings (scripts/run_all.py): default dataset, about ten minutes on 2 cores.
defaults:
  - override /split: wear_levels
data:
  max_train_traces: 24000   # seeded subsample of the ~30,600 training traces (time budget)
trainer:
  max_epochs: 12
