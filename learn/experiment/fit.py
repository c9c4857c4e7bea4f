"""Fitting each model family on the training traces; :data:`FAMILIES` maps ``model.family`` to it.

A family turns ``(cfg, datamodule, tracker, run dir)`` into a :class:`Fitted` model that can
predict any traces of the dataset and log itself to MLflow. ``tracker.open()`` opens the job's
MLflow run (``None`` without one, :class:`learn.experiment.train.RunOpener`); a family calls it
only on the global-zero process, so that a DDP job makes one run. Model selection (early stopping,
checkpoint choice, learning curves, leave-one-level-out) only ever sees the training and
validation traces of the training wear levels. A new family is one function here plus its
``conf/model/<name>.yaml``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from hydra.utils import instantiate
from sklearn.metrics import make_scorer, root_mean_squared_error
from sklearn.model_selection import cross_validate, learning_curve

from .. import tracking
from ..models.artifacts import predict_features, save_feature_model
from ..models.features import FEATURE_COLUMNS, feature_frame
from ..targets import TARGETS

__all__ = ["Fitted", "FAMILIES", "fit_cnn", "fit_features"]


@dataclass
class Fitted:
    """A trained model: ``predict(dataset, indices) -> (mean, std)``, history, CV, logger.

    ``throughput`` (CNN): ``{"world_size", "epochs": [{"epoch", "train_s", "traces",
    "traces_per_s"}]}``, the training speed of each epoch over all processes.
    """

    model: object
    predict: Callable
    history: list = field(default_factory=list)
    cv: list = field(default_factory=list)
    log_model: Callable | None = None
    is_global_zero: bool = True
    throughput: dict = field(default_factory=dict)


# Explicit requirements: MLflow's inference re-loads the model in a subprocess (slow).
_PIP = ["scikit-learn", "skops", "numpy", "scipy"]


def fit_cnn(cfg, dm, tracker, run_dir) -> Fitted:
    """Train the CNN with Lightning (:func:`learn.experiment.lightning_fit.train_cnn`, imported
    here on use: the feature models never pay the import of torch and Lightning)."""
    from .lightning_fit import train_cnn

    return Fitted(**train_cnn(cfg, dm, tracker, run_dir))


def _column_rmse(column: int, relative: bool = False):
    """A scorer: RMSE of target ``column`` [its unit], or relative RMSE [%]."""
    def score(y, p):
        if relative:
            return 100 * root_mean_squared_error(np.ones(len(y)), p[:, column] / y[:, column])
        return root_mean_squared_error(y[:, column], p[:, column])
    return make_scorer(score)


def fit_features(cfg, dm, tracker, run_dir) -> Fitted:
    """Fit a scikit-learn estimator on strain features; learning curve and leave-one-level-out."""
    tracker.open()  # one process: it is the global zero
    mcfg = cfg.model
    ds, idx = dm.dataset, dm.indices
    smooth = int(mcfg.smooth_samples)
    rng = np.random.default_rng(cfg.seed)
    train = idx.train
    if mcfg.max_train_traces is not None and len(train) > mcfg.max_train_traces:
        train = np.sort(rng.choice(train, int(mcfg.max_train_traces), replace=False))
    targets = ds.labels[list(TARGETS)].to_numpy(float)
    f_train = feature_frame(ds, train, smooth_samples=smooth)
    f_val = feature_frame(ds, idx.val, smooth_samples=smooth)
    X, y = f_train[list(FEATURE_COLUMNS)], targets[train]
    estimator = instantiate(mcfg.estimator)
    td_rmse = _column_rmse(0)

    history = []
    sizes = [max(int(f * len(train)), 20) for f in mcfg.learning_curve_fractions or []]
    sizes = [n for n in sizes if n < len(train)]
    if sizes:  # fit on seeded subsets of the training traces, score on the validation traces
        X_all = np.concatenate([X.to_numpy(), f_val[list(FEATURE_COLUMNS)].to_numpy()])
        y_all = np.concatenate([y, targets[idx.val]])
        fold = [(np.arange(len(train)), np.arange(len(train), len(X_all)))]
        n_used, _, val_scores = learning_curve(estimator, X_all, y_all, train_sizes=sizes, cv=fold,
                                               scoring=td_rmse, shuffle=True,
                                               random_state=int(cfg.seed))
        history += [{"n_train": int(n), "val/tread_depth_rmse_mm": float(s[0])}
                    for n, s in zip(n_used, val_scores, strict=True)]
    cv = []
    if mcfg.cross_validate:  # leave-one-level-out over the inner training levels
        pos = {t: i for i, t in enumerate(train)}
        folds = [(level, np.array([pos[t] for t in fit]), np.array([pos[t] for t in test]))
                 for level, fit, test in dm.split.leave_one_level_out(ds.labels["wear_mm"].to_numpy(), train)]
        if folds:
            res = cross_validate(estimator, X, y, cv=[(f, t) for _, f, t in folds],
                                 scoring={"td": td_rmse, "load": _column_rmse(1, relative=True)})
            cv = [{"level_mm": level, "tread_depth_rmse_mm": float(td), "load_rmse_pct": float(ld)}
                  for (level, _, _), td, ld in zip(folds, res["test_td"], res["test_load"], strict=True)]
    est = estimator.fit(X, y)
    mean, _ = predict_features(est, f_val)
    err = mean - targets[idx.val]
    history.append({"n_train": len(train),
                    "val/tread_depth_rmse_mm": float(np.sqrt(np.mean(err[:, 0] ** 2))),
                    "val/load_rmse_N": float(np.sqrt(np.mean(err[:, 1] ** 2)))})
    save_feature_model(est, mcfg.name, smooth, run_dir)

    def predict(dataset, rows):
        return predict_features(est, feature_frame(dataset, rows, smooth))

    def log_model(dataset, rows):
        import pandas as pd

        example = f_val[list(FEATURE_COLUMNS)].iloc[:8]
        tracking.log_model("features", est, example, pd.DataFrame(est.predict(example), columns=list(TARGETS)),
                           pip_requirements=_PIP)

    return Fitted(est, predict, history, cv, log_model=log_model)


#: ``model.family`` -> fitting function.
FAMILIES = {"cnn": fit_cnn, "features": fit_features}
