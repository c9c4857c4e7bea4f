"""Experiments: wear-level splits, the data module, fitting, training, evaluation, metrics, reports."""
