"""The real Hydra configs and entry points on a tiny dataset: every model family trains,
held-out levels never reach training, evaluation writes a report with the promised schema."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import open_dict

from learn.experiment.datamodule import WearDataModule
from learn.experiment.evaluate import evaluate
from learn.experiment.report import validate_report
from learn.experiment.splits import SplitIndices, WearLevelSplit
from learn.experiment.train import check_no_leak
from tests.helpers.training import HELD, TINY_CNN, _cfg, _train

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("model", ["cnn", "cnn_nll", "ridge", "gpr", "svr", "gbt"])
def test_train_every_family(model, tiny, tmp_path):
    s = _train(model, tiny, tmp_path)
    run_dir = Path(s["run_dir"])
    assert s["heldout"] == {"interpolation": [1.5, 3.0, 4.5], "extrapolation": [6.0]}
    assert not set(s["train_levels_mm"]) & set(HELD)
    for set_name in ("val", "interpolation", "extrapolation"):
        m = s["metrics"][set_name]
        assert np.isfinite(m["tread_depth_rmse_mm"]) and m["n_traces"] > 0
    name = "cnn.pt" if model.startswith("cnn") else f"{model}.skops"
    assert (run_dir / "model" / name).is_file()
    validate_report(json.loads((run_dir / "report.json").read_text()))
    for fig in ("parity.png", "error_by_wear.png", "learning_curve.png"):
        assert (run_dir / fig).stat().st_size > 1000
    # predictions of held-out sets contain exactly the held-out levels
    import pandas as pd

    pred = pd.read_parquet(run_dir / "predictions.parquet")
    assert set(pred.loc[pred.set == "extrapolation", "wear_mm"]) == {6.0}
    assert not set(pred.loc[pred.set == "val", "wear_mm"]) & set(HELD)
    if model == "cnn_nll":
        assert (pred["tread_depth_std_mm"] > 0).all()
    if model == "gpr":
        assert (pred["tread_depth_std_mm"] > 0).all()
    # MLflow: params, per-set metrics, the dataset input and a logged model
    import mlflow

    mlflow.set_tracking_uri(f"sqlite:///{tmp_path / 'mlflow.db'}")
    run = mlflow.get_run(s["mlflow_run_id"])
    assert "interpolation/tread_depth_rmse_mm" in run.data.metrics
    assert run.data.params["split.name"] == "wear_levels"
    assert run.inputs.dataset_inputs
    model_uri = f"runs:/{s['mlflow_run_id']}/model"
    loaded = mlflow.pyfunc.load_model(model_uri)
    assert loaded.metadata.signature is not None
    if model.startswith("cnn"):
        assert any(k.startswith("val/loss") for k in run.data.metrics)


def test_cnn_history_rows_hold_their_own_epochs_metrics(tiny, tmp_path):
    """Row k of the learning curve is epoch k's train and val metrics (they were a train epoch behind:
    row 1 without train/*, the last epoch's lost), as Lightning's logger has them per epoch."""
    import mlflow

    s = _train("cnn", tiny, tmp_path, ["trainer.max_epochs=3", "logger.mlflow.log_model=false"])
    rows = s["history"]
    assert [r["epoch"] for r in rows] == [1, 2, 3]
    assert json.loads((Path(s["run_dir"]) / "metrics.json").read_text())["history"] == rows
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    for key in ("train/loss", "train/tread_depth_rmse_mm", "val/loss"):  # val/*_rmse_*: also the final metrics
        logged = [m.value for m in sorted(client.get_metric_history(s["mlflow_run_id"], key),
                                          key=lambda m: m.step)]
        assert [r.get(key) for r in rows] == pytest.approx(logged, rel=1e-6), key


def test_a_step_limit_that_stops_inside_an_epoch_still_finishes_the_run(tiny, tmp_path):
    """``trainer.max_steps`` below one epoch (10 batches of tiny): the early stopping has no val/loss
    for that epoch (it failed there when it checked at the end of the training epoch); the run
    keeps its last weights and is scored and saved as any other."""
    s = _train("cnn", tiny, tmp_path, ["+trainer.max_steps=3", "logger=none"])
    assert [r["epoch"] for r in s["history"]] == [1] and "val/loss" not in s["history"][0]
    assert "train/loss" in s["history"][0]
    saved = json.loads((Path(s["run_dir"]) / "metrics.json").read_text())
    assert saved["metrics"]["interpolation"]["n_traces"] > 0 and (Path(s["run_dir"]) / "model" / "cnn.pt").is_file()


def test_loaders_never_see_heldout_levels(tiny):
    dm = WearDataModule(tiny, WearLevelSplit(), batch_size=64)
    dm.setup()
    held_depths = {round(10.76 - x, 3) for x in HELD}
    labels = dm.dataset.labels
    for loader, rows in ((dm.train_dataloader(), dm.indices.train), (dm.val_dataloader(), dm.indices.val)):
        seen = []
        for batch in loader:
            depths = {round(float(x), 3) for x in batch["targets"][:, 0]}
            assert not depths & held_depths
            # `index` is each trace's dataset row: its labels are the batch's targets
            np.testing.assert_array_equal(labels["tread_depth_mm"].to_numpy(np.float32)[batch["index"].numpy()],
                                          batch["targets"][:, 0].numpy())
            seen.append(batch["index"].numpy())
        assert sorted(np.concatenate(seen)) == sorted(rows)
    ext = {round(float(x), 3) for b in dm.heldout_dataloader("extrapolation") for x in b["targets"][:, 0]}
    assert ext == {round(10.76 - 6.0, 3)}
    # the leak check catches a contaminated split
    idx = dm.indices
    bad = SplitIndices(np.r_[idx.train, idx.heldout["interpolation"][:1]], idx.val, idx.heldout,
                       idx.heldout_levels_mm, idx.train_levels_mm)
    with pytest.raises(RuntimeError, match="held-out wear levels"):
        check_no_leak(dm.dataset.labels["wear_mm"].to_numpy(), bad, dm.split)


def test_loader_workers_and_determinism(tiny):
    import torch

    dm = WearDataModule(tiny, WearLevelSplit(), batch_size=50, num_workers=2, seed=3)
    a = torch.cat([b["targets"] for b in dm.train_dataloader()])
    b = torch.cat([b["targets"] for b in WearDataModule(tiny, WearLevelSplit(), batch_size=50,
                                                        seed=3).train_dataloader()])
    torch.testing.assert_close(a, b)  # workers re-open the memmap; same seeded order


def test_feature_models_train_without_torch_or_lightning(tiny, tmp_path):
    """A feature model's run (fit, predictions, report, figures, the skops file) loads neither torch
    nor Lightning: importing them was most of each feature model's start-up. skops's trusted
    types, listed while torch was kept out, are those of a scan with it."""
    from sklearn.utils import all_estimators
    from skops.io._utils import get_type_name

    code = ("import json, sys; from pathlib import Path; from tests.helpers.training import _train; "
            f"_train('ridge', {str(tiny)!r}, Path({str(tmp_path)!r}), ['logger=none']); "
            "from skops.io._trusted_types import SKLEARN_ESTIMATOR_TYPE_NAMES as names; "
            "print(json.dumps([sorted(m for m in ('torch', 'lightning') if m in sys.modules), names]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    loaded, trusted = json.loads(out.stdout.strip().splitlines()[-1])
    assert loaded == []
    assert "torch" in sys.modules  # this process's scan below may import the array-API shim for torch
    assert trusted == [get_type_name(c) for _, c in all_estimators() if get_type_name(c).startswith("sklearn.")]


#: The tests that share the trained runs below run on one xdist worker (pyproject: --dist loadgroup).
shared_runs = pytest.mark.xdist_group("train-shared-runs")


@pytest.fixture(scope="module")
def runs(tiny, tmp_path_factory):
    """A CNN and a ridge run (``logger=none``), read but never changed by the tests that use them."""
    tmp = tmp_path_factory.mktemp("runs")
    return {m: _train(m, tiny, tmp / m, ["logger=none"]) for m in ("cnn", "ridge")}


@shared_runs
def test_cnn_deterministic(runs, tiny, tmp_path):
    a = runs["cnn"]
    b = _train("cnn", tiny, tmp_path / "b", ["logger=none"])
    assert a["run_dir"] != b["run_dir"]
    assert a["metrics"]["interpolation"]["tread_depth_rmse_mm"] == \
        b["metrics"]["interpolation"]["tread_depth_rmse_mm"]


@shared_runs
def test_evaluate_writes_report_schema(runs, tiny, tmp_path):
    dirs = [runs[m]["run_dir"] for m in ("cnn", "ridge")]
    latest = tmp_path / "latest"
    cfg = _cfg("evaluate", tiny, tmp_path, [f"run_dirs=[{','.join(dirs)}]", f"latest_dir={latest}"],
               run_name="evaluate")
    with open_dict(cfg):
        cfg.hydra = None
    cfg.paths.output_dir = str(tmp_path / "evaluate")
    report = evaluate(cfg)
    on_disk = json.loads((latest / "report.json").read_text())
    validate_report(on_disk)
    assert on_disk["heldout"] == {"interpolation": [1.5, 3.0, 4.5], "extrapolation": [6.0]}
    for model in ("cnn", "ridge"):
        for set_name in ("interpolation", "extrapolation"):
            m = on_disk["models"][model][set_name]
            assert {"tread_depth_rmse_mm", "load_rmse_pct", "tread_depth_mae_mm",
                    "tread_depth_bias_mm", "tread_depth_p95_abs_error_mm", "load_rmse_N"} <= set(m)
            assert {r["bin"] for r in m["by_wear_mm"]} <= {"1.5", "3", "4.5", "6"}
            # the re-loaded models reproduce the training-time figures
            train_metrics = json.loads((Path(report["runs"][model]["run_dir"]) / "metrics.json")
                                       .read_text())["metrics"][set_name]
            assert m["tread_depth_rmse_mm"] == pytest.approx(train_metrics["tread_depth_rmse_mm"],
                                                            rel=1e-5)
    runs = json.loads((latest / "runs.json").read_text())
    assert Path(runs["models"]["cnn"]).name == "cnn.pt"
    md = (latest / "report.md").read_text()
    # a titled report (the old check, "report" in the text, only held through the tmp_path name)
    assert md.startswith("# ") and "held-out wear levels" in md.splitlines()[0]
    # report.md embeds every figure it names, next to it (relative links), also on the evaluate run
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", md)
    assert {f"figures/{m}_{f}" for m in ("cnn", "ridge") for f in
            ("parity.png", "error_by_wear.png", "learning_curve.png")} == set(links)
    assert all((latest / link).stat().st_size > 1000 for link in links)
    assert set(re.findall(r"`([\w/]+\.png)`", md)) <= set(links)  # no figure named but missing
    import mlflow

    client = mlflow.MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    run = client.search_runs([client.get_experiment_by_name("treadwear").experiment_id],
                             "tags.task = 'evaluate'")[0]
    assert {f.path for f in client.list_artifacts(run.info.run_id, "figures")} == set(links)


@shared_runs
def test_evaluate_refuses_other_heldout(runs, tiny, tmp_path):
    d = runs["ridge"]["run_dir"]
    cfg = _cfg("evaluate", tiny, tmp_path, [f"run_dirs=[{d}]", "split.heldout.interpolation=[2.0]",
                                             "logger=none"], run_name="evaluate")
    with open_dict(cfg):
        cfg.hydra = None
    cfg.paths.output_dir = str(tmp_path / "evaluate")
    with pytest.raises(ValueError, match="held-out levels"):
        evaluate(cfg)


def test_unreachable_tracking_store_fails_before_training(tiny, tmp_path):
    """Issue 11 case 9: the store is checked first (it was tried after the fit: 105 s of retries)."""
    import socket
    import time

    from learn.config import ConfigError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        uri = f"http://127.0.0.1:{s.getsockname()[1]}"
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=rf"^logger.mlflow.tracking_uri='{uri}': the tracking server is not "
                                          r"reachable .*; fix it or set logger=none"):
        _train("ridge", tiny, tmp_path, [f"logger.mlflow.tracking_uri={uri}"])
    assert time.monotonic() - t0 < 15 and not list(tmp_path.rglob("metrics.json"))


def test_bad_config_errors(tiny, tmp_path):
    with pytest.raises(Exception, match="data.batch_size"):
        _train("ridge", tiny, tmp_path, ["data.batch_size=0"])
    with pytest.raises(Exception, match="have no trace"):
        _train("ridge", tiny, tmp_path, ["split.heldout.interpolation=[1.25]"])


@pytest.mark.slow
def test_multirun_sweep_cli(tiny, tmp_path):
    """`-m model=cnn,ridge,gpr` through the real script."""
    cmd = [sys.executable, "scripts/train.py", "-m", "model=cnn,ridge,gpr", "experiment=tiny",
           *TINY_CNN[:0], f"data.path={tiny}", f"hydra.sweep.dir={tmp_path / 'multi'}",
           f"logger.mlflow.tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
           f"logger.mlflow.artifact_location={tmp_path / 'mlartifacts'}", "logger.mlflow.log_model=false"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = sorted((tmp_path / "multi").glob("*_*/metrics.json"))
    assert [json.loads(p.read_text())["name"] for p in runs] == ["cnn", "ridge", "gpr"]


@pytest.mark.slow
def test_optuna_sweep_of_the_cnn(tiny, tmp_path):
    """`-m experiment=cnn_optuna` runs the Optuna sweeper on the validation metric."""
    cmd = [sys.executable, "scripts/train.py", "-m", "experiment=cnn_optuna", "hydra.sweeper.n_trials=2",
           "hydra.sweeper.sampler.n_startup_trials=2", f"data.path={tiny}", "data.max_train_traces=200",
           "trainer.max_epochs=1", "trainer.enable_progress_bar=false", *TINY_CNN[:1],
           f"hydra.sweep.dir={tmp_path / 'optuna'}", f"logger.mlflow.tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}",
           f"logger.mlflow.artifact_location={tmp_path / 'mlartifacts'}"]  # not ./mlruns of the checkout
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert len(list((tmp_path / "optuna").glob("*_cnn/metrics.json"))) == 2
    best = (tmp_path / "optuna" / "optimization_results.yaml").read_text()
    assert "best_params" in best and "best_value" in best
