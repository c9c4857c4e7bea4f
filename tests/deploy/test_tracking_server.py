"""A real MLflow tracking server and a served model, the way a team shares them.

One ``mlflow server`` per module (127.0.0.1, free port, sqlite backend, proxied local artifact
root). Generation, training and export run as the real scripts with only
``MLFLOW_TRACKING_URI`` pointing at it (their configs leave the URI unset), in a scratch working
directory, all with one job id (``TREADWEAR_JOB_ID``) that tags every run. The registered CNN
is loaded back by its alias, ``models:/treadwear-cnn@champion``, and served by
``mlflow models serve --env-manager local``; a POST of held-out traces gives the predictions
of ``scripts/predict.py`` on the exported file, and a POST of microstrain is refused with
predict's message. Every server is stopped (process group) at the end.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.helpers import ROOT
from tests.helpers.servers import HOST, group_alive, post_json, start
from tests.helpers.training import TINY_CNN

#: The export parity tolerances (conf/export.yaml): tread depth [mm], load [N].
TOL_MM, TOL_N = 1e-3, 0.5
#: One worker runs this module: its fixture is set up once (pyproject: --dist loadgroup). Slow (two
#: servers, four app processes): `make test-slow`, which CI runs after `make test`.
pytestmark = [pytest.mark.xdist_group("mlflow-server"), pytest.mark.slow]
NAME = "treadwear-cnn"
JOB = "server-test-job"


def _env(uri: str | None) -> dict:
    """The apps' environment: the server's URI (MLflow's own variable), one thread per process."""
    bin_dir = str(Path(sys.executable).parent)  # `mlflow models serve` runs `uvicorn` from PATH
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PATH": bin_dir + os.pathsep + os.environ.get("PATH", ""),
           "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}  # no GenAI job workers in the server
    # mlflow.set_tracking_uri / set_registry_uri of earlier tests in this process export both
    for key in ("MLFLOW_TRACKING_URI", "MLFLOW_REGISTRY_URI"):
        env.pop(key, None)
    return {**env, "MLFLOW_TRACKING_URI": uri} if uri else env


def _script(name: str, env: dict, cwd: Path, *overrides: str) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / name), *overrides], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{name}: {done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("mlflow-server")
    srv, port = start(lambda port: [
        sys.executable, "-m", "mlflow", "server", "--host", HOST, "--port", str(port), "--workers", "1",
        "--backend-store-uri", f"sqlite:///{root / 'mlflow.db'}", "--artifacts-destination", str(root / "artifacts")],
        "/health", root / "server.log", env=_env(None), cwd=root, timeout_s=240)
    uri = f"http://{HOST}:{port}"
    try:
        yield {"uri": uri, "root": root, "env": _env(uri)}
    finally:
        srv.stop()
        assert not group_alive(srv.proc.pid), "mlflow server processes left running"


@pytest.fixture(scope="module")
def pipeline(server, tmp_path_factory):
    """generate -> train (CNN) -> export, each app told of the server only by MLFLOW_TRACKING_URI."""
    work = tmp_path_factory.mktemp("work")  # the apps' working directory (default store: ./mlflow.db)
    env = {**server["env"], "TREADWEAR_JOB_ID": JOB}
    data, train_dir, out = work / "data", work / "train", work / "export"
    _script("generate.py", env, work, f"out_dir={data}", "n_traces=520", "seed=5", "storage.n_angles=256",
            "storage.shard_size=256", "workers=1", "progress=false", f"hydra.run.dir={work / 'gen'}")
    _script("train.py", env, work, "model=cnn", "experiment=tiny", *TINY_CNN, f"data.path={data}",
            "torch_threads=1", f"hydra.run.dir={train_dir}")
    _script("export.py", env, work, f"run_dir={train_dir}", f"out_dir={out}", "n_parity=64")
    return {"work": work, "data": data, "train": train_dir, "out": out, **server}


def test_apps_log_to_the_server_through_the_environment(pipeline):
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=pipeline["uri"], registry_uri=pipeline["uri"])
    assert not list(pipeline["work"].glob("mlflow.db")) and not (pipeline["work"] / "mlruns").exists()
    manifest = json.loads((pipeline["data"] / "manifest.json").read_text())
    assert manifest["mlflow"]["tracking_uri"] == pipeline["uri"]
    gen = client.get_run(manifest["mlflow"]["run_id"])
    summary = json.loads((pipeline["train"] / "metrics.json").read_text())
    train = client.get_run(summary["mlflow_run_id"])
    assert client.get_experiment(train.info.experiment_id).name == "treadwear"
    assert "interpolation/tread_depth_rmse_mm" in train.data.metrics
    # lineage through the server: the training run names the generation run's dataset (same digest)
    digests = {r.info.run_id: {d.dataset.digest for d in r.inputs.dataset_inputs} for r in (gen, train)}
    assert digests[gen.info.run_id] == digests[train.info.run_id] == {manifest["dataset_sha256"][:32]}
    # artifacts went through the server's proxy into its artifact root, not to the client's disk
    assert train.info.artifact_uri.startswith("mlflow-artifacts:")
    stored = {p.name for p in (pipeline["root"] / "artifacts").rglob("*")}
    assert {"MLmodel", "report.json", "manifest.json", "datacard.md"} <= stored
    card = json.loads((pipeline["out"] / "cnn.card.json").read_text())
    assert card["registry"]["tracking_uri"] == pipeline["uri"]
    version = client.get_model_version(NAME, str(card["registry"]["version"]))
    assert version.run_id == summary["mlflow_run_id"]  # the model sits in the training run
    assert client.get_model_version_by_alias(NAME, "champion").version == version.version
    assert version.tags["dataset.sha256"] == manifest["dataset_sha256"] and version.tags["job_id"] == JOB
    assert float(version.tags["interpolation.tread_depth_rmse_mm"]) == pytest.approx(
        summary["metrics"]["interpolation"]["tread_depth_rmse_mm"], rel=1e-3)
    # one job: every run of it carries its id
    assert gen.data.tags["job_id"] == train.data.tags["job_id"] == JOB


def _sample(pipeline):
    z = np.load(pipeline["out"] / "heldout_sample.npz")
    return {k: z[k] for k in ("strain", "pressure_kPa", "speed_kmh")}


def _onnx(pipeline, x):
    import onnxruntime as ort

    sess = ort.InferenceSession(str(pipeline["out"] / "cnn.onnx"), providers=["CPUExecutionProvider"])
    return dict(zip([o.name for o in sess.get_outputs()], sess.run(None, x)))


def test_registered_model_loads_back_by_alias(pipeline, monkeypatch):
    import mlflow
    from mlflow.tracking._model_registry import utils as registry_utils
    from mlflow.tracking._tracking_service import utils as tracking_utils

    # only the environment names the server (undo what earlier tests in this process set)
    monkeypatch.setattr(tracking_utils, "_tracking_uri", None)
    monkeypatch.setattr(registry_utils, "_registry_uri", None)
    monkeypatch.delenv("MLFLOW_REGISTRY_URI", raising=False)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", pipeline["uri"])
    assert mlflow.get_registry_uri() == pipeline["uri"]
    model = mlflow.pyfunc.load_model(f"models:/{NAME}@champion")
    x = _sample(pipeline)
    got, want = model.predict(x), _onnx(pipeline, x)
    for key, tol in (("tread_depth_mm", TOL_MM), ("load_N", TOL_N)):
        np.testing.assert_allclose(np.asarray(got[key]).ravel(), want[key], atol=tol, rtol=0)


def test_served_model_answers_like_predict_script(pipeline):
    x = _sample(pipeline)
    csv = pipeline["work"] / "predict.csv"
    _script("predict.py", pipeline["env"], pipeline["work"], f"model={pipeline['out'] / 'cnn.onnx'}",
            f"input={pipeline['out'] / 'heldout_sample.npz'}", f"output={csv}")
    expected = pd.read_csv(csv)
    srv, port = start(lambda port: [
        sys.executable, "-m", "mlflow", "models", "serve", "-m", f"models:/{NAME}@champion", "--env-manager",
        "local", "--host", HOST, "--port", str(port), "--workers", "1"],
        "/ping", pipeline["work"] / "serve.log", env=pipeline["env"], cwd=pipeline["work"])
    try:
        body = {"inputs": {k: v.tolist() for k, v in x.items()}}  # docs/export.md, "Serving"
        status, raw = post_json(f"http://{HOST}:{port}/invocations", json.dumps(body).encode())
        assert status == 200, raw[:2000]
        pred = json.loads(raw)["predictions"]
        bad_status, _ = post_json(f"http://{HOST}:{port}/invocations",
                                  json.dumps({"inputs": {"strain": body["inputs"]["strain"]}}).encode())
        micro = {"inputs": {**body["inputs"], "strain": (x["strain"] * 1e6).tolist()}}  # a unit slip
        micro_status, micro_raw = post_json(f"http://{HOST}:{port}/invocations", json.dumps(micro).encode())
    finally:
        srv.stop()
    assert not group_alive(srv.proc.pid), "scoring server processes left running"
    assert set(pred) == {"tread_depth_mm", "load_N", "out_of_training_range"}
    assert len(pred["tread_depth_mm"]) == len(expected) == len(x["strain"])
    np.testing.assert_allclose(pred["tread_depth_mm"], expected["tread_depth_mm"], atol=TOL_MM, rtol=0)
    np.testing.assert_allclose(pred["load_N"], expected["load_N"], atol=TOL_N, rtol=0)
    assert 400 <= bad_status < 500  # a request without pressure and speed is refused
    assert 400 <= micro_status < 500 and "microstrain" in micro_raw.decode()  # predict's own check
    assert pred["out_of_training_range"] == expected["out_of_training_range"].astype(object).fillna("").tolist()
