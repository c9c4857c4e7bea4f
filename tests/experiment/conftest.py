"""Fixtures of the experiment tests, each built once per test run.

``tiny``: a real generated dataset of 520 traces. ``drive_life``: one drive evaluation of a tiny
NLL CNN with a life dataset (report sections ``drives`` and ``life``); ``drive_life_export``: its
export. Used by test_drives.py and test_life.py, whose tests share one xdist worker
(``xdist_group``) so that each is made once; the tests of the export are end-to-end ones of
`make test-slow`."""

import pytest
from omegaconf import open_dict

from learn.data import make_tiny_dataset
from tests.helpers.shared import shared_dir
from tests.helpers.training import DRIVES, DRIVES_SEED, LIFE


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    root = shared_dir(tmp_path_factory, "tiny520", lambda p: make_tiny_dataset(
        p / "tiny", n_traces=520, seed=5, n_angles=256, shard_size=256))
    return root / "tiny"


@pytest.fixture(scope="session")
def drive_life(tiny, tmp_path_factory):
    """Drive data (:data:`DRIVES`), a life dataset of 6 other tyres, a tiny NLL CNN trained on ``tiny``,
    ``evaluate`` with ``drives.path`` (report length 300 s) and ``life.path``: a dict of ``tmp`` (the
    root), ``drives``, ``life``, ``latest`` and ``report`` (evaluate's return value)."""
    from learn.data import make_tiny_life_dataset
    from learn.dataset.generate import compose_drives_config, run
    from learn.experiment.evaluate import evaluate
    from tests.helpers.training import _cfg, _train

    tmp = tmp_path_factory.mktemp("drive_life")
    drives, life = tmp / "drives", tmp / "life"
    run(compose_drives_config([f"out_dir={drives}", f"seed={DRIVES_SEED}", *DRIVES, "mlflow.enabled=false",
                               "progress=false", "workers=1"]))
    make_tiny_life_dataset(life, n_tyres=6, seed=12, duration_s=60.0, drives_per_shard=8, overrides=LIFE)
    run_dir = _train("cnn_nll", tiny, tmp, ["logger=none"])["run_dir"]
    latest = tmp / "latest"
    cfg = _cfg("evaluate", tiny, tmp, [f"run_dirs=[{run_dir}]", f"latest_dir={latest}", f"drives.path={drives}",
                                       "drives.model=cnn_nll", "drives.duration_s=300", f"life.path={life}",
                                       "life.n_plot_tyres=2", "logger=none"], run_name="evaluate")
    with open_dict(cfg):
        cfg.hydra = None
    cfg.paths.output_dir = str(tmp / "evaluate")
    report = evaluate(cfg)
    return {"tmp": tmp, "drives": drives, "life": life, "latest": latest, "report": report}


@pytest.fixture(scope="session")
def drive_life_export(drive_life):
    """``export_run`` of ``drive_life``'s ``latest`` dir: (the export dir, its summary)."""
    from learn.deploy.export_run import export_run

    out = drive_life["tmp"] / "export"
    summary = export_run(drive_life["latest"], out, registry=None, n_parity=16, quantize=False, tolerance={
        "tread_depth_mm": 1e-3, "load_N": 0.5}, log=lambda *_: None)
    return out, summary
