"""Evaluation takes a training run's own predictions only where they are of the same traces; a
reloaded model reproduces them."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from omegaconf import open_dict

from learn.data import open_dataset
from learn.experiment.evaluate import evaluate, run_predictions
from tests.helpers.training import _cfg, _train


def _evaluate(tiny, tmp_path, run_dir, name):
    cfg = _cfg("evaluate", tiny, tmp_path, [f"run_dirs=[{run_dir}]", "logger=none"], run_name=name)
    with open_dict(cfg):
        cfg.hydra = None
    cfg.paths.output_dir = str(tmp_path / name)
    return evaluate(cfg)


def test_saved_predictions_are_reused_only_for_the_same_traces_and_the_reloaded_model_agrees(tiny, tmp_path,
                                                                                             monkeypatch):
    run = Path(_train("ridge", tiny, tmp_path, ["logger=none"])["run_dir"])
    saved = pd.read_parquet(run / "predictions.parquet")
    labels = open_dataset(tiny).labels
    sets = {s: saved.loc[saved.set == s, "trace_index"].to_numpy() for s in saved.set.unique()}
    assert run_predictions(run, labels, sets) is not None
    # another order of the traces, a set missing, a changed label (a regenerated dataset): predicted again
    first = next(iter(sets))
    assert run_predictions(run, labels, {first: sets[first][::-1], **{k: v for k, v in sets.items() if k != first}}) \
        is None
    assert run_predictions(run, labels, {first: sets[first]}) is None
    other = labels.copy()
    other.loc[int(sets[first][0]), "load_N"] += 1.0
    assert run_predictions(run, other, sets) is None
    older = tmp_path / "older_run"  # a file without the std columns (another layout): predicted again
    older.mkdir()
    saved.drop(columns=["tread_depth_std_mm", "load_std_N"]).to_parquet(older / "predictions.parquet")
    assert run_predictions(older, labels, sets) is None
    # without the file the saved model is reloaded and predicts: the same figures as the training run
    import learn.experiment.evaluate as ev

    def no_reload(run_dir):
        raise AssertionError(f"{run_dir}: reloaded although its predictions are of these traces")

    with monkeypatch.context() as m:
        m.setattr(ev, "load_predictor", no_reload)
        reused = _evaluate(tiny, tmp_path, run, "eval_reused")
    bare = tmp_path / "bare_run"
    shutil.copytree(run, bare)
    (bare / "predictions.parquet").unlink()
    (bare / "metrics.json").write_text((run / "metrics.json").read_text())
    reloaded = _evaluate(tiny, tmp_path, bare, "eval_reloaded")
    trained = json.loads((run / "metrics.json").read_text())["metrics"]
    for set_name in sets:
        for report in (reused, reloaded):
            assert report["models"]["ridge"][set_name]["tread_depth_rmse_mm"] == pytest.approx(
                trained[set_name]["tread_depth_rmse_mm"], rel=1e-9)
    a = pd.read_parquet(tmp_path / "eval_reused" / "predictions.parquet")
    b = pd.read_parquet(tmp_path / "eval_reloaded" / "predictions.parquet")
    pd.testing.assert_frame_equal(a, b)


def test_a_run_is_scored_on_its_own_validation_traces(tiny, tmp_path):
    """A run of split seed 1 evaluated with the default seed 0: its val set stays its own (a seed-0
    draw shared most of its traces with the run's training traces), the held-out sets are unchanged."""
    from learn.config import ConfigError

    run = Path(_train("ridge", tiny, tmp_path, ["logger=none", "seed=1", "split.val_fraction=0.2"])["run_dir"])
    trained = json.loads((run / "metrics.json").read_text())
    assert trained["split"] == {"name": "wear_levels", "seed": 1, "val_fraction": 0.2}
    own = pd.read_parquet(run / "predictions.parquet")
    report = _evaluate(tiny, tmp_path, run, "eval_seed0")
    scored = pd.read_parquet(tmp_path / "eval_seed0" / "predictions.parquet")
    for set_name in own.set.unique():
        assert list(scored.loc[scored.set == set_name, "trace_index"]) == \
            list(own.loc[own.set == set_name, "trace_index"]), set_name
        assert report["models"]["ridge"][set_name]["tread_depth_rmse_mm"] == pytest.approx(
            trained["metrics"][set_name]["tread_depth_rmse_mm"], rel=1e-9)
    # a run from before the split was saved: refused unless its predictions show the same val set
    older = tmp_path / "older_run"
    shutil.copytree(run, older)
    (older / "metrics.json").write_text(json.dumps({k: v for k, v in trained.items() if k != "split"}))
    with pytest.raises(ConfigError, match="does not record the run's split"):
        _evaluate(tiny, tmp_path, older, "eval_older")
