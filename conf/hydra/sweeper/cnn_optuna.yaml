# Optuna (hydra-optuna-sweeper) search space of the CNN; minimises the `optimized_metric`.
defaults:
  - optuna
direction: minimize
study_name: cnn_tread_depth
storage: null
n_trials: 20
n_jobs: 1
sampler:
  _target_: optuna.samplers.TPESampler
  seed: 0
  n_startup_trials: 5
params:
  model.module.optimizer.lr: tag(log, interval(0.0003, 0.006))
  model.module.optimizer.weight_decay: tag(log, interval(0.00001, 0.01))
  model.net.kernel_size: choice(5, 7, 9)
  model.net.hidden: choice(64, 128, 256)
  data.batch_size: choice(64, 128, 256)
  model.net.n_harmonics: choice(32, 48, 64)
