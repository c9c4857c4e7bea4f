"""Feature models: scikit-learn pipelines from strain features to (tread_depth_mm, load_N).

Each factory returns a plain scikit-learn estimator (so that ``skops`` and ``mlflow.sklearn``
can store it without pickle) whose ``fit(X, y)`` takes the feature frame of
:func:`learn.features.feature_frame` and the two targets as columns, in
:data:`learn.cnn.TARGETS` order:

- :func:`ridge`: standardise -> degree-``degree`` polynomial features -> ridge regression.
- :func:`gpr`: standardise -> Gaussian-process regression (constant * isotropic RBF + white kernel),
  one GP per target, with a predictive standard deviation (:func:`predict_with_std`).
- :func:`svr`: standardise -> one RBF support-vector regression per target.
- :func:`gbt`: histogram gradient-boosted trees, one per target.

Targets are standardised inside the estimator (``TransformedTargetRegressor``; the GP's
``normalize_y``), so the same hyper-parameters suit millimetres and newtons.
"""

from __future__ import annotations

import numpy as np
from sklearn.compose import TransformedTargetRegressor
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
from sklearn.linear_model import Ridge
from sklearn.multioutput import MultiOutputRegressor
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import PolynomialFeatures, StandardScaler
from sklearn.svm import SVR

from ..config import ConfigError

__all__ = ["ridge", "gpr", "svr", "gbt", "predict_with_std"]


def _positive(name, value, low=0.0, inclusive=False):
    ok = value >= low if inclusive else value > low
    if not ok:
        raise ConfigError(f"model.estimator.{name} must be {'>=' if inclusive else '>'} {low}, got {value!r}")


def _scaled_targets(regressor):
    return TransformedTargetRegressor(regressor=regressor, transformer=StandardScaler())


def ridge(alpha: float = 1.0, degree: int = 2):
    """Polynomial ridge regression; ``alpha`` > 0 the L2 penalty, ``degree`` >= 1."""
    _positive("alpha", alpha)
    if int(degree) != degree or degree < 1:
        raise ConfigError(f"model.estimator.degree must be an integer >= 1, got {degree!r}")
    steps = [("scale", StandardScaler())]
    if degree > 1:
        steps += [("poly", PolynomialFeatures(int(degree), include_bias=False)),
                  ("scale_poly", StandardScaler())]
    steps += [("ridge", Ridge(alpha=float(alpha)))]
    return _scaled_targets(Pipeline(steps))


def gpr(length_scale: float = 3.0, noise_level: float = 0.01, n_restarts_optimizer: int = 0,
        seed: int = 0):
    """One GP per target: kernel C * RBF(isotropic, initial ``length_scale``) + White(``noise_level``)
    on standardised features, hyper-parameters by marginal likelihood (``n_restarts_optimizer``
    extra starts). The length scale is bounded below by 0.5 standard deviations: below that the
    optimiser can settle on a GP that treats every training trace as unrelated to its
    neighbours (length scale at the bound, the tread depth explained as noise), which predicts
    the training mean everywhere."""
    _positive("length_scale", length_scale)
    _positive("noise_level", noise_level)
    _positive("n_restarts_optimizer", n_restarts_optimizer, inclusive=True)
    kernel = (ConstantKernel(1.0, (1e-3, 1e3)) * RBF(length_scale, (0.5, 1e3))
              + WhiteKernel(noise_level, (1e-6, 1.0)))
    gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True,
                                  n_restarts_optimizer=int(n_restarts_optimizer), random_state=seed)
    return Pipeline([("scale", StandardScaler()), ("gp", MultiOutputRegressor(gp))])


def svr(C: float = 10.0, epsilon: float = 0.05, gamma: str | float = "scale"):
    """RBF support-vector regression per target on standardised features and targets."""
    _positive("C", C)
    _positive("epsilon", epsilon, inclusive=True)
    reg = Pipeline([("scale", StandardScaler()),
                    ("svr", MultiOutputRegressor(SVR(C=float(C), epsilon=float(epsilon), gamma=gamma)))])
    return _scaled_targets(reg)


def gbt(max_iter: int = 500, learning_rate: float = 0.1, max_leaf_nodes: int = 31,
        l2_regularization: float = 0.0, seed: int = 0):
    """Histogram gradient boosting per target (no early stopping: the validation split is ours)."""
    _positive("max_iter", max_iter)
    _positive("learning_rate", learning_rate)
    _positive("l2_regularization", l2_regularization, inclusive=True)
    if isinstance(max_leaf_nodes, bool) or int(max_leaf_nodes) != max_leaf_nodes or max_leaf_nodes < 2:  # sklearn's
        raise ConfigError(f"model.estimator.max_leaf_nodes must be an integer >= 2, got {max_leaf_nodes!r}")
    reg = MultiOutputRegressor(HistGradientBoostingRegressor(
        max_iter=int(max_iter), learning_rate=float(learning_rate),
        max_leaf_nodes=int(max_leaf_nodes), l2_regularization=float(l2_regularization),
        early_stopping=False, random_state=seed))
    return _scaled_targets(reg)


def predict_with_std(estimator, X):
    """(mean (n, 2), std (n, 2) or None): the GP's predictive std, None for other models."""
    if isinstance(estimator, Pipeline) and isinstance(estimator[-1], MultiOutputRegressor) \
            and isinstance(estimator[-1].estimators_[0], GaussianProcessRegressor):
        Z = estimator[:-1].transform(X)
        out = [gp.predict(Z, return_std=True) for gp in estimator[-1].estimators_]
        return np.stack([m for m, _ in out], 1), np.stack([s for _, s in out], 1)
    return np.asarray(estimator.predict(X)).reshape(len(X), -1), None
