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

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from sklearn.metrics import make_scorer, root_mean_squared_error
from sklearn.model_selection import cross_validate, learning_curve

from .. import tracking
from ..models.artifacts import predict_cnn, predict_features, save_cnn, save_feature_model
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


class _History(L.Callback):
    """Per-epoch train / val metrics for the learning-curve figure, one row per epoch.

    Lightning runs the epoch's validation before the epoch ends: the val/* metrics (logged by the
    module in its ``on_validation_epoch_end``, which runs after the callbacks') are kept at
    ``on_validation_end`` and the row is written in ``on_train_epoch_end``, once both are there.
    """

    def __init__(self):
        self.rows = []
        self._val = {}

    def on_validation_end(self, trainer, pl_module):
        if not trainer.sanity_checking:
            self._val = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}

    def on_train_epoch_end(self, trainer, pl_module):
        train = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
        self.rows.append({"epoch": trainer.current_epoch + 1, **train, **self._val})
        self._val = {}  # an epoch without validation gets no val/* (not the last epoch's)


class _Throughput(L.Callback):
    """Wall time [s] and traces per second of each training epoch, over all processes.

    The clock runs from the epoch start to the end of the last training batch (validation is not
    counted); under DDP every step ends with the gradient all-reduce, so each process's clock
    covers the slowest one. ``traces`` is this process's count times the world size (the
    DistributedSampler's shards have equal sizes).
    """

    def __init__(self):
        self.rows = []
        self._t0 = self._t1 = None
        self._n = 0

    def on_train_epoch_start(self, trainer, pl_module):
        self._t0, self._t1, self._n = time.perf_counter(), None, 0

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self._n += int(len(batch["strain"]))
        self._t1 = time.perf_counter()

    def on_train_epoch_end(self, trainer, pl_module):
        if self._t1 is None:
            return
        seconds, traces = self._t1 - self._t0, self._n * trainer.world_size
        self.rows.append({"epoch": trainer.current_epoch + 1, "train_s": seconds, "traces": traces,
                          "traces_per_s": traces / seconds if seconds > 0 else float("nan")})


# Explicit requirements: MLflow's inference re-loads the model in a subprocess (slow).
_PIP = {"cnn": [f"torch=={torch.__version__.split('+')[0]}", "numpy"],
        "features": ["scikit-learn", "skops", "numpy", "scipy"]}


def fit_cnn(cfg, dm, tracker, run_dir) -> Fitted:
    """Train the CNN with Lightning; the best checkpoint (validation loss) is the model.

    Under DDP (``trainer=ddp_cpu``, ``ddp``) every process runs this; the trainer knows its
    rank before ``fit`` (from the launcher's environment), so only global rank 0 opens the MLflow
    run and attaches Lightning's ``MLFlowLogger`` to it; the others log nothing.
    """
    from ..models.cnn import PackedInputs

    net = instantiate(cfg.model.net, n_angles=dm.n_angles)
    net.fit_normalisation(**dm.normalisation_sample())
    module = instantiate(cfg.model.module, net=net)
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values()]
    history, speed = _History(), _Throughput()
    trainer = instantiate(cfg.trainer, callbacks=callbacks + [history, speed], logger=False,
                          default_root_dir=str(run_dir))
    run = tracker.open() if trainer.is_global_zero else None
    if run is not None:
        trainer.loggers = [tracking.lightning_logger(cfg, run)]
    trainer.fit(module, datamodule=dm)
    if not trainer.is_global_zero:  # rank 0 saved the one checkpoint; it evaluates and writes
        return Fitted(module.net, None, history.rows, is_global_zero=False)
    ckpt = getattr(trainer.checkpoint_callback, "best_model_path", "") if trainer.checkpoint_callback else ""
    if ckpt:
        module.load_state_dict(torch.load(ckpt, map_location="cpu", weights_only=False)["state_dict"])
    net = module.net.cpu().eval()
    net_config = OmegaConf.to_container(cfg.model.net, resolve=True)
    net_config.pop("_target_", None)
    net_config["n_angles"] = dm.n_angles
    save_cnn(net, net_config, run_dir)

    def log_model(ds, rows):
        packed = PackedInputs(net).eval()
        x = PackedInputs.pack(np.asarray(ds.strain[rows], np.float32),
                              ds.labels["pressure_kPa"].to_numpy(np.float32)[rows],
                              ds.labels["speed_kmh"].to_numpy(np.float32)[rows])
        with torch.no_grad():
            y = packed(torch.from_numpy(x)).numpy()
        tracking.log_model("cnn", packed, x, y, pip_requirements=_PIP["cnn"])

    return Fitted(net, lambda ds, idx: predict_cnn(net, ds, idx), history.rows, log_model=log_model,
                  throughput={"world_size": int(trainer.world_size), "epochs": speed.rows})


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
                           pip_requirements=_PIP["features"])

    return Fitted(est, predict, history, cv, log_model=log_model)


#: ``model.family`` -> fitting function.
FAMILIES = {"cnn": fit_cnn, "features": fit_features}
