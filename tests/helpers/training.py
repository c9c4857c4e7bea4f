"""Training set-up shared by the experiment tests: composed configs and a training run."""

from __future__ import annotations

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import open_dict

from learn.config import CONF_DIR
from learn.experiment.train import train

HELD = [1.5, 3.0, 4.5, 6.0]
TINY_CNN = ["model.net.channels=[4,8,8]", "model.net.hidden=16"]
TINY = {"gbt": ["model.estimator.max_iter=30"], "gpr": ["model.max_train_traces=150"]}


def _cfg(config_name, tiny, tmp_path, overrides, run_name="run"):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name=config_name, return_hydra_config=True, overrides=[
            f"data.path={tiny}", f"paths.log_dir={tmp_path}",
            f"hydra.run.dir={tmp_path / run_name}",
            *([] if "logger=none" in overrides else [
                f"logger.mlflow.tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
                f"logger.mlflow.artifact_location={tmp_path / 'mlartifacts'}"]), *overrides])
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(tmp_path / run_name)
    HydraConfig().set_config(cfg)
    (tmp_path / run_name).mkdir(parents=True, exist_ok=True)
    return cfg


def _train(model, tiny, tmp_path, extra=()):
    over = [f"model={model}", "experiment=tiny", "torch_threads=1", *(TINY_CNN if model.startswith("cnn") else []),
            *TINY.get(model, []), *extra]
    cfg = _cfg("train", tiny, tmp_path, over, run_name=f"train_{model}")
    with open_dict(cfg):
        cfg.hydra = None  # a plain config from here on, as in the template's tests
    return train(cfg)
