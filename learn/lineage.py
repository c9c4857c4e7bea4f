"""MLflow lineage of datasets: the generation run, and the dataset input that training runs log.

A generation logs one run (config as params, counts and throughput as metrics, figure, data card
and manifest as artifacts) with the dataset as an MLflow dataset input, named after the dataset
directory and with the manifest's content digest. A training run that calls
``mlflow.log_input(open_dataset(path).mlflow_dataset(), context="training")`` logs the same
dataset (same name and digest), so MLflow links it back to the generation run.
"""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

from .confcheck import flatten

__all__ = ["mlflow_dataset", "log_generation", "DEFAULT_TRACKING_URI"]

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"


def mlflow_dataset(path: Path, labels, manifest: dict):
    """An :class:`mlflow.data.pandas_dataset.PandasDataset` of the labels (target ``wear_mm``).

    The digest is the first 32 hex digits of the manifest's ``dataset_sha256`` (strain and
    labels), so two runs that used the same bytes log the same dataset.
    """
    import mlflow.data

    frame = labels.copy()
    if "regime" in frame:
        frame["regime"] = frame["regime"].astype(str)
    with _quiet():
        return mlflow.data.from_pandas(frame, source=str(Path(path).resolve()), targets="wear_mm",
                                       name=manifest["name"], digest=manifest["dataset_sha256"][:32])


@contextlib.contextmanager
def _quiet():
    """Hide MLflow's "source can be interpreted in multiple ways" and integer-schema hints."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module=r"mlflow\..*")
        yield




def log_generation(cfg: dict, job, manifest: dict, labels, figure: Path, datacard: Path,
                   summary: dict, write_manifest) -> str:
    """Log one generation run; calls ``write_manifest(manifest)`` inside it. Returns the run id.

    Parameters
    ----------
    cfg : dict
        The ``mlflow`` config section: ``tracking_uri`` (default ``sqlite:///mlflow.db``, in the
        working directory), ``experiment`` and optional ``artifact_location`` for a new
        experiment.
    """
    import mlflow

    uri = cfg.get("tracking_uri") or DEFAULT_TRACKING_URI
    mlflow.set_tracking_uri(uri)
    name = cfg.get("experiment") or "dataset-generation"
    experiment = mlflow.get_experiment_by_name(name)
    if experiment is None:
        location = cfg.get("artifact_location")
        experiment_id = mlflow.create_experiment(
            name, artifact_location=Path(location).resolve().as_uri() if location else None)
    else:
        experiment_id = experiment.experiment_id
    out = Path(job.out_dir)
    with mlflow.start_run(experiment_id=experiment_id, run_name=f"generate-{manifest['name']}") as run:
        mlflow.log_params({k: str(v)[:500] for k, v in flatten(job.data_config).items()})
        metrics = {"n_traces": job.n_traces, "n_shards": job.n_shards,
                   "traces_generated": summary["generated"], "generation_s": summary["seconds"]}
        if summary.get("traces_per_s"):
            metrics["traces_per_s"] = summary["traces_per_s"]
        metrics.update({f"traces_wear_{w}mm": c for w, c in manifest["counts_per_wear_level"].items()})
        mlflow.log_metrics(metrics)
        mlflow.set_tags({"dataset.path": str(out.resolve()), "dataset.sha256": manifest["dataset_sha256"],
                         "dataset.plan_hash": job.plan_hash,
                         "git_commit": str(manifest["generator"].get("git_commit"))})
        with _quiet():
            mlflow.log_input(mlflow_dataset(out, labels, manifest), context="generation")
        mlflow.log_artifact(str(figure), artifact_path="figures")
        mlflow.log_artifact(str(datacard))
        manifest["mlflow"] = {"tracking_uri": uri, "experiment_id": experiment_id,
                              "run_id": run.info.run_id}
        write_manifest(manifest)
        mlflow.log_artifact(str(out / "manifest.json"))
    return run.info.run_id
