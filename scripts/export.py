"""Export the trained models for deployment (conf/export.yaml, learn/deploy/export_run.py).

    python scripts/export.py                                  # runs/latest -> runs/latest/export
    python scripts/export.py run_dir=runs/train/runs/<stamp>_cnn registry.enabled=false

Writes cnn.onnx, cnn.pt2, cnn.int8.onnx, cnn.card.json, heldout_sample.npz and the feature
models (<name>.skops + card) into out_dir, checks ONNX / .pt2 parity against eager PyTorch on
held-out traces, and registers cnn.onnx in the MLflow registry (registry.name).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from learn.config import CONF_DIR


def _check(cfg: DictConfig) -> None:
    """Refuse bad settings before any work (message names the key and its valid range)."""
    run_dir = Path(cfg.run_dir)
    if not run_dir.is_dir():
        raise SystemExit(f"error: run_dir={str(run_dir)!r} is not a directory; train first "
                         "(make run) or pass run_dir=<training run dir>")
    for key in ("n_parity", "n_sample"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise SystemExit(f"error: {key} must be an integer >= 1, got {v!r}")
    for key in ("tread_depth_mm", "load_N"):
        v = cfg.tolerance[key]
        if not isinstance(v, (int, float)) or not v > 0:
            raise SystemExit(f"error: tolerance.{key} must be a number > 0, got {v!r}")
    if cfg.registry.enabled and not str(cfg.registry.name or "").strip():
        raise SystemExit("error: registry.name must be a non-empty model name "
                         "(or registry.enabled=false)")


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="export")
def main(cfg: DictConfig) -> None:
    _check(cfg)
    from learn.deploy.export_run import export_run

    registry = ({"name": cfg.registry.name, "tracking_uri": cfg.registry.tracking_uri}
                if cfg.registry.enabled else None)
    try:
        summary = export_run(cfg.run_dir, cfg.out_dir, cnn_name=cfg.cnn_name, registry=registry,
                             n_parity=cfg.n_parity, n_sample=cfg.n_sample, quantize=cfg.quantize,
                             seed=cfg.seed, tolerance=OmegaConf.to_container(cfg.tolerance))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
