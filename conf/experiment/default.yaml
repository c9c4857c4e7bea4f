# @package _global_
# The `make run` settings (scripts/run_all.py): default dataset, about ten minutes on 2 cores.
defaults:
  - override /split: wear_levels
data:
  max_train_traces: null    # every training trace (~61,000 of the default 98,304)
  batch_size: 256
trainer:
  max_epochs: 30            # ~4 s per epoch on 2 cores; the cosine schedule spans all of them
