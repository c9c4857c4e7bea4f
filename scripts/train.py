"""Train one model and evaluate it on the held-out wear levels (conf/train.yaml).

    python scripts/train.py model=cnn
    python scripts/train.py -m model=cnn,ridge,gpr,svr,gbt
    python scripts/train.py -m experiment=cnn_optuna
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from learn.cli import one_line_errors
from learn.config import CONF_DIR
from learn.experiment.train import train


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
@one_line_errors
def main(cfg: DictConfig) -> float | None:
    summary = train(cfg)
    if not summary:  # non-zero DDP rank
        return None
    set_name, metric = cfg.optimized_metric.split("/", 1)
    return float(summary["metrics"][set_name][metric])


if __name__ == "__main__":
    main()
