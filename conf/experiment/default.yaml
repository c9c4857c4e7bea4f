# @package _global_
# The `make run` settings (learn/pipeline.py): the default dataset, the default models.
defaults:
  - override /split: wear_levels
trainer:
  max_epochs: 14
