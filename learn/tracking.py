"""Everything MLflow: the tracking URI, experiments, runs, dataset lineage, models, registry.

One tracking store for the whole project. The URI is, in this order: the config's
``tracking_uri``, the ``MLFLOW_TRACKING_URI`` environment variable (MLflow's own convention),
or :data:`DEFAULT_TRACKING_URI` (MLflow 3's embedded sqlite store in the working directory);
relative sqlite and file paths are made absolute, since runs may change directories.

Lineage: a generation run logs its dataset as an MLflow dataset input named after the dataset
directory with the manifest's content digest; a training run logs the same dataset (same name and
digest) so MLflow links it back to the generation run. A training run logs the composed config
(flattened params and the YAML file), per-epoch metrics (Lightning's ``MLFlowLogger`` on the same
run), the report and the model with its signature. Export registers the ONNX file under a model
name (a pyfunc that checks its inputs like ``treadwear-predict``), tags the version with its
held-out RMSE and dataset hash and points the alias ``champion`` at it. Every run of one job
(``make run``) carries the tag ``job_id`` (:data:`JOB_ID_ENV`). mlflow is imported inside the functions.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np

from .config import ConfigError
from .io import atomic_write, flatten, skops_io

__all__ = ["DEFAULT_TRACKING_URI", "JOB_ID_ENV", "new_job_id", "job_tags", "tracking_uri", "check_store",
           "experiment_id", "mlflow_run", "params", "lightning_logger", "mlflow_dataset", "log_dataset_input",
           "log_generation", "log_metrics", "log_model", "register_onnx"]

DEFAULT_TRACKING_URI = "sqlite:///mlflow.db"
#: Environment variable holding the id of the job (one ``make run`` / ``treadwear-run``) that
#: tags every MLflow run it makes (``job_id``), so that its runs can be found together.
JOB_ID_ENV = "TREADWEAR_JOB_ID"
_MAX_PARAM_CHARS = 6000  # MLflow's limit on a param value


def new_job_id() -> str:
    """A fresh job id: local time and 6 random hex digits (``20250101-120000-1a2b3c``)."""
    import secrets

    return f"{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(3)}"


def job_tags() -> dict:
    """``{"job_id": $TREADWEAR_JOB_ID}`` when the variable is set, else ``{}``."""
    job = os.environ.get(JOB_ID_ENV, "").strip()
    return {"job_id": job} if job else {}


def tracking_uri(configured: str | None = None) -> str:
    """The tracking URI to use (see module doc), made absolute where it is a local path."""
    uri = str(configured or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_TRACKING_URI)
    if uri.startswith("sqlite:///") and not uri.startswith("sqlite:////"):
        return "sqlite:///" + str(Path(uri[len("sqlite:///"):]).resolve())
    if uri.startswith("file:") and not uri.startswith("file:/"):  # file:./mlruns
        return Path(uri[len("file:"):]).resolve().as_uri()
    if uri.startswith("file:") or "://" in uri:
        return uri
    return Path(uri).resolve().as_uri()


def check_store(configured: str | None, key: str, off: str = "", timeout_s: float = 5.0) -> str:
    """Check, before any work, that the tracking store of ``configured`` can be used; return its URI.

    An HTTP(S) server must answer within ``timeout_s`` (no retries); a sqlite or file store's
    directory must exist and be writable, and the store must open. Raises
    :class:`learn.config.ConfigError` naming ``key`` (or ``MLFLOW_TRACKING_URI`` when the URI
    came from there) and ``off``, the setting that turns tracking off.
    """
    from urllib.parse import urlparse

    env = os.environ.get("MLFLOW_TRACKING_URI")
    source = key if configured else ("MLFLOW_TRACKING_URI" if env else f"{key} (default)")
    uri = tracking_uri(configured)
    hint = f"; fix it{f' or set {off}' if off else ''}"

    def bad(why):
        raise ConfigError(f"{source}={uri!r}: {why}{hint}")

    scheme = urlparse(uri).scheme
    if scheme in ("http", "https"):
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=timeout_s):
                pass
        except urllib.error.HTTPError:
            pass  # the server answered
        except (urllib.error.URLError, OSError) as err:
            bad(f"the tracking server is not reachable ({getattr(err, 'reason', err)})")
        return uri
    if scheme in ("sqlite", "file"):
        local = Path(uri[len("sqlite:///"):]) if scheme == "sqlite" else Path(urlparse(uri).path)
        where = local.parent if scheme == "sqlite" else local
        existing = next((p for p in [where, *where.parents] if p.exists()), None)
        if scheme == "sqlite" and not where.is_dir():
            bad(f"directory {where} does not exist")
        if existing is None or not existing.is_dir() or not os.access(existing, os.W_OK):
            bad(f"directory {existing or where} is not writable")
        if scheme == "sqlite" and local.exists() and not (local.is_file() and os.access(local, os.R_OK | os.W_OK)):
            bad(f"{local} is not a readable and writable file")
    import mlflow

    saved = {k: os.environ.get(k) for k in ("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "MLFLOW_HTTP_REQUEST_TIMEOUT")}
    os.environ.update({"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0",
                       "MLFLOW_HTTP_REQUEST_TIMEOUT": str(int(max(1, timeout_s)))})
    try:
        with _quiet():
            mlflow.MlflowClient(tracking_uri=uri).search_experiments(max_results=1)
    except Exception as err:  # any store error: name the store, not MLflow's internals
        lines = str(err).splitlines() or [""]
        bad(f"the tracking store cannot be used ({type(err).__name__}: {lines[0][:200]})")
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return uri


def experiment_id(name: str, artifact_location: str | None = None) -> str:
    """Id of experiment ``name`` in the current store, created (with ``artifact_location``) if new."""
    import mlflow

    experiment = mlflow.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    location = Path(artifact_location).resolve().as_uri() if artifact_location else None
    try:
        return mlflow.create_experiment(name, artifact_location=location)
    except mlflow.exceptions.MlflowException:  # created meanwhile by a step running beside this one
        return mlflow.get_experiment_by_name(name).experiment_id


def params(cfg) -> dict:
    """Nested config -> ``{"a.b.c": str}`` with values of at most 6000 characters (MLflow's limit)."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    return {k: (json.dumps(v) if isinstance(v, (list, tuple)) else str(v))[:_MAX_PARAM_CHARS]
            for k, v in flatten(cfg).items()}


@contextlib.contextmanager
def _quiet():
    """Hide MLflow's "source can be interpreted in multiple ways" and integer-schema hints."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module=r"mlflow\..*")
        yield


@contextlib.contextmanager
def mlflow_run(cfg, run_dir: Path, *, run_name: str, tags: dict):
    """Start a run for a Hydra app config ``cfg`` (``logger.mlflow`` section); log params and config."""
    import mlflow
    from omegaconf import OmegaConf

    lcfg = cfg.logger.mlflow
    mlflow.set_tracking_uri(tracking_uri(lcfg.get("tracking_uri")))
    experiment_id(lcfg.experiment_name, lcfg.get("artifact_location"))
    mlflow.set_experiment(lcfg.experiment_name)
    with mlflow.start_run(run_name=lcfg.get("run_name") or run_name,
                          tags={**tags, **job_tags(), "run_dir": str(run_dir)}) as run:
        mlflow.log_params(params({k: v for k, v in cfg.items() if k != "hydra"}))
        with atomic_write(Path(run_dir) / "config.yaml") as tmp:
            tmp.write_text(OmegaConf.to_yaml(cfg, resolve=True))
        mlflow.log_artifact(str(Path(run_dir) / "config.yaml"))
        yield run


def lightning_logger(cfg, run):
    """Lightning ``MLFlowLogger`` writing into the already-open ``run``."""
    from lightning.pytorch.loggers import MLFlowLogger

    return MLFlowLogger(experiment_name=cfg.logger.mlflow.experiment_name,
                        tracking_uri=tracking_uri(cfg.logger.mlflow.get("tracking_uri")),
                        run_id=run.info.run_id, log_model=False)


def mlflow_dataset(path: Path, labels, manifest: dict):
    """A :class:`mlflow.data.pandas_dataset.PandasDataset` of the labels (target ``wear_mm``).

    The digest is the first 32 hex digits of the manifest's ``dataset_sha256`` (strain and
    labels), so two runs that used the same bytes log the same dataset. The schema is MLflow's, but
    "required" comes from a vectorised NaN check (MLflow's visits every value: 4.5 s for 98k rows).
    """
    import mlflow.data
    from mlflow.models import infer_signature
    from mlflow.types import ColSpec, Schema

    frame = labels.astype({c: str for c in labels.select_dtypes("category").columns})  # regime, cycle, ...
    with _quiet():
        out = mlflow.data.from_pandas(frame, source=str(Path(path).resolve()), targets="wear_mm",
                                      name=manifest["name"], digest=manifest["dataset_sha256"][:32])
        types = infer_signature(frame.head(256)).inputs
    missing = frame.isna().any()
    out.__dict__["schema"] = Schema([ColSpec(type=c.type, name=c.name, required=not bool(missing[c.name]))
                                     for c in types.inputs])  # PandasDataset.schema is a cached_property
    return out


def _log_input(dataset, context: str) -> None:
    """``mlflow.log_input``; again if a run beside this one registered the dataset meanwhile."""
    import mlflow

    with _quiet():
        try:
            mlflow.log_input(dataset, context=context)
        except mlflow.exceptions.MlflowException:  # the store's unique key: the retry links it
            time.sleep(0.5)
            mlflow.log_input(dataset, context=context)


def log_dataset_input(dataset, context: str = "training") -> None:
    """Link a :class:`learn.dataset.StrainDataset` (and its manifest) to the active run."""
    import mlflow

    _log_input(mlflow_dataset(dataset.path, dataset.labels, dataset.manifest), context)
    manifest = Path(dataset.path) / "manifest.json"
    if manifest.exists():
        mlflow.log_artifact(str(manifest), artifact_path="dataset")


def log_metrics(metrics: dict) -> None:
    """Log finite numbers of ``{set: {metric: value, "by_wear_mm": [...]}}`` as ``set/metric``."""
    import mlflow

    flat = {}
    for set_name, m in metrics.items():
        for k, v in m.items():
            if isinstance(v, (int, float)) and np.isfinite(v):
                flat[f"{set_name}/{k}"] = float(v)
        for row in m.get("by_wear_mm", []):
            for k in ("tread_depth_rmse_mm", "load_rmse_pct"):
                if np.isfinite(row[k]):
                    flat[f"{set_name}/wear_{row['bin']}mm/{k}"] = float(row[k])
    mlflow.log_metrics(flat)


def log_generation(cfg: dict, job, manifest: dict, labels, figure: Path, datacard: Path,
                   summary: dict, write_manifest) -> str:
    """Log one generation run; calls ``write_manifest(manifest)`` inside it. Returns the run id.

    ``cfg`` is the generation config's ``mlflow`` section: ``tracking_uri`` (see
    :func:`tracking_uri`), ``experiment`` and optional ``artifact_location`` for a new experiment.
    """
    import mlflow

    uri = tracking_uri(cfg.get("tracking_uri"))
    mlflow.set_tracking_uri(uri)
    exp = experiment_id(cfg.get("experiment") or "dataset-generation", cfg.get("artifact_location"))
    out = Path(job.out_dir)
    with mlflow.start_run(experiment_id=exp, run_name=f"generate-{manifest['name']}", tags=job_tags()) as run:
        mlflow.log_params({k: str(v)[:500] for k, v in flatten(job.data_config).items()})
        metrics = {"n_traces": manifest["n_traces"], "n_shards": job.n_shards,
                   "traces_generated": summary["generated"], "generation_s": summary["seconds"]}
        metrics.update({k: manifest[k] for k in ("n_drives", "n_tyres") if k in manifest})
        metrics.update({k: summary[k] for k in ("traces_per_s", "drives_per_s") if summary.get(k)})
        metrics.update({f"drives_wear_{w}mm": c for w, c in manifest.get("drives_per_wear_level", {}).items()})
        metrics.update({f"traces_wear_{w}mm": c for w, c in manifest["counts_per_wear_level"].items()})
        mlflow.log_metrics(metrics)
        mlflow.set_tags({"dataset.path": str(out.resolve()), "dataset.sha256": manifest["dataset_sha256"],
                         "dataset.plan_hash": job.plan_hash,
                         "git_commit": str(manifest["generator"].get("git_commit"))})
        _log_input(mlflow_dataset(out, labels, manifest), "generation")
        mlflow.log_artifact(str(figure), artifact_path="figures")
        mlflow.log_artifact(str(datacard))
        manifest["mlflow"] = {"tracking_uri": uri, "experiment_id": exp, "run_id": run.info.run_id}
        write_manifest(manifest)
        mlflow.log_artifact(str(out / "manifest.json"))
    return run.info.run_id


def log_model(family: str, model, inputs, outputs, *, pip_requirements: list[str]) -> None:
    """Log a trained model to the active run as ``model`` with a signature from an example.

    ``family`` ``cnn``: ``model`` is a torch module taking the packed input array ``inputs``;
    ``features``: a scikit-learn estimator (stored with skops) taking the feature frame ``inputs``.
    """
    from mlflow.models import infer_signature

    signature, example = infer_signature(inputs, outputs), inputs[:2]
    if family == "cnn":
        import mlflow.pytorch

        mlflow.pytorch.log_model(model, name="model", signature=signature, input_example=example,
                                 pip_requirements=pip_requirements)
        return
    import mlflow.sklearn

    sio = skops_io()
    trusted = [u for u in sio.get_untrusted_types(data=sio.dumps(model))
               if u.split(".")[0] in ("sklearn", "numpy", "scipy")]
    mlflow.sklearn.log_model(model, name="model", signature=signature, input_example=example,
                             serialization_format="skops", pip_requirements=pip_requirements,
                             skops_trusted_types=trusted)


def register_onnx(onnx_path, card: dict, *, name: str, uri: str | None = None,
                  experiment: str = "treadwear-export", example: dict | None = None,
                  python_model=None, card_file=None, alias: str | None = "champion",
                  tags: dict | None = None) -> dict:
    """Log an exported CNN as an MLflow model, register it under ``name`` and set ``alias`` on it.

    With ``python_model`` (the path of :mod:`learn.deploy.pyfunc_model`) the model is a pyfunc
    "models from code" that runs the input checks and resampling of ``treadwear-predict`` around
    the ONNX file (its artifacts: the ONNX file and ``card_file``, the package's code with it);
    without it, the plain ``mlflow.onnx`` flavour. The signature takes ``strain`` (-1, -1): any
    angle count, resampled. ``example`` (``{input name: array}``, a few traces) is the input
    example. The run is the training run ``card["mlflow_run_id"]`` when it exists in this store
    (the version then links to its training metrics), else a new run in ``experiment`` tagged with
    it. The version gets the tags ``tags`` (e.g. the held-out RMSE and the dataset hash) and the
    job id (:func:`job_tags`); ``alias`` (``champion``; None: none) then points at it
    (``models:/<name>@<alias>`` serves it). Returns ``{"name", "version", "model_uri", "alias_uri",
    "run_id", "tracking_uri"}``.
    """
    import mlflow
    import onnxruntime as ort
    from mlflow.models import infer_signature

    if not name or not str(name).strip():
        raise ValueError("registry.name must be a non-empty model name")
    if example is None:
        raise ValueError("register_onnx needs an input example {input name: array}")
    uri = tracking_uri(uri)
    mlflow.set_tracking_uri(uri)
    mlflow.set_registry_uri(uri)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    feeds = {k: np.asarray(v, np.float32) for k, v in example.items()}
    outs = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, feeds)))
    run_id = card.get("mlflow_run_id")
    client = mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)
    resume = None
    if run_id:
        try:
            resume = client.get_run(run_id).info.run_id
        except Exception:  # the training run lives in another store
            resume = None
    if resume is None:
        mlflow.set_experiment(experiment)
    with mlflow.start_run(run_id=resume, run_name=None if resume else f"export-{name}",
                          tags=None if resume else {"task": "export", "training_run_id": str(run_id),
                                                    **job_tags()}) as run:
        # Explicit requirements: MLflow would otherwise infer them in a subprocess (~10 s).
        requirements = [f"onnxruntime=={ort.__version__}", f"numpy=={np.__version__}"]
        with _quiet():
            if python_model is None:
                info = _log_onnx(onnx_path, infer_signature(feeds, outs), feeds, name, requirements)
            else:
                info = _log_pyfunc(onnx_path, card_file, python_model, feeds, name, requirements)
        mlflow.log_dict(card, "onnx_model_card/card.json")
        version = str(info.registered_model_version)
    for key, value in {**(tags or {}), **job_tags()}.items():
        client.set_model_version_tag(name, version, key, str(value))
    if alias:
        client.set_registered_model_alias(name, alias, version)
    return {"name": name, "version": int(version), "model_uri": f"models:/{name}/{version}",
            "alias_uri": f"models:/{name}@{alias}" if alias else None, "alias": alias,
            "run_id": run.info.run_id, "tracking_uri": uri}


def _log_onnx(onnx_path, signature, feeds, name, requirements):
    import mlflow.onnx
    import onnx

    return mlflow.onnx.log_model(onnx.load(str(onnx_path)), name="onnx_model", signature=signature,
                                 input_example=feeds, registered_model_name=name,
                                 onnx_execution_providers=["CPUExecutionProvider"],
                                 pip_requirements=[f"onnx=={onnx.__version__}", *requirements])


def _log_pyfunc(onnx_path, card_file, python_model, feeds, name, requirements):
    """The pyfunc of ``python_model`` (models from code) with the ONNX file, its card and ``learn/``."""
    import mlflow.pyfunc
    import pandas as pd
    import scipy
    from mlflow.models import ModelSignature
    from mlflow.types import Schema, TensorSpec

    if card_file is None or not Path(card_file).is_file():
        raise ValueError(f"the pyfunc model needs the card of {onnx_path}, got {card_file}")
    inputs = Schema([TensorSpec(np.dtype(np.float32), (-1, -1), "strain"),  # any angle count: resampled
                     TensorSpec(np.dtype(np.float32), (-1,), "pressure_kPa"),
                     TensorSpec(np.dtype(np.float32), (-1,), "speed_kmh")])
    # The card's file name must stay <stem>.card.json next to the model: load_model finds it so.
    return mlflow.pyfunc.log_model(
        name="model", python_model=str(python_model),
        artifacts={"model": str(onnx_path), "card": str(card_file)},
        code_paths=[str(Path(__file__).resolve().parent)], signature=ModelSignature(inputs=inputs),
        input_example=feeds, registered_model_name=name,
        pip_requirements=[*requirements, f"pandas=={pd.__version__}", f"scipy=={scipy.__version__}"])
