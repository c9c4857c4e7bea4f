"""Evaluate saved models on the held-out wear levels; one combined report (conf/evaluate.yaml).

    python scripts/evaluate.py run_dirs='[runs/train/runs/<cnn run>,runs/train/runs/<ridge run>]'
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from learn.cli import one_line_errors
from learn.config import CONF_DIR
from learn.experiment.evaluate import evaluate


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="evaluate")
@one_line_errors
def main(cfg: DictConfig) -> None:
    evaluate(cfg)


if __name__ == "__main__":
    main()
