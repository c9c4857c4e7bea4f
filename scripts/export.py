"""Export the trained models for deployment (conf/export.yaml, learn/deploy/export_run.py).

    python scripts/export.py                                  # runs/latest -> runs/latest/export
    python scripts/export.py run_dir=runs/train/runs/<stamp>_cnn registry.enabled=false

Writes cnn.onnx, cnn.pt2, cnn.int8.onnx, cnn.card.json, heldout_sample.npz and the feature
models (<name>.skops + card) into out_dir, checks ONNX / .pt2 parity against eager PyTorch on
held-out traces, and registers cnn.onnx in the MLflow registry (registry.name).
"""

from __future__ import annotations

import dataclasses
import json
import sys

import hydra
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from learn.config import CONF_DIR, ConfigError
from learn.deploy.schema import ExportConfig, load


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="export")
def main(cfg: DictConfig) -> None:
    try:  # every setting is checked (learn/deploy/schema.py) before any work
        ec = load(cfg, ExportConfig)
    except (ConfigError, OmegaConfBaseException) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2) from None
    from learn.deploy.export_run import export_run

    registry = ({"name": ec.registry.name, "tracking_uri": ec.registry.tracking_uri}
                if ec.registry.enabled else None)
    try:
        summary = export_run(ec.run_dir, ec.out_dir, cnn_name=ec.cnn_name, registry=registry,
                             n_parity=ec.n_parity, n_sample=ec.n_sample, quantize=ec.quantize,
                             seed=ec.seed, tolerance=dataclasses.asdict(ec.tolerance))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
