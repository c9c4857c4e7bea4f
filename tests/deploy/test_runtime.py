"""scripts/predict.py: predictions with units, every refusal path, range warnings, resampling."""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
import onnxruntime as ort
import pandas as pd
import pytest

from tests.helpers import ROOT
from tests.helpers.apps import in_process
from tests.helpers.runs import N_ANGLES, predict_app, predict_in_process, run_script

#: The tests of the export (deploy/conftest.py ``exp``) share one xdist worker, which builds it while the
#: other worker runs other tests instead of waiting for it (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("export")


@pytest.fixture(scope="module")
def sample(exp):
    with np.load(exp["out"] / "heldout_sample.npz") as z:
        return {k: z[k] for k in z.files}


def _ort(exp, strain, p, v):
    sess = ort.InferenceSession(str(exp["out"] / "cnn.onnx"), providers=["CPUExecutionProvider"])
    return sess.run(None, {"strain": np.asarray(strain, np.float32),
                           "pressure_kPa": np.asarray(p, np.float32),
                           "speed_kmh": np.asarray(v, np.float32)})


def _predict(exp, tmp_path, arrays=None, raw: bytes | None = None, suffix=".npz",
             model="cnn.onnx", extra=(), app=None, capsys=None):
    """scripts/predict.py on the arrays (or raw bytes) as a file: (result, output path). With ``app``
    (:func:`predict_app`) in this process, the result's fields those of a finished process."""
    inp = tmp_path / f"in{suffix}"
    if raw is not None:
        inp.write_bytes(raw)
    elif arrays is not None:
        np.savez(inp, **arrays)
    out = tmp_path / "pred.csv"
    if app is not None:
        code, stdout, stderr = predict_in_process(app, capsys, model=exp["out"] / model, input=inp, output=out)
        return SimpleNamespace(returncode=code, stdout=stdout, stderr=stderr), out
    res = run_script("predict.py", f"model={exp['out'] / model}", f"input={inp}",
                     f"output={out}", *extra)
    return res, out


@pytest.fixture(scope="module")
def app():
    return predict_app()


def test_predicts_with_units_and_uncertainty(exp, sample, tmp_path):
    res, out = _predict(exp, tmp_path, {k: sample[k] for k in ("strain", "pressure_kPa", "speed_kmh")})
    assert res.returncode == 0, res.stderr
    frame = pd.read_csv(out)
    assert len(frame) == len(sample["strain"])
    for col in ("tread_depth_mm", "load_N", "tread_depth_std_mm", "load_std_N"):
        assert col in frame
    ref = _ort(exp, sample["strain"], sample["pressure_kPa"], sample["speed_kmh"])
    assert np.allclose(frame["tread_depth_mm"], ref[0], rtol=1e-5)
    assert np.allclose(frame["load_N"], ref[1], rtol=1e-5)
    assert (frame["tread_depth_std_mm"] > 0).all()
    assert "tread depth" in res.stdout and " mm" in res.stdout and " N" in res.stdout


def test_pt2_and_skops_models_predict_the_same_file(exp, sample, tmp_path):
    from learn.deploy.inputs import validate_inputs
    from learn.deploy.runtime import load_model, predict_frame

    inputs = validate_inputs({k: sample[k] for k in ("strain", "pressure_kPa", "speed_kmh")})
    onnx = predict_frame(load_model(exp["out"] / "cnn.onnx"), inputs, warn=False)
    pt2 = predict_frame(load_model(exp["out"] / "cnn.pt2"), inputs, warn=False)
    assert np.allclose(onnx["tread_depth_mm"], pt2["tread_depth_mm"], atol=1e-3)
    assert np.allclose(onnx["load_N"], pt2["load_N"], atol=0.5)
    ridge = predict_frame(load_model(exp["out"] / "ridge.skops"), inputs, warn=False)
    assert "tread_depth_std_mm" not in ridge  # ridge gives no uncertainty: no empty column
    assert np.all(np.isfinite(ridge[["tread_depth_mm", "load_N"]].to_numpy()))


def _arrays(sample, **change):
    a = {k: np.array(sample[k]) for k in ("strain", "pressure_kPa", "speed_kmh")}
    for k, v in change.items():
        if v is None:
            a.pop(k)
        else:
            a[k] = v
    return a


def _nan_at(a, i, value=np.nan):
    a = np.array(a, dtype=np.float32)
    a.flat[i] = value
    return a


REFUSALS = {
    "not a zip": (dict(raw=b"strain,pressure\n1,2\n"), "not a readable .npz"),
    "single npy": (dict(raw=None, npy=True), "single array"),
    "object array": (dict(obj=True), "numeric arrays"),
    "no strain": (dict(change={"strain": None}), "no 'strain' array"),
    "strain 1-D": (dict(change={"strain": np.zeros(N_ANGLES)}), "2-D array"),
    "strain text": (dict(change={"strain": np.array([["a"] * N_ANGLES])}), "real numeric"),
    "too short": (dict(change={"strain": np.zeros((8, 100))}), "min_angles=256"),
    "nan strain": (dict(nan="strain"), "strain has 1 non-finite"),
    "inf pressure": (dict(nan="pressure_kPa", value=np.inf), "pressure_kPa has 1 non-finite"),
    "nan speed": (dict(nan="speed_kmh"), "speed_kmh has 1 non-finite"),
    "no pressure": (dict(change={"pressure_kPa": None}), "missing known input 'pressure_kPa'"),
    "no speed": (dict(change={"speed_kmh": None}), "missing known input 'speed_kmh'"),
    "pressure length": (dict(change={"pressure_kPa": np.full(3, 230.0)}), "pressure_kPa must have shape (8,)"),
    "negative pressure": (dict(change={"pressure_kPa": np.full(8, -5.0)}), "pressure_kPa must be > 0"),
    "negative speed": (dict(change={"speed_kmh": np.full(8, -1.0)}), "speed_kmh must be >= 0"),
    "microstrain": (dict(scale=1e6), "looks like microstrain (divide by 1e6)"),
    "bad phi": (dict(change={"phi_rad": np.linspace(0, 7, N_ANGLES)}), "phi_rad must be strictly"),
    "phi length": (dict(change={"phi_rad": np.zeros(5)}), "phi_rad must have shape"),
}


@pytest.mark.parametrize("case", list(REFUSALS))
def test_refuses_bad_input(exp, sample, tmp_path, case, app, capsys):
    """Every refusal is one ``error:`` line, exit status 2 and no output file (the app's task function
    with the apps' error contract, in this process; the script itself: the other tests here)."""
    spec, needle = REFUSALS[case]
    run = functools.partial(_predict, app=app, capsys=capsys)
    if "raw" in spec and not spec.get("npy"):
        res, out = run(exp, tmp_path, raw=spec["raw"])
    elif spec.get("npy"):
        np.save(tmp_path / "a.npy", sample["strain"])
        res, out = run(exp, tmp_path, raw=(tmp_path / "a.npy").read_bytes())
    elif spec.get("obj"):
        arrays = _arrays(sample, strain=np.array([object()] * 8, dtype=object))
        inp = tmp_path / "in.npz"
        np.savez(inp, **arrays)  # allow_pickle on save; predict must refuse to unpickle
        res, out = run(exp, tmp_path, raw=inp.read_bytes())
    elif "nan" in spec:
        arrays = _arrays(sample)
        arrays[spec["nan"]] = _nan_at(arrays[spec["nan"]], 3, spec.get("value", np.nan))
        res, out = run(exp, tmp_path, arrays)
    elif "scale" in spec:
        res, out = run(exp, tmp_path, _arrays(sample, strain=sample["strain"] * spec["scale"]))
    else:
        res, out = run(exp, tmp_path, _arrays(sample, **spec["change"]))
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert res.stderr.strip().startswith("error:") and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert needle in res.stderr, res.stderr
    assert not out.exists()


@pytest.mark.parametrize("args, needle", [
    (["input=x.npz", "output=y.csv"], "model"),
    (["model=nope.onnx", "input=x.npz", "output=y.csv"], "model='nope.onnx'"),
    (["model={cnn}", "input=/no/such.npz", "output={tmp}/y.csv"], "does not exist"),
    (["model={cnn}", "input={sample}", "output=/no/such/dir/y.csv"], "does not exist"),
    (["model={cnn}", "input={sample}", "output={tmp}/y.txt"], "must end in .csv"),
    (["model={cnn}", "input={tmp}/x.h5", "output={tmp}/y.csv"], "expected a file ending in"),
])
def test_refuses_bad_paths(exp, tmp_path, args, needle, capsys, monkeypatch):
    """The command line's refusals (scripts/predict.py's main() in this process, from the repository root)."""
    fmt = {"cnn": exp["out"] / "cnn.onnx", "sample": exp["out"] / "heldout_sample.npz",
           "tmp": tmp_path}
    res = in_process("predict.py", *(a.format(**fmt) for a in args), capsys=capsys, monkeypatch=monkeypatch,
                     cwd=ROOT)
    assert res.returncode == 2, res.stderr
    assert "error:" in res.stderr and needle in res.stderr, res.stderr


def test_warns_outside_training_ranges(exp, sample, tmp_path):
    import json

    ranges = json.loads((exp["out"] / "cnn.card.json").read_text())["training_ranges"]
    arrays = _arrays(sample)
    lo, hi = ranges["pressure_kPa"]
    mid = 0.5 * (lo + hi)
    arrays["pressure_kPa"] = np.full(len(arrays["strain"]), mid)
    arrays["pressure_kPa"][2] = hi + 50.0
    arrays["speed_kmh"] = np.full(len(arrays["strain"]), 0.5 * sum(ranges["speed_kmh"]))
    res, out = _predict(exp, tmp_path, arrays)
    assert res.returncode == 0, res.stderr
    assert "warning: pressure_kPa: 1 of 8 trace(s) outside the training range" in res.stderr
    assert "speed_kmh" not in res.stderr
    frame = pd.read_csv(out, keep_default_na=False)
    assert frame["out_of_training_range"].tolist()[2] == "pressure_kPa"
    assert frame["out_of_training_range"].tolist().count("") == 7


def test_in_range_inputs_do_not_warn(exp, sample, tmp_path):
    import json

    ranges = json.loads((exp["out"] / "cnn.card.json").read_text())["training_ranges"]
    arrays = _arrays(sample, pressure_kPa=np.full(8, 0.5 * sum(ranges["pressure_kPa"])),
                     speed_kmh=np.full(8, 0.5 * sum(ranges["speed_kmh"])))
    res, _ = _predict(exp, tmp_path, arrays)
    assert res.returncode == 0 and "warning" not in res.stderr, res.stderr


def test_resamples_other_grids_to_the_model_grid(exp, sample, tmp_path):
    """A 2x finer revolution (FFT) and an explicit shifted grid (interp) predict like the
    model-grid trace; the CSV path reads the same traces as the npz path."""
    import physics
    from learn.deploy.inputs import resample_traces

    kw = dict(load_N=np.array([3500.0, 5000.0]), pressure_Pa=230e3, speed_mps=60 / 3.6,
              slip_ratio=np.array([0.02, -0.03]), wear_m=2e-3)
    base = physics.simulate_batch(physics.TireParameters(), n_angles=N_ANGLES, **kw)
    fine = physics.simulate_batch(physics.TireParameters(), n_angles=4 * N_ANGLES, **kw)
    peak = np.abs(base.strain).max()
    assert np.abs(resample_traces(fine.strain, N_ANGLES) - base.strain).max() < 1e-3 * peak
    phi = fine.phi + 0.5 * (fine.phi[1] - fine.phi[0])
    shifted = physics.simulate_batch(physics.TireParameters(), n_angles=4 * N_ANGLES, **kw).strain
    shifted = np.array([np.interp(phi, fine.phi, s, period=2 * np.pi) for s in shifted])
    via_phi = resample_traces(shifted, N_ANGLES, phi_rad=phi)
    assert np.abs(via_phi - base.strain).max() < 0.02 * peak
    arrays = {"strain": fine.strain, "pressure_kPa": np.full(2, 230.0), "speed_kmh": np.full(2, 60.0)}
    res, out = _predict(exp, tmp_path, arrays)
    assert res.returncode == 0, res.stderr
    ref = _ort(exp, base.strain, arrays["pressure_kPa"], arrays["speed_kmh"])
    frame = pd.read_csv(out)
    assert np.allclose(frame["tread_depth_mm"], ref[0], atol=0.01)
    assert np.allclose(frame["load_N"], ref[1], rtol=0.01)
    assert (frame["n_angles_in"] == 4 * N_ANGLES).all()
    table = pd.DataFrame({"pressure_kPa": arrays["pressure_kPa"], "speed_kmh": arrays["speed_kmh"],
                          **{f"strain_{i}": fine.strain[:, i] for i in range(4 * N_ANGLES)}})
    table.to_csv(tmp_path / "in.csv", index=False, float_format="%.9g")
    res2 = run_script("predict.py", f"model={exp['out'] / 'cnn.onnx'}", f"input={tmp_path / 'in.csv'}",
                      f"output={tmp_path / 'pred2.csv'}")
    assert res2.returncode == 0, res2.stderr
    assert np.allclose(pd.read_csv(tmp_path / "pred2.csv")["load_N"], frame["load_N"], rtol=1e-4)


def test_onnx_and_skops_models_are_served_without_torch(exp, sample):
    """The deployment path of an ONNX CNN or a skops feature model works on a host without torch.

    torch is made unimportable in the subprocess. (Where torch is installed, skops imports it by
    itself through scikit-learn's array-API helpers; the project's runtime never does.)
    """
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "class NoTorch:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'torch':\n"
        "            raise ImportError('torch is not installed on this host')\n"
        "sys.meta_path.insert(0, NoTorch())\n"
        "from learn.deploy.inputs import validate_inputs\n"
        "from learn.deploy.runtime import load_model, predict_frame\n"
        f"z = dict(np.load({str(exp['out'] / 'heldout_sample.npz')!r}))\n"
        "inputs = validate_inputs(z)\n"
        "for name in ('cnn.onnx', 'ridge.skops'):\n"
        f"    frame = predict_frame(load_model({str(exp['out'])!r} + '/' + name), inputs, warn=False)\n"
        "    assert np.isfinite(frame['tread_depth_mm']).all(), name\n"
        "print('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
