"""A drive model directory and drive inputs, as the predict tests of drives and tyres use them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd


def drive_model_dir(exp: dict, d: Path, **card) -> Path:
    """drive.onnx of the export's CNN in ``d``, its card (new depth 8 mm, plus ``card``) and a tracker."""
    from learn.deploy.export import export_drive_onnx
    from learn.models.drive import DriveFusion
    from learn.models.drive_graph import DriveGraph
    from learn.models.tracker import TrackerConfig, TyreTracker

    export_drive_onnx(DriveGraph(exp["net"], DriveFusion()).eval(), d / "drive.onnx")
    (d / "drive.card.json").write_text(json.dumps({"new_depth_mm": 8.0, **card}))
    TyreTracker(TrackerConfig(new_depth_mm=8.0, tyre_std_mm=0.3)).save(d / "tracker.json")
    return d


def drives_file(sample: dict, path: Path, **change) -> Path:
    """The sample's 8 traces as 4 drives of 2 tyres (``change``: arrays replaced), saved to ``path``
    (.npz, or .csv with one column per strain angle)."""
    arrays = {**sample, "drive_id": np.repeat(np.arange(4), 2), "tyre_id": np.repeat(np.arange(2), 4),
              "odometer_km": np.array([0, 0, 500, 500, 0, 0, 800, 800], float), **change}
    if path.suffix == ".csv":
        frame = pd.DataFrame(arrays["strain"], columns=[f"strain_{i}" for i in range(arrays["strain"].shape[1])])
        for k in ("pressure_kPa", "speed_kmh", "drive_id", "tyre_id", "odometer_km"):
            frame.insert(0, k, arrays[k])
        frame.to_csv(path, index=False)
    else:
        np.savez(path, **arrays)
    return path


def assert_one_error(code: int, err: str, needle: str) -> None:
    """predict exited 2 with one line, ``error: ...``, that holds ``needle``."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], err
