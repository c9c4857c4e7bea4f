"""What a training or an evaluation job reads and where it writes, without the training stack.

:func:`open_checked` opens the dataset and checks the label columns the learning code needs;
:func:`run_dir_of` is the job's output directory. Evaluation imports these and never Lightning
(about 4 s of import on a 2-core machine, on the critical path of ``make run``).
"""

from __future__ import annotations

from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ..config import ConfigError
from ..dataset.reader import open_dataset

__all__ = ["open_checked", "run_dir_of"]

_REQUIRED_LABELS = ("wear_mm", "tread_depth_mm", "load_N", "pressure_kPa", "speed_kmh", "slip_ratio")


def open_checked(path, verify: bool = False):
    """``open_dataset(path, verify)`` plus a check of the label columns the learning code needs.

    ``verify``: the checksums of every file, once per dataset (``data.verify_checksums``).
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"data.path {str(path)!r} does not exist; generate it with "
                         "`python scripts/generate.py out_dir=...`")
    ds = open_dataset(path, verify=verify)
    missing = [c for c in _REQUIRED_LABELS if c not in ds.labels.columns]
    if missing:
        raise ConfigError(f"dataset {path} labels lack column(s) {missing}")
    if ds.strain.ndim != 2 or ds.strain.shape[0] != len(ds.labels):
        raise ConfigError(f"dataset {path}: strain shape {ds.strain.shape} does not match "
                         f"{len(ds.labels)} label rows")
    return ds


def run_dir_of(cfg: DictConfig) -> Path:
    """Hydra's output dir (Hydra 1.3 does not chdir); ``paths.output_dir`` outside Hydra."""
    if HydraConfig.initialized():
        return Path(HydraConfig.get().runtime.output_dir)
    return Path(cfg.paths.output_dir)
