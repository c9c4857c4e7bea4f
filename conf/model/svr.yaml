family: features
name: svr
estimator:
  _target_: learn.models.estimators.svr
  C: 10.0
  epsilon: 0.05
  gamma: scale
max_train_traces: 5000        # kernel SVR: O(n^2) memory / time
smooth_samples: 5
cross_validate: false
learning_curve_fractions: [0.3]
