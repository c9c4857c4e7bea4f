"""DDP for real: ``scripts/train.py trainer=ddp_cpu`` trains the CNN in 2 processes (gloo).

Checked on the run: each rank reads a disjoint half of the training and validation traces, the
epoch RMSE is synchronised over both ranks (torchmetrics), one checkpoint and one MLflow run
come out, and the trained weights equal those of a single-process run that takes the same
optimiser steps (one process, ``accumulate_grad_batches=2`` over the same batches).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from learn.experiment.datamodule import WearDataModule
from learn.experiment.splits import WearLevelSplit
from tests.helpers import ROOT
from tests.helpers.ddp import rank_shards
from tests.helpers.mlflow_store import seed_store
from tests.helpers.training import TINY_CNN, _cfg, _train

#: One worker runs this module: its fixture is set up once (pyproject: --dist loadgroup). Three
#: processes that each import the training stack: `make test-slow` (CI runs it after `make test`).
pytestmark = [pytest.mark.xdist_group("ddp"), pytest.mark.slow]
N_TRAIN, BATCH = 256, 32  # per rank: 128 traces, 4 batches; 4 optimiser steps of 64 traces
COMMON = [*TINY_CNN, f"data.max_train_traces={N_TRAIN}", f"data.batch_size={BATCH}", "torch_threads=1"]
#: Trained weights of the DDP run vs the one-process run [weight units]: room for float32
#: rounding of the gloo all-reduce vs accumulation over 4 AdamW steps (measured: 0, bitwise equal).
WEIGHT_ATOL = 1e-6
#: Held-out tread-depth RMSE of the two runs, relative. Not exact: BatchNorm running statistics
#: are per process (SyncBatchNorm needs GPUs) and rank 0's, from its 4 batches, are saved, while
#: the one process updates them on all 8 (measured: 8e-5; one process at batch 64 without the
#: DDP order: 4e-3).
HELDOUT_RTOL = 1e-3


@pytest.fixture(scope="module")
def ddp_run(tiny, tmp_path_factory):
    """The real script with the 2-process CPU trainer, a sqlite store and the trace recorder."""
    root = tmp_path_factory.mktemp("ddp")
    run_dir = root / "run"
    cmd = [sys.executable, "scripts/train.py", "trainer=ddp_cpu", "model=cnn", "experiment=tiny", *COMMON,
           f"data.path={tiny}", f"hydra.run.dir={run_dir}",
           f"logger.mlflow.tracking_uri=sqlite:///{root / 'mlflow.db'}",
           f"logger.mlflow.artifact_location={root / 'mlartifacts'}",
           "+callbacks.record._target_=tests.helpers.ddp.RecordTraces",
           f"+callbacks.record.out_dir={run_dir / 'traces'}"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    env.pop("MLFLOW_TRACKING_URI", None)
    seed_store(root / "mlflow.db")
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]
    ranks = [dict(np.load(run_dir / "traces" / f"rank{r}.npz")) for r in (0, 1)]
    return {"root": root, "run_dir": run_dir, "ranks": ranks,
            "summary": json.loads((run_dir / "metrics.json").read_text())}


@pytest.fixture(scope="module")
def split_indices(tiny):
    dm = WearDataModule(tiny, WearLevelSplit(), max_train_traces=N_TRAIN, seed=0)
    dm.setup()
    return dm.indices


def test_ranks_read_disjoint_shards(ddp_run, split_indices):
    r0, r1 = ddp_run["ranks"]
    assert int(r0["world_size"]) == int(r1["world_size"]) == 2
    for part, rows in (("train", split_indices.train), ("val", split_indices.val)):
        a, b = r0[f"{part}_index"], r1[f"{part}_index"]
        assert len(a) == len(b) == -(-len(rows) // 2)  # equal shards
        assert not set(a) & set(b) or len(rows) % 2  # disjoint (a padded odd set repeats one trace)
        assert set(a) | set(b) == set(rows)  # together: the whole set, nothing else
    # the order is Lightning's DistributedSampler (seed = `seed`), the one the one-process twin replays
    shards = rank_shards(N_TRAIN, 2, seed=0)
    for rank, rec in enumerate((r0, r1)):
        np.testing.assert_array_equal(rec["train_index"], split_indices.train[shards[rank]])


def test_epoch_rmse_is_synchronised_over_ranks(ddp_run):
    r0, r1 = ddp_run["ranks"]
    err = np.concatenate([r["val_pred_mm"] - r["val_true_mm"] for r in (r0, r1)])
    both = float(np.sqrt(np.mean(err ** 2)))
    rank0 = float(np.sqrt(np.mean((r0["val_pred_mm"] - r0["val_true_mm"]) ** 2)))
    logged = ddp_run["summary"]["history"][0]["val/tread_depth_rmse_mm"]
    assert logged == pytest.approx(both, rel=1e-5)
    assert abs(rank0 - both) > 1e-3 * both  # rank 0's half alone gives another value
    # the validation set, predicted after training by rank 0 alone, gives the same figure
    assert ddp_run["summary"]["metrics"]["val"]["tread_depth_rmse_mm"] == pytest.approx(both, rel=1e-5)


def test_one_checkpoint_and_one_mlflow_run(ddp_run):
    import mlflow

    run_dir, summary = ddp_run["run_dir"], ddp_run["summary"]
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["best.ckpt"]
    assert (run_dir / "model" / "cnn.pt").is_file()
    client = mlflow.MlflowClient(tracking_uri=f"sqlite:///{ddp_run['root'] / 'mlflow.db'}")
    runs = [r for e in client.search_experiments() for r in client.search_runs([e.experiment_id])]
    assert [r.info.run_id for r in runs] == [summary["mlflow_run_id"]]
    run = runs[0]
    assert run.data.params["trainer.devices"] == "2"
    assert run.data.params["trainer.strategy.process_group_backend"] == "gloo"
    assert run.data.metrics["val/tread_depth_rmse_mm"] == pytest.approx(
        summary["history"][0]["val/tread_depth_rmse_mm"], rel=1e-6)
    assert "interpolation/tread_depth_rmse_mm" in run.data.metrics
    assert len(run.inputs.dataset_inputs) == 1
    assert summary["throughput"]["world_size"] == 2
    assert summary["throughput"]["epochs"][0]["traces"] == N_TRAIN


def test_weights_match_single_process_same_steps(ddp_run, tiny, tmp_path):
    """One process, the same 4 steps: each accumulates rank 0's and rank 1's batch of the DDP epoch."""
    single = _train("cnn", tiny, tmp_path, [
        *COMMON, "logger=none", "trainer.accumulate_grad_batches=2",
        "data._target_=tests.helpers.ddp.TwoRankOrderDataModule"])
    assert single["throughput"]["world_size"] == 1
    ddp = torch.load(ddp_run["run_dir"] / "model" / "cnn.pt", map_location="cpu", weights_only=False)
    one = torch.load(Path(single["run_dir"]) / "model" / "cnn.pt", map_location="cpu", weights_only=False)
    ddp, one = ddp["state_dict"], one["state_dict"]
    init = _initial_weights(tiny, tmp_path)
    params = [k for k in init if not k.endswith(("running_mean", "running_var", "num_batches_tracked"))]
    assert params and set(params) <= set(ddp)
    moved = max(float((ddp[k] - init[k]).abs().max()) for k in params)
    assert moved > 100 * WEIGHT_ATOL  # training moved the weights far more than the tolerance
    for k in params:
        torch.testing.assert_close(ddp[k], one[k], atol=WEIGHT_ATOL, rtol=0, msg=k)
    for set_name in ("interpolation", "extrapolation"):
        assert ddp_run["summary"]["metrics"][set_name]["tread_depth_rmse_mm"] == pytest.approx(
            single["metrics"][set_name]["tread_depth_rmse_mm"], rel=HELDOUT_RTOL)


def _initial_weights(tiny, tmp_path):
    """The CNN as train() builds it before fitting (seed 0): the starting point of both runs."""
    import lightning as L
    from hydra.utils import instantiate

    cfg = _cfg("train", tiny, tmp_path, ["model=cnn", "experiment=tiny", *COMMON, "logger=none"],
                      run_name="init")
    L.seed_everything(0, workers=True)
    return {k: v.clone() for k, v in instantiate(cfg.model.net, n_angles=256).state_dict().items()}
