"""End-to-end generation: determinism across worker counts, resume, verify, launcher, MLflow."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from learn.config import ConfigError
from learn.data import open_dataset
from learn.dataset.generate import compose_config, run
from learn.dataset.storage import verify_dataset
from learn.io import sha256_file
from learn.tracking import mlflow_dataset

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = str(ROOT / "scripts/generate.py")
# 12 shards of 64 traces of 512 angles.
SMALL = ["n_traces=720", "storage.shard_size=64", "storage.n_angles=512", "seed=7",
         "progress=false", "mlflow.enabled=false"]


def data_files(path: Path) -> dict:
    """SHA-256 of every data file (strain, labels) of a dataset."""
    names = sorted(p.name for p in path.glob("shard-*") if not p.name.endswith(".json"))
    return {n: sha256_file(path / n) for n in [*names, "labels.parquet"]}


#: One xdist worker for the module's tests, so that its module-scoped fixtures are made once.
pytestmark = pytest.mark.xdist_group("generated-dataset")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The SMALL dataset made in one uninterrupted in-process run (workers=1)."""
    out = tmp_path_factory.mktemp("ref") / "d"
    summary = run(compose_config([f"out_dir={out}", "workers=1", *SMALL]))
    assert summary["generated"] == 720
    return out


def test_same_bytes_for_any_worker_count(reference, tmp_path):
    out = tmp_path / "d"
    run(compose_config([f"out_dir={out}", "workers=2", *SMALL]))
    assert data_files(out) == data_files(reference)
    manifest = json.loads((out / "manifest.json").read_text())
    ref_manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["dataset_sha256"] == ref_manifest["dataset_sha256"]
    assert manifest["n_shards"] == 12 and len(manifest["shards"]) == 12


def test_other_seed_gives_other_data(reference, tmp_path):
    out = tmp_path / "d"
    run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "seed=8", "n_traces=64"]))
    a = np.load(out / "shard-00000.strain.npy")
    b = np.load(reference / "shard-00000.strain.npy")
    assert not np.array_equal(a, b)


@pytest.mark.slow  # kill -9 of the real script: `make test-slow` (in-process crashes: below)
def test_killed_run_then_rerun_equals_uninterrupted(reference, tmp_path):
    """SMALL's 12 shards, the run killed once 2 are recorded (a wide window: 10 more to make)."""
    out = tmp_path / "d"
    proc = subprocess.Popen(
        [sys.executable, SCRIPT, f"out_dir={out}", "workers=1", *SMALL,
         f"hydra.run.dir={tmp_path / 'h'}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    deadline = time.monotonic() + 120
    try:
        while len(list(out.glob("shard-*.json"))) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the run ended before it could be interrupted"
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    done = len(list(out.glob("shard-*.json")))
    assert 2 <= done < 12 and not (out / "manifest.json").exists()
    summary = run(compose_config([f"out_dir={out}", "workers=2", *SMALL]))
    assert summary["generated"] == 720 - 64 * done  # complete shards were skipped (all full: 0..10)
    assert data_files(out) == data_files(reference)
    assert not list(out.glob(".*.tmp")), "temporary files of the killed run are cleaned up"
    assert run(compose_config([f"out_dir={out}", "workers=1", *SMALL]))["generated"] == 0


def test_crash_between_renames_is_redone(reference, tmp_path):
    """A shard whose record was never written (crash after some renames) is made again."""
    out = tmp_path / "d"
    run(compose_config([f"out_dir={out}", "workers=1", *SMALL]))
    (out / "shard-00003.json").unlink()
    (out / "manifest.json").unlink()
    with open(out / "shard-00003.strain.npy", "r+b") as f:  # half-written leftovers
        f.truncate(1000)
    (out / ".shard-00004.strain.npy.12345.tmp").write_bytes(b"partial")
    summary = run(compose_config([f"out_dir={out}", "workers=1", *SMALL]))
    assert summary["generated"] == 64
    assert data_files(out) == data_files(reference)


def test_verify_catches_a_corrupted_shard(reference, tmp_path):
    out = tmp_path / "d"
    run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "n_traces=192"]))
    assert run(compose_config([f"verify={out}", "progress=false"]))["status"] == "verified"
    shard = out / "shard-00001.strain.npy"
    with open(shard, "r+b") as f:  # flip one byte of one strain value
        f.seek(4096)
        byte = f.read(1)
        f.seek(4096)
        f.write(bytes([byte[0] ^ 0x01]))
    bad = subprocess.run([sys.executable, SCRIPT, f"verify={out}", "progress=false",
                          f"hydra.run.dir={tmp_path / 'h'}"], capture_output=True, text=True)
    assert bad.returncode == 1
    assert "shard-00001.strain.npy" in bad.stdout and "CORRUPTED" in bad.stdout
    # The documented repair: delete the shard's record and re-run the same command.
    (out / "shard-00001.json").unlink()
    assert run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "n_traces=192"]))["generated"] == 64
    assert verify_dataset(out) == []
    assert sha256_file(shard) == sha256_file(reference / "shard-00001.strain.npy")


@pytest.mark.slow  # submitit's job processes: `make test-slow`
def test_submitit_launcher_shard_jobs(reference, tmp_path):
    """The cluster path: one submitit job per shard (local executor), then finalise."""
    out = tmp_path / "d"
    proc = subprocess.run(
        [sys.executable, SCRIPT, "-m", "hydra/launcher=local", "shard=range(0,3)",
         f"out_dir={out}", *SMALL, "n_traces=192", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert len(list(out.glob("shard-*.json"))) == 3 and not (out / "manifest.json").exists()
    summary = run(compose_config([f"out_dir={out}", *SMALL, "n_traces=192"]))
    assert summary["generated"] == 0 and (out / "manifest.json").exists()
    for i in range(3):
        name = f"shard-{i:05d}.strain.npy"
        assert sha256_file(out / name) == sha256_file(reference / name)


def test_mlflow_run_with_dataset_input(tmp_path):
    import mlflow

    out, db = tmp_path / "d", tmp_path / "mlflow.db"
    run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "n_traces=128",
                        "mlflow.enabled=true", f"mlflow.tracking_uri=sqlite:///{db}",
                        f"mlflow.artifact_location={tmp_path / 'artifacts'}"]))
    manifest = json.loads((out / "manifest.json").read_text())
    client = mlflow.MlflowClient(tracking_uri=f"sqlite:///{db}")
    r = client.get_run(manifest["mlflow"]["run_id"])
    assert r.data.params["n_traces"] == "128" and r.data.metrics["traces_per_s"] > 0
    assert r.data.metrics["traces_wear_3mm"] == manifest["counts_per_wear_level"]["3"]
    (inp,) = r.inputs.dataset_inputs
    assert inp.dataset.name == "d" and inp.dataset.digest == manifest["dataset_sha256"][:32]
    ds = open_dataset(out)
    assert mlflow_dataset(ds.path, ds.labels, ds.manifest).digest == inp.dataset.digest
    artifacts = {a.path for a in client.list_artifacts(r.info.run_id)}
    assert {"datacard.md", "manifest.json", "figures"} <= artifacts


def test_datacard_and_manifest(reference):
    manifest = json.loads((reference / "manifest.json").read_text())
    assert manifest["generator"]["package"] == "treadwear"
    assert len(manifest["generator"]["git_commit"] or "0" * 40) == 40
    assert manifest["tire_parameters"]["l"] == pytest.approx(0.01076)
    assert manifest["config"]["seed"] == 7 and "workers" not in manifest["config"]
    counts = pd.read_parquet(reference / "labels.parquet").groupby("wear_mm").size()
    assert {float(k): v for k, v in manifest["counts_per_wear_level"].items()} == counts.to_dict()
    card = (reference / "datacard.md").read_text()
    assert "| 6 | 4.76 |" in card and "figures/examples_by_wear.png" in card
    assert (reference / "figures/examples_by_wear.png").stat().st_size > 10_000


def test_missing_plan_json_another_config_is_refused_without_writing(reference, tmp_path):
    """Without plan.json the manifest still says what the directory holds: another seed is refused
    before plan.json is written, so the dataset's own command still finds it complete."""
    import shutil

    out = tmp_path / "d"
    shutil.copytree(reference, out)
    (out / "plan.json").unlink()
    with pytest.raises(ConfigError, match=r"different configuration \(seed: 7 -> 1\)"):
        run(compose_config([f"out_dir={out}", "workers=1", *SMALL, "seed=1"]))
    assert not (out / "plan.json").exists()
    summary = run(compose_config([f"out_dir={out}", "workers=1", *SMALL]))
    assert summary["status"] == "complete" and summary["generated"] == 0
    assert data_files(out) == data_files(reference)
