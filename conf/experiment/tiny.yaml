# @package _global_
# Seconds-long smoke settings (tests): tiny network, one epoch, small subsamples.
model:
  max_train_traces: 200
  learning_curve_fractions: [0.5]
trainer:
  max_epochs: 1
  enable_progress_bar: false
data:
  max_train_traces: 300
  batch_size: 32
