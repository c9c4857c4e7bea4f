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

import hydra
from omegaconf import DictConfig

from learn.cli import one_line_errors
from learn.config import CONF_DIR
from learn.deploy.schema import ExportConfig, load


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="export")
@one_line_errors
def main(cfg: DictConfig) -> None:
    ec = load(cfg, ExportConfig)  # every setting is checked (learn/deploy/schema.py) before any work
    from learn.deploy.export_run import export_run

    registry = ({"name": ec.registry.name, "tracking_uri": ec.registry.tracking_uri}
                if ec.registry.enabled else None)
    summary = export_run(ec.run_dir, ec.out_dir, cnn_name=ec.cnn_name, registry=registry,
                         n_parity=ec.n_parity, n_sample=ec.n_sample, quantize=ec.quantize,
                         seed=ec.seed, tolerance=dataclasses.asdict(ec.tolerance))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
