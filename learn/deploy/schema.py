"""The schema of ``conf/export.yaml`` and ``conf/predict.yaml`` (Hydra structured configs).

Types and closedness are checked by Hydra at composition (unknown key, wrong type: the full
key is named); :func:`load` builds the dataclasses, whose ``__post_init__`` checks the ranges
and the paths and raises :class:`learn.config.ConfigError` naming the key, before any work.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from ..config import ConfigError, integer, number

__all__ = ["ToleranceConfig", "RegistryConfig", "ExportConfig", "PredictConfig", "load"]


@dataclass
class ToleranceConfig:
    """``tolerance``: largest ONNX Runtime / .pt2 deviation from eager PyTorch allowed."""

    tread_depth_mm: float = 1.0e-3  # [mm]
    load_N: float = 0.5             # [N]

    def __post_init__(self):
        for key in ("tread_depth_mm", "load_N"):
            number(getattr(self, key), f"tolerance.{key}", 0, low_open=True)


@dataclass
class RegistryConfig:
    """``registry``: register ``cnn.onnx`` in MLflow under ``name`` and point ``alias`` at it."""

    enabled: bool = True
    name: str = "treadwear-cnn"
    alias: str | None = "champion"   # set on the new version after the parity check; null: none
    tracking_uri: str | None = None  # null: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db

    def __post_init__(self):
        if self.enabled and not str(self.name or "").strip():
            raise ConfigError("registry.name must be a non-empty model name (or registry.enabled=false)")
        alias = None if self.alias is None else str(self.alias)
        if alias is not None and (not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]{0,254}", alias)
                                  or alias.lower() == "latest" or re.fullmatch(r"[vV]\d+", alias)):
            raise ConfigError(f"registry.alias={self.alias!r} must be a name of letters, digits, '_' and '-' "
                              "(not 'latest', not v<number>, not starting with a digit), or null for none")


@dataclass
class ExportConfig:
    """``conf/export.yaml``."""

    run_dir: str = "runs/latest"   # runs/latest (runs.json) or one training run directory
    out_dir: str = MISSING
    cnn_name: str | None = None     # the CNN to export; null: "cnn" if present, else the first
    n_parity: int = 256             # held-out traces of the parity check [-]
    n_sample: int = 8               # held-out traces in heldout_sample.npz [-]
    quantize: bool = False          # also write cnn.int8.onnx
    seed: int = 0
    tolerance: ToleranceConfig = field(default_factory=ToleranceConfig)
    registry: RegistryConfig = field(default_factory=RegistryConfig)

    def __post_init__(self):
        if not Path(self.run_dir).is_dir():
            raise ConfigError(f"run_dir={self.run_dir!r} is not a directory; train first "
                              "(make run) or pass run_dir=<training run dir>")
        integer(self.n_parity, "n_parity", 1)
        integer(self.n_sample, "n_sample", 1)
        integer(self.seed, "seed", 0)


@dataclass
class PredictConfig:
    """``conf/predict.yaml``."""

    model: str = MISSING    # .onnx / .pt2 (CNN) or .skops (feature model with its card)
    input: str = MISSING    # .npz, .csv or .parquet of traces
    output: str = MISSING   # .csv, one row per trace; never the input itself
    min_angles: int = 256   # traces with fewer angles per revolution are refused [-]
    batch_size: int = 1024  # traces read and predicted at a time (memory does not grow with N) [-]
    allow_missing_card: bool = False  # predict with a model whose card is missing (no range checks)
    frontend: Any = None    # stream front end (learn/signal/settings.py) for a recording input
    tracker: str | None = None    # tracker.json: track each tyre over its drives (a drive model only)
    state_in: str | None = None   # tyre states to resume from (a state_out of an earlier run)
    state_out: str | None = None  # write the tyres' states after their last drive here (.json)

    def __post_init__(self):
        from ..signal import FrontEndSettings
        from .runtime import MODEL_SUFFIXES

        self.frontend_settings = FrontEndSettings.from_config(self.frontend)
        model = Path(self.model)
        if not model.is_file() or model.suffix not in MODEL_SUFFIXES:
            raise ConfigError(f"model={self.model!r} must be an existing {'/'.join(MODEL_SUFFIXES)} file")
        self._check_tracker()
        _writable("output", self.output, ".csv")
        _not_read("output", self.output, self._reads())
        integer(self.min_angles, "min_angles", 16)
        integer(self.batch_size, "batch_size", 1, 1 << 22)

    def _reads(self) -> dict:
        """The files the run reads, by key: never a path it writes."""
        from .card import card_path

        reads = {"input": self.input, "model": self.model, "model card": str(card_path(self.model)),
                 "tracker": self.tracker, "state_in": self.state_in}
        return {k: v for k, v in reads.items() if v is not None}

    def _check_tracker(self) -> None:
        if self.tracker is None:
            for key in ("state_in", "state_out"):
                if getattr(self, key) is not None:
                    raise ConfigError(f"{key} needs tracker=PATH (tyre states belong to the tracker)")
            return
        if not Path(self.tracker).is_file() or Path(self.tracker).suffix != ".json":
            raise ConfigError(f"tracker={self.tracker!r} must be an existing tracker .json file "
                              "(runs/latest/export/tracker.json from scripts/export.py)")
        if self.state_in is not None and not Path(self.state_in).is_file():
            raise ConfigError(f"state_in={self.state_in!r} does not exist (a state_out of an earlier run)")
        if self.state_out is not None:
            _writable("state_out", self.state_out, ".json")
            _not_read("state_out", self.state_out, {**self._reads(), "output": self.output})


def _same(a: Path, b: Path) -> bool:
    """One file under two names (the same path, or a hard or symbolic link)."""
    return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))


def _not_read(key: str, value: str, reads: dict) -> None:
    """Refuse an output path ``value`` that is one of the files the run reads (``reads``: key -> path)."""
    for other, path in reads.items():
        if _same(Path(value), Path(path)):
            raise ConfigError(f"{key}={value!r} is the {other} file {str(path)!r}; an input is never "
                              f"overwritten: choose another {key} path")


def _writable(key: str, value: str, suffix: str) -> None:
    """Refuse an output path that cannot be written, before any work (not after the predictions)."""
    out = Path(value)
    if out.suffix != suffix:
        raise ConfigError(f"{key}={value!r} must end in {suffix}")
    if out.is_dir():
        raise ConfigError(f"{key}={value!r} is an existing directory; give a file path ending in {suffix}")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise ConfigError(f"{key}={value!r}: directory {str(out.parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}={value!r}: directory {str(parent)!r} is not writable")
    if out.exists() and not os.access(out, os.W_OK):
        raise ConfigError(f"{key}={value!r} exists and is read-only")


ConfigStore.instance().store(name="export_schema", node=ExportConfig)
ConfigStore.instance().store(name="predict_schema", node=PredictConfig)


def load(cfg, schema: type):
    """A composed config -> the checked ``schema`` dataclass (``hydra`` node left out)."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    plain.pop("hydra", None)
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), plain))
