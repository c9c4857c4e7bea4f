# @package _global_
# The `make run` settings (scripts/run_all.py): default dataset, about ten minutes on 2 cores.
defaults:
  - override /split: wear_levels
data:
  max_train_traces: null    # every training trace (~61,000 of the default 98,304)
  batch_size: 256
trainer:
  max_epochs: 30            # ~4 s per epoch on 2 cores; the cosine schedule spans all of them
callbacks:
  early_stopping:
    # The cosine schedule spans every epoch: a Gaussian-NLL validation loss that stalls for a few
    # epochs at a high learning rate is no reason to stop (patience 5 once stopped a run at 14 of
    # 30 epochs, validation RMSE 0.556 mm against 0.474); the checkpoint keeps the best epoch.
    patience: ${trainer.max_epochs}
