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

#: Short tyre lives of the life dataset: 4 mm at 1-2 mm per 1000 km, a drive every 400-800 km.
LIFE = ("life.end_wear_mm=4.0", "life.wear_rate_mm_per_1000km.min=1.0", "life.wear_rate_mm_per_1000km.max=2.0",
        "life.drive_interval_km.min=400", "life.drive_interval_km.max=800", "life.installation_drives=3",
        "life.phase_km.min=500", "life.phase_km.max=1500")
#: The drive dataset: 48 drives of 300 s (2 per tyre, a fleet of cars), a revolution every 2 s.
DRIVES = ("fleet=passenger_205_55r16", "n_drives=48", "tyres.drives_per_tyre=2", "drive.duration_s=300",
          "drive.revolution_rate_Hz=0.5", "storage.n_angles=256", "storage.drives_per_shard=24")
#: The drive dataset's seed (conf/generate_drives.yaml's default).
DRIVES_SEED = 2491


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
