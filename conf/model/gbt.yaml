family: features
name: gbt
estimator:
  _target_: learn.models.estimators.gbt
  max_iter: 400
  learning_rate: 0.1
  max_leaf_nodes: 31
  l2_regularization: 0.0
  seed: ${seed}
max_train_traces: null
smooth_samples: 5
cross_validate: false
learning_curve_fractions: [0.1, 0.3]
