"""Models: strain features and scikit-learn estimators, the 1D-CNN, its Lightning module, run artifacts.

Nothing is imported here, so that ``learn.models.features`` or ``learn.models.estimators``
(numpy, scikit-learn) never pull in torch.
"""
