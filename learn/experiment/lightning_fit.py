"""Training the CNN with Lightning (``model.family: cnn``, for :func:`learn.experiment.fit.fit_cnn`).

Imported only when a CNN trains: the feature models never load torch or Lightning. Early stopping
and the checkpoint choice see the validation traces of the training wear levels only.
"""

from __future__ import annotations

import time

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from .. import tracking
from ..models.artifacts import predict_cnn, save_cnn
from .datamodule import WearDataModule

__all__ = ["train_cnn"]

#: Explicit requirements: MLflow's inference re-loads the model in a subprocess (slow).
PIP = [f"torch=={torch.__version__.split('+')[0]}", "numpy"]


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


def train_cnn(cfg, dm, tracker, run_dir) -> dict:
    """Train the CNN with Lightning; the best checkpoint (validation loss) is the model. Returns the
    fields of :class:`learn.experiment.fit.Fitted`.

    Under DDP (``trainer=ddp_cpu``, ``ddp``) every process runs this; the trainer knows its
    rank before ``fit`` (from the launcher's environment), so only global rank 0 opens the MLflow
    run and attaches Lightning's ``MLFlowLogger`` to it; the others log nothing.
    """
    from ..models.cnn import PackedInputs

    if cfg.get("torch_threads"):  # torch's part of train()'s set-up, which seeds numpy and random
        torch.set_num_threads(int(cfg.torch_threads))
    L.seed_everything(int(cfg.seed), workers=True)
    dm = WearDataModule.of(dm)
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
        return {"model": module.net, "predict": None, "history": history.rows, "is_global_zero": False}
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
        tracking.log_model("cnn", packed, x, y, pip_requirements=PIP)

    return {"model": net, "predict": lambda ds, idx: predict_cnn(net, ds, idx), "history": history.rows,
            "log_model": log_model, "throughput": {"world_size": int(trainer.world_size), "epochs": speed.rows}}
