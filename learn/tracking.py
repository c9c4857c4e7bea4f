"""MLflow helpers: one run per trained model, on the embedded sqlite store by default.

:func:`mlflow_run` opens the run (tracking URI passed explicitly, never the ``./mlruns`` file
store), logs the whole composed config as flattened params plus the YAML file, and links the
dataset as a run input. The CNN's per-epoch metrics come through Lightning's ``MLFlowLogger``
attached to the same run (:func:`lightning_logger`).
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import mlflow
from omegaconf import DictConfig, OmegaConf

__all__ = ["mlflow_run", "flatten", "log_dataset_input", "lightning_logger", "resolve_uri"]

_MAX_PARAM_CHARS = 6000  # MLflow's limit on a param value


def resolve_uri(uri: str) -> str:
    """``sqlite:///relative.db`` and relative paths are made absolute (runs may change dirs)."""
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        return "sqlite:///" + str(Path(uri[len("sqlite:///"):]).resolve())
    if uri.startswith("file:") or "://" in uri:
        return uri
    return Path(uri).resolve().as_uri()


def flatten(cfg, prefix="") -> dict:
    """Nested mapping -> {"a.b.c": value} with values as strings of at most 6000 characters."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    out = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            text = json.dumps(value) if isinstance(value, (list, tuple)) else str(value)
            out[name] = text[:_MAX_PARAM_CHARS]
    return out


def log_dataset_input(dataset, path, name="strain_traces", context="training"):
    """Link the dataset (labels as the MLflow dataset, the directory as source) to the run."""
    if hasattr(dataset, "mlflow_dataset"):  # same name + digest as the generation run
        ds = dataset.mlflow_dataset()
    else:
        table = dataset.labels.select_dtypes(include=["number", "bool"])
        ds = mlflow.data.from_pandas(table, source=str(Path(path).resolve()), name=name)
    mlflow.log_input(ds, context=context)
    manifest = Path(path) / "manifest.json"
    if manifest.exists():
        mlflow.log_artifact(str(manifest), artifact_path="dataset")


@contextlib.contextmanager
def mlflow_run(cfg: DictConfig, run_dir: Path):
    """Start an MLflow run for ``cfg`` (``logger.mlflow`` section), log params and config."""
    lcfg = cfg.logger.mlflow
    uri = resolve_uri(lcfg.tracking_uri)
    mlflow.set_tracking_uri(uri)
    artifact_location = lcfg.get("artifact_location")
    if mlflow.get_experiment_by_name(lcfg.experiment_name) is None:
        mlflow.create_experiment(
            lcfg.experiment_name,
            artifact_location=Path(artifact_location).resolve().as_uri() if artifact_location else None)
    mlflow.set_experiment(lcfg.experiment_name)
    run_name = lcfg.get("run_name") or f"{cfg.model.name}-{cfg.split.name}"
    with mlflow.start_run(run_name=run_name, tags={"model": cfg.model.name,
                                                    "family": cfg.model.family,
                                                    "run_dir": str(run_dir)}) as run:
        mlflow.log_params(flatten(cfg))
        cfg_path = Path(run_dir) / "config.yaml"
        tmp = cfg_path.with_suffix(".yaml.tmp")
        tmp.write_text(OmegaConf.to_yaml(cfg, resolve=True))
        os.replace(tmp, cfg_path)
        mlflow.log_artifact(str(cfg_path))
        yield run


def lightning_logger(cfg: DictConfig, run):
    """Lightning ``MLFlowLogger`` writing into the already-open ``run``."""
    from lightning.pytorch.loggers import MLFlowLogger

    return MLFlowLogger(experiment_name=cfg.logger.mlflow.experiment_name,
                        tracking_uri=resolve_uri(cfg.logger.mlflow.tracking_uri),
                        run_id=run.info.run_id, log_model=False)
