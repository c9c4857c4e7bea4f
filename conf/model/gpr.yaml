family: features
name: gpr
estimator:
  _target_: learn.models.estimators.gpr
  length_scale: 3.0
  noise_level: 0.01
  n_restarts_optimizer: 0
  seed: ${seed}
max_train_traces: 1500        # exact GP: O(n^3); a seeded subsample
smooth_samples: 5
cross_validate: false
learning_curve_fractions: [0.3]
