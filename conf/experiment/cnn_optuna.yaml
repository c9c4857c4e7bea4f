# @package _global_
# `python scripts/train.py -m experiment=cnn_optuna`: TPE search of the CNN on the validation
# tread-depth RMSE of the training levels (held-out levels never steer the search).
defaults:
  - override /model: cnn
  - override /hydra/sweeper: cnn_optuna
logger:
  mlflow:
    log_model: false
