family: features
name: ridge
estimator:
  _target_: learn.models.estimators.ridge
  alpha: 1.0
  degree: 2
max_train_traces: null        # seeded subsample of the training traces (null: all)
smooth_samples: 5             # moving average before peak picking [samples]
cross_validate: true          # leave-one-level-out over the inner training levels
learning_curve_fractions: [0.1, 0.3]
