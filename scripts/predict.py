"""Predict tread depth [mm] and load [N] from strain traces (conf/predict.yaml, learn/deploy/runtime.py).

    python scripts/predict.py model=runs/latest/export/cnn.onnx \
        input=runs/latest/export/heldout_sample.npz output=runs/latest/export/predictions.csv

``input``: .npz with ``strain`` [N, K] (dimensionless), ``pressure_kPa`` [N], ``speed_kmh``
[N] (optional ``phi_rad`` [K]), or a .csv / .parquet table (``strain_0`` .. columns).
``output``: CSV, one row per trace: tread_depth_mm, load_N (and tread_depth_std_mm,
load_std_N where the model gives them), the inputs and ``out_of_training_range``.
Bad input exits with status 2 and one ``error:`` line; inputs outside the training ranges
print ``warning:`` lines (the predictions are still written).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from learn.config import CONF_DIR, ConfigError
from learn.deploy.schema import PredictConfig, load
from learn.io import atomic_write

# conf/ has a `model` config group (training), which would swallow `model=PATH`; so the app
# takes conf/predict.yaml through the ConfigStore, outside conf/'s search path.
ConfigStore.instance().store(name="predict_app", node=OmegaConf.load(CONF_DIR / "predict.yaml"))


def _write_drives(out: Path, frame) -> int:
    with atomic_write(out) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.6g")
    print(f"{len(frame)} drive(s) -> {out} (drive model, 90 % intervals)")
    for _, row in frame.head(10).iterrows():
        print(f"  drive {row['drive_id']}: tread depth {row['tread_depth_mm']:.2f} mm "
              f"[{row['tread_depth_lo_mm']:.2f}, {row['tread_depth_hi_mm']:.2f}] from {row['n_traces']} traces")
    return 0


def run(cfg: DictConfig) -> int:
    from learn.deploy.drive_runtime import is_drive_model, predict_drives, read_drive_ids
    from learn.deploy.inputs import OutOfRangeWarning, PredictInputError, read_inputs, validate_inputs
    from learn.deploy.runtime import load_model, predict_frame

    try:
        pc = load(cfg, PredictConfig)  # every setting checked (learn/deploy/schema.py)
        out = Path(pc.output)
        inputs = validate_inputs(read_inputs(pc.input), source=f"input={pc.input!r}")
        if is_drive_model(pc.model):  # drive.onnx: one row per drive
            ids = read_drive_ids(pc.input, len(inputs["strain"]))
            return _write_drives(out, predict_drives(pc.model, inputs, ids, pc.min_angles))
        model = load_model(pc.model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", OutOfRangeWarning)
            frame = predict_frame(model, inputs, min_angles=pc.min_angles)
    except (PredictInputError, ConfigError, OmegaConfBaseException) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    with atomic_write(out) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.6g")
    units = {"tread_depth_mm": "mm", "load_N": "N"}
    print(f"{len(frame)} trace(s) -> {out} ({model.kind} model, "
          f"{'with' if 'tread_depth_std_mm' in frame else 'without'} uncertainty)")
    for _, row in frame.head(10).iterrows():
        std = ""
        if "tread_depth_std_mm" in frame and row["tread_depth_std_mm"] == row["tread_depth_std_mm"]:
            std = f" (+- {row['tread_depth_std_mm']:.2f} mm, +- {row['load_std_N']:.0f} N)"
        truth = ""
        if "true_tread_depth_mm" in frame and "true_load_N" in frame:
            truth = (f"  [true {row['true_tread_depth_mm']:.2f} mm, "
                     f"{row['true_load_N']:.0f} N]")
        print(f"  trace {int(row['trace'])}: tread depth {row['tread_depth_mm']:.2f} "
              f"{units['tread_depth_mm']}, load {row['load_N']:.0f} {units['load_N']}{std}{truth}")
    return 0


@hydra.main(version_base="1.3", config_path=None, config_name="predict_app")
def main(cfg: DictConfig) -> None:
    missing = [k for k in ("model", "input", "output") if cfg._get_node(k)._is_missing()]
    if missing:
        print(f"error: {', '.join(missing)} required: python scripts/predict.py model=PATH "
              "input=PATH output=PATH.csv", file=sys.stderr)
        raise SystemExit(2)
    code = run(cfg)
    if code:
        raise SystemExit(code)


if __name__ == "__main__":
    main()
