model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best
  monitor: val/loss
  mode: min
  save_last: false
  auto_insert_metric_name: false
early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: val/loss
  mode: min
  patience: 5
  min_delta: 0.0
  # Checked when validation ends, not when a training epoch ends: a run stopped by
  # trainer.max_steps in the middle of an epoch has no val/loss for that epoch (the same
  # decisions otherwise: validation runs at the end of each epoch).
  check_on_train_epoch_end: false
