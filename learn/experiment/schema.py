"""The schema of ``conf/train.yaml`` and ``conf/evaluate.yaml`` (Hydra structured configs).

The top level, the metric bins and the MLflow logger are typed and closed: an unknown key or a
wrong type fails at composition with its full key, and :func:`check` runs the range checks of
the dataclasses before any work. The sections that are ``_target_`` objects (``data``,
``split``, ``model``, ``trainer``, ``callbacks``) are checked by the objects they build, whose
errors name the key: :class:`learn.experiment.wear_data.WearData`,
:class:`learn.experiment.splits.WearLevelSplit`, :class:`learn.models.cnn.StrainCNN`; the
``trainer`` and ``model`` options those objects only meet after the dataset is opened (or that
Lightning would misread: ``max_epochs=-1`` is "no limit") are checked here, up front
(:func:`check_trainer`, :func:`check_model`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from ..config import ConfigError, boolean, integer, number

__all__ = ["MetricsConfig", "MlflowLoggerConfig", "LoggerConfig", "TrainConfig", "EvaluateConfig", "DrivesConfig",
           "LifeConfig", "TrackerSettings", "check", "check_trainer", "check_model"]


@dataclass
class MetricsConfig:
    """``evaluate``: breakdown bins of every report."""

    slip_bins: list[float] = MISSING    # slip-ratio bin edges [-], increasing
    load_bins_N: list[float] = MISSING  # load bin edges [N], increasing

    def __post_init__(self):
        for key in ("slip_bins", "load_bins_N"):
            if getattr(self, key) == MISSING:  # the schema's own default, before composition
                continue
            edges = np.asarray(getattr(self, key), float)
            if edges.size < 2 or np.any(np.diff(edges) <= 0):
                raise ConfigError(f"evaluate.{key} must be at least two increasing bin edges, "
                                  f"got {edges.tolist()}")


@dataclass
class MlflowLoggerConfig:
    """``logger.mlflow``: one MLflow run per job (``learn.tracking``)."""

    tracking_uri: str | None = None       # null: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db
    experiment_name: str = "treadwear"
    artifact_location: str | None = None  # artifact root of a new experiment
    run_name: str | None = None           # null: <model>-<split>
    log_model: bool = True                # log the model with a signature

    def __post_init__(self):
        if not self.experiment_name.strip():
            raise ConfigError("logger.mlflow.experiment_name must be a non-empty name")


@dataclass
class LoggerConfig:
    """``logger``: ``mlflow`` settings, or null (``logger=none``) for no tracking."""

    mlflow: MlflowLoggerConfig | None = None


@dataclass
class _Common:
    task_name: str = MISSING
    seed: int = 0                # root of every random draw
    torch_threads: int | None = 2  # intra-op threads; null: torch's default
    paths: Any = MISSING
    data: Any = MISSING
    split: Any = MISSING
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    evaluate: MetricsConfig = field(default_factory=MetricsConfig)

    def __post_init__(self):
        integer(self.seed, "seed", 0, 2**32 - 1)
        if self.torch_threads is not None:
            integer(self.torch_threads, "torch_threads", 1, 1024)


@dataclass
class TrainConfig(_Common):
    """``conf/train.yaml``."""

    model: Any = MISSING
    callbacks: Any = None
    trainer: Any = MISSING
    optimized_metric: str = "val/tread_depth_rmse_mm"  # a validation metric, never a held-out one

    def __post_init__(self):
        super().__post_init__()
        if not str(self.optimized_metric).startswith("val/"):
            raise ConfigError(f"optimized_metric must be a validation metric (val/...), got "
                              f"{self.optimized_metric!r}: held-out levels never steer a sweep")


@dataclass
class DrivesConfig:
    """``drives``: drive-level evaluation (``learn/experiment/drives.py``); ``path`` null: off."""

    path: str | None = None     # drive dataset to evaluate on (its tyres at the held-out levels)
    train_path: str | None = None  # drives to fit the drive estimators on (training levels); null: path
    model: str = "cnn_nll"      # the evaluated CNN with a Gaussian-NLL head
    duration_s: float = 600.0   # default drive length of the report [s]
    val_fraction: float = 0.2   # share of the fitting tyres that calibrate the intervals [-]
    robustness_path: str | None = None  # drives of tyres outside the training spread (mismatch)
    heldout_vehicle_classes: Any = None   # vehicle classes never fitted (list), evaluated as held out
    heldout_wheel_positions: Any = None   # wheel positions never fitted (list)
    invariance_paths: Any = None          # two drive datasets of the same seed on two fleets (list)
    stream_path: str | None = None  # drives with continuous gauge signals (stream=true): the front end

    def __post_init__(self):
        if self.duration_s not in (60, 300, 600, 1800):
            raise ConfigError(f"drives.duration_s must be one of 60, 300, 600, 1800 s, got {self.duration_s}")
        if not 0.05 <= self.val_fraction <= 0.5:
            raise ConfigError(f"drives.val_fraction must be in [0.05, 0.5], got {self.val_fraction}")
        for key in ("path", "train_path", "robustness_path"):  # before any model is evaluated
            value = getattr(self, key)
            if value is not None and not (Path(str(value)) / "manifest.json").is_file():
                raise ConfigError(f"drives.{key}={value!r} is not a finished dataset (no manifest.json); make "
                                  "one with treadwear-generate --config-name generate_drives, or set it to null")


@dataclass
class TrackerSettings:
    """``life.tracker``: the tyre tracker's priors and limits (``learn/models/tracker.py``, ``TrackerConfig``)."""

    limits_wear_mm: list[float] = field(default_factory=lambda: [5.0, 6.4])  # wear limits [mm]; first: the life
    rate_prior_mm_per_1000km: list[float] = field(default_factory=lambda: [0.12, 0.06])  # mean, std [mm / 1000 km]
    rate_deviation_std_mm_per_1000km: float = 0.015  # stationary std of the rate around the tyre's mean
    rate_correlation_km: float = 10000.0             # correlation length of that deviation [km]
    new_depth_std_mm: float = 0.0                    # uncertainty of the new depth [mm]
    installed_depth_std_mm: float = 0.1              # uncertainty of a given installed depth [mm]
    uninstalled_wear_mm: float = 3.0                 # without installation: prior wear at the first drive [mm]
    uninstalled_wear_std_mm: float = 3.0             # ... and its std [mm]
    min_drive_std_mm: float = 0.02                   # floor of a drive's independent error [mm]


@dataclass
class LifeConfig:
    """``life``: tyre-life tracking (``learn/experiment/life.py``); ``path`` null: off."""

    path: str | None = None     # life dataset (scripts/generate.py --config-name generate_life)
    window: float = 0.05        # drives within this life fraction of 0.25 / 0.5 / 0.75 are scored [-]
    calibration_fraction: float = 0.5  # share of the life tyres that fit the tracker's error model [-]
    n_plot_tyres: int = 4       # tyres in life_tracks.png [-]
    tracker: TrackerSettings = field(default_factory=TrackerSettings)

    def __post_init__(self):
        if not 0 < self.window <= 0.125:
            raise ConfigError(f"life.window must be in (0, 0.125], got {self.window}")
        integer(self.n_plot_tyres, "life.n_plot_tyres", 1, 16)
        if not 0.1 <= self.calibration_fraction <= 0.9:
            raise ConfigError(f"life.calibration_fraction must be in [0.1, 0.9], got {self.calibration_fraction}")
        from ..models.tracker import TrackerConfig

        settings = {k: tuple(v) if isinstance(v, list) else v for k, v in vars(self.tracker).items()}
        try:  # the ranges, with a placeholder new depth and tau (known once the drive model is loaded)
            TrackerConfig(new_depth_mm=10.76, tyre_std_mm=0.2, **settings)
        except ValueError as err:
            raise ConfigError(str(err).replace("tracker.", "life.tracker.")) from None


@dataclass
class EvaluateConfig(_Common):
    """``conf/evaluate.yaml``."""

    run_dirs: Any = MISSING        # training run directories (list or comma-separated)
    latest_dir: str | None = None  # also write the report here (runs/latest)
    drives: DrivesConfig = field(default_factory=DrivesConfig)
    life: LifeConfig = field(default_factory=LifeConfig)


ConfigStore.instance().store(name="train_schema", node=TrainConfig)
ConfigStore.instance().store(name="evaluate_schema", node=EvaluateConfig)


def check(cfg, schema: type) -> None:
    """Run the schema's range checks on a composed config (the ``hydra`` node is left out)."""
    plain = OmegaConf.to_container(cfg, resolve=False)
    plain.pop("hydra", None)
    node = OmegaConf.merge(OmegaConf.structured(schema), plain)
    if schema is TrainConfig:  # the `_target_` sections below are not typed: their ranges here
        check_trainer(cfg.get("trainer"))
        check_model(cfg.get("model"))
    for key in ("paths", "data", "split", "model", "callbacks", "trainer", "run_dirs"):
        if key in node:  # `_target_` sections and paths keep their interpolations unresolved here
            node[key] = None
    OmegaConf.to_object(node)


def _optional(section, key, check):
    """``check(value, full key)`` where ``section`` sets ``key`` (null keeps Lightning's default)."""
    value = section.get(key) if section is not None else None
    if value is not None:
        check(value, key)


def check_trainer(trainer) -> None:
    """Ranges of the ``trainer`` keys of ``conf/trainer/*.yaml`` (``lightning.pytorch.Trainer``)."""
    if trainer is None:
        return
    max_epochs = integer(trainer.get("max_epochs"), "trainer.max_epochs", 1)  # Lightning: -1 is no limit
    _optional(trainer, "min_epochs", lambda v, k: integer(v, f"trainer.{k}", 0, max_epochs))
    for key, low in (("num_nodes", 1), ("accumulate_grad_batches", 1), ("log_every_n_steps", 1),
                     ("num_sanity_val_steps", -1)):  # -1: every validation batch
        _optional(trainer, key, lambda v, k, low=low: integer(v, f"trainer.{k}", low))
    _optional(trainer, "gradient_clip_val", lambda v, k: number(v, f"trainer.{k}", 0))
    for key in ("enable_progress_bar", "enable_model_summary", "sync_batchnorm"):
        _optional(trainer, key, lambda v, k: boolean(v, f"trainer.{k}"))


def check_model(model) -> None:
    """Ranges of the ``model`` options that are only read after the dataset is opened."""
    if model is None:
        return
    _optional(model, "max_train_traces", lambda v, k: integer(v, f"model.{k}", 2))
    _optional(model, "smooth_samples", lambda v, k: integer(v, f"model.{k}", 1))
    _optional(model, "cross_validate", lambda v, k: boolean(v, f"model.{k}"))
    for f in model.get("learning_curve_fractions") or []:
        number(f, "model.learning_curve_fractions", 0, 1, low_open=True, high_open=True)
    if model.get("estimator") is not None:  # the factories check their keys; building one is cheap
        from hydra.utils import instantiate

        instantiate(model.estimator)
    opt = (model.get("module") or {}).get("optimizer") or {}
    _optional(opt, "lr", lambda v, k: number(v, f"model.module.optimizer.{k}", 0, low_open=True))
    _optional(opt, "weight_decay", lambda v, k: number(v, f"model.module.optimizer.{k}", 0))
    weights = (model.get("module") or {}).get("target_weights")
    if weights is not None:
        weights = [number(w, "model.module.target_weights", 0) for w in weights]
        if len(weights) != 2 or sum(weights) <= 0:
            raise ConfigError("model.module.target_weights must be two weights >= 0 (tread_depth_mm, load_N) "
                              f"with a positive sum, got {weights}")
    _optional(model.get("net"), "hidden", lambda v, k: integer(v, f"model.net.{k}", 1))
