"""The stream evaluation (learn/experiment/streams.py) end to end on tiny streams, with an untrained CNN."""

import numpy as np
import pytest
import torch

from learn.dataset.generate import compose_drives_config, run
from learn.dataset.reader import open_dataset
from learn.experiment.drives import fit_drive_estimators
from learn.experiment.report import STREAM_KEYS
from learn.experiment.streams import evaluate_streams
from learn.models.cnn import StrainCNN
from tests.helpers.runs import N_ANGLES, NET_CONFIG

LEVELS = [0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0]
HELDOUT = {"interpolation": [1.5, 3.0], "extrapolation": [6.0]}


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    out = tmp_path_factory.mktemp("st") / "s"
    run(compose_drives_config([f"out_dir={out}", "n_drives=8", "seed=9", "tyres.drives_per_tyre=1",
                               "drive.duration_s=30",
                               f"storage.n_angles={N_ANGLES}", "storage.drives_per_shard=4", "stream=true",
                               "sampling.wear_levels_mm.values=[" + ",".join(map(str, LEVELS)) + "]", "workers=1",
                               "progress=false", "mlflow.enabled=false"]))
    ds = open_dataset(out)
    torch.manual_seed(0)
    net = StrainCNN(**NET_CONFIG)
    lab = ds.labels
    net.fit_normalisation(np.asarray(ds.strain[:], np.float32), lab["pressure_kPa"].to_numpy(np.float32),
                          lab["speed_kmh"].to_numpy(np.float32), lab[["tread_depth_mm", "load_N"]].to_numpy(np.float32))
    train = [x for x in LEVELS if x not in {1.5, 3.0, 6.0}]
    fitted = fit_drive_estimators(ds, net.eval(), train, duration_s=30)
    return evaluate_streams(out, net, fitted, HELDOUT, duration_s=30), fitted


def test_the_stream_section_has_its_figures(evaluated):
    res, fitted = evaluated
    assert set(STREAM_KEYS) <= set(res)
    assert res["n_streams"] == 8 and res["n_drives"] == 3  # detection on every stream, estimates on held-out tyres
    assert res["detection_precision"] > 0.99 and res["detection_recall"] > 0.99
    assert 0 < res["timing_error_deg_rms"] < 0.1 and res["realtime_factor"] > 0  # against the passage reference
    assert res["trigger"] == "passage" and res["timing_error_vs_contact_centre_deg_rms"] > res["timing_error_deg_rms"]
    assert res["estimator"] == fitted["estimator"]
    for name in ("fusion", "learned"):
        by = res["by_estimator"][name]
        assert set(by) == {"streams", "streams_true_reference", "streams_at_ideal_times",
                           "streams_at_ideal_times_true_speed", "ideal"}
        assert np.isfinite(by["streams"]["rmse_vs_ideal_mm"]) and 0 <= by["ideal"]["coverage_90"] <= 1
    assert res["revolutions_per_drive"] > res["ideal_revolutions_per_drive"]  # every revolution vs 1 Hz records
