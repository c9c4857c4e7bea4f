"""scripts/predict.py as a hostile user meets it: the input is never overwritten, a gap in the
strain columns, unit slips, a model without its card, broken files, clear messages, and memory
that does not grow with the number of traces (issue 11, cases 1, 2, 6, 10, 11, 12)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from learn.deploy.runtime import NO_CARD_FLAG
from learn.io import temp_target
from tests.helpers import ROOT
from tests.helpers.drives import assert_one_error, drive_model_dir, drives_file
from tests.helpers.fs import break_deflated, mount_namespaces, run_on_tmpfs
from tests.helpers.runs import predict_app, predict_in_process

#: The tests of the export (deploy/conftest.py ``exp``) share one xdist worker, which builds it while the
#: other worker runs other tests instead of waiting for it (pyproject: --dist loadgroup).
pytestmark = pytest.mark.xdist_group("export")


@pytest.fixture(scope="module")
def sample(exp):
    with np.load(exp["out"] / "heldout_sample.npz") as z:
        return {k: z[k] for k in ("strain", "pressure_kPa", "speed_kmh")}


@pytest.fixture(scope="module")
def app():
    return predict_app()  # the app's task function, as Hydra calls it


def _predict(app, capsys, **cfg):
    """Run the predict app in this process: (exit status, stdout, stderr)."""
    return predict_in_process(app, capsys, **cfg)


def _table(arrays, columns=None):
    strain = arrays["strain"]
    cols = columns or [f"strain_{i}" for i in range(strain.shape[1])]
    frame = pd.DataFrame(strain, columns=cols)
    frame.insert(0, "speed_kmh", arrays["speed_kmh"])
    frame.insert(0, "pressure_kPa", arrays["pressure_kPa"])
    return frame


def test_output_equal_to_the_input_is_refused(exp, sample, app, capsys, tmp_path):
    """Case 1: output=X.csv input=X.csv (or a link to it) never overwrites the input."""
    inp = tmp_path / "traces.csv"
    _table(sample).to_csv(inp, index=False)
    before = inp.read_bytes()
    os.link(inp, tmp_path / "hard.csv")
    (tmp_path / "soft.csv").symlink_to(inp)
    for out in (inp, tmp_path / "hard.csv", tmp_path / "soft.csv", tmp_path / "." / "traces.csv"):
        code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=inp, output=out)
        assert_one_error(code, err, "is the input file")
    assert inp.read_bytes() == before


@pytest.mark.parametrize("change, needle", [
    (lambda c: [x for x in c if not 400 <= int(x[7:]) <= 499], "missing strain_400..strain_499"),
    (lambda c: c[:-1] + ["strain_gauge_id"], "unexpected strain_gauge_id"),
    (lambda c: c[:10] + c[11:] + ["strain_010"], "missing strain_10; unexpected strain_010"),
])
def test_strain_columns_must_be_exactly_0_to_k_minus_1(exp, sample, app, capsys, tmp_path, change, needle):
    """Case 2: a gap in the strain columns is named instead of being resampled as a coarser grid."""
    fine = {**sample, "strain": np.repeat(sample["strain"], 2, axis=1)}  # 512 columns
    frame = _table(fine)
    cols = change([c for c in frame.columns if c.startswith("strain_")])
    frame = frame[["pressure_kPa", "speed_kmh"] + [c for c in cols if c in frame]].copy()
    for c in cols:
        if c not in frame:
            frame[c] = 1e-4
    frame.to_csv(tmp_path / "in.csv", index=False)
    code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.csv",
                            output=tmp_path / "p.csv")
    assert_one_error(code, err, needle)
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("key, value, needle", [
    ("pressure_kPa", 250_000.0, "pressure_kPa must be <= 1000 kPa for a road tyre, got max 250000: looks like Pa"),
    ("pressure_kPa", 2.5, "pressure_kPa must be >= 10 kPa for an inflated tyre, got min 2.5: looks like bar"),
    ("speed_kmh", 860.0, "speed_kmh must be <= 400 km/h for a road tyre, got max 860: looks like"),
])
def test_physically_impossible_inputs_are_refused_with_the_likely_unit(exp, sample, app, capsys, tmp_path,
                                                                        key, value, needle):
    """Case 6: pressure in Pa gave a negative tread depth with exit 0; now refused, nothing written."""
    arrays = {**sample, key: np.full(len(sample["strain"]), value)}
    _table(arrays).to_csv(tmp_path / "in.csv", index=False)
    code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.csv",
                            output=tmp_path / "p.csv")
    assert_one_error(code, err, needle)
    assert not (tmp_path / "p.csv").exists()


def test_a_model_without_its_card_needs_allow_missing_card(exp, sample, app, capsys, tmp_path):
    """Case 6: a model copied without its card is refused; allowed, the output says so."""
    shutil.copy(exp["out"] / "cnn.onnx", tmp_path / "cnn.onnx")
    np.savez(tmp_path / "in.npz", **sample)
    args = dict(model=tmp_path / "cnn.onnx", input=tmp_path / "in.npz", output=tmp_path / "p.csv")
    code, _, err = _predict(app, capsys, **args)
    assert_one_error(code, err, "has no card cnn.card.json next to it")
    assert not (tmp_path / "p.csv").exists()
    code, out, err = _predict(app, capsys, **args, allow_missing_card=True)
    assert code == 0 and "has no card" in err and "ranges unchecked" in out, err
    frame = pd.read_csv(tmp_path / "p.csv")
    assert (frame["out_of_training_range"] == NO_CARD_FLAG).all() and len(frame) == len(sample["strain"])


def test_broken_files_give_one_line(exp, sample, app, capsys, tmp_path):
    """Case 10: truncated .npz, corrupt card JSON, output= an existing directory (no temp left)."""
    np.savez_compressed(tmp_path / "full.npz", **sample)
    (tmp_path / "cut.npz").write_bytes((tmp_path / "full.npz").read_bytes()[:3000])
    code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "cut.npz",
                            output=tmp_path / "p.csv")
    assert_one_error(code, err, "is not a readable .npz archive (truncated, or not a zip file")
    shutil.copy(exp["out"] / "cnn.onnx", tmp_path / "cnn.onnx")
    (tmp_path / "cnn.card.json").write_text('{"training_ranges": {"pressure_kPa": [1')
    code, _, err = _predict(app, capsys, model=tmp_path / "cnn.onnx", input=tmp_path / "full.npz",
                            output=tmp_path / "p.csv")
    assert_one_error(code, err, f"model card '{tmp_path / 'cnn.card.json'}' is not valid JSON")
    (tmp_path / "out.csv").mkdir()
    code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "full.npz",
                            output=tmp_path / "out.csv")
    assert_one_error(code, err, "is an existing directory")
    assert not [p for p in tmp_path.rglob("*") if temp_target(p)]


@pytest.mark.skipif(not mount_namespaces(), reason="needs unshare -rm for a read-only file system")
def test_read_only_output_directory_is_one_line(exp, tmp_path):
    """Case 10: a read-only output directory (even for root: a read-only mount)."""
    mnt = tmp_path / "ro"
    code = f"""
import json, subprocess, sys
p = subprocess.run([sys.executable, "scripts/predict.py", "model={exp['out'] / 'cnn.onnx'}",
                    "input={exp['out'] / 'heldout_sample.npz'}", "output={mnt}/p.csv"], capture_output=True, text=True)
print(json.dumps({{"rc": p.returncode, "stderr": p.stderr}}))
"""
    res = run_on_tmpfs(mnt, code, size="64k", read_only=True)
    assert_one_error(res["rc"], res["stderr"], f"output='{mnt}/p.csv': directory '{mnt}' is not writable")


def test_misleading_messages_now_name_the_problem(exp, sample, app, capsys, tmp_path):
    """Case 11: a header-only CSV, strain in percent."""
    _table(sample).iloc[:0].to_csv(tmp_path / "empty.csv", index=False)
    args = dict(model=exp["out"] / "cnn.onnx", output=tmp_path / "p.csv")
    code, _, err = _predict(app, capsys, input=tmp_path / "empty.csv", **args)
    assert_one_error(code, err, f"input='{tmp_path / 'empty.csv'}' has a header but no data rows (0 traces)")
    np.savez(tmp_path / "pct.npz", **{**sample, "strain": sample["strain"] * 100})
    code, _, err = _predict(app, capsys, input=tmp_path / "pct.npz", **args)
    assert_one_error(code, err, "looks like percent (divide by 100)")


def test_range_warning_uses_the_configured_range(exp, sample, app, capsys, tmp_path):
    """Case 11: the range is the sampling config's 20..120 km/h, not 20.0047..: 20 km/h is in range."""
    sampling = exp["dataset"].manifest["config"]["sampling"]
    lo, hi = sampling["speed_kmh"]["min"], sampling["speed_kmh"]["max"]
    assert exp["dataset"].labels["speed_kmh"].min() > lo  # the draws never reach the bound itself
    p_mid = 0.5 * (sampling["pressure_kPa"]["min"] + sampling["pressure_kPa"]["max"])
    speeds = np.full(len(sample["strain"]), lo)
    speeds[1] = lo - 5.0
    np.savez(tmp_path / "in.npz", **{**sample, "speed_kmh": speeds, "pressure_kPa": np.full(len(speeds), p_mid)})
    code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.npz",
                            output=tmp_path / "p.csv")
    assert code == 0
    assert f"warning: speed_kmh: 1 of {len(speeds)} trace(s) outside the training range [{lo:g}, {hi:g}] km/h" in err
    flags = pd.read_csv(tmp_path / "p.csv", keep_default_na=False)["out_of_training_range"].tolist()
    assert flags[1] == "speed_kmh" and flags.count("") >= len(speeds) - 2


def test_batches_predict_exactly_what_one_batch_does(exp, sample, app, capsys, tmp_path):
    """Case 12: batch boundaries change nothing (trace numbers, values, flags, header once)."""
    strain = np.concatenate([sample["strain"]] * 5)
    arrays = {"strain": strain, "pressure_kPa": np.linspace(150, 320, len(strain)),
              "speed_kmh": np.float32(60.0)}
    np.savez(tmp_path / "in.npz", **arrays)
    frames = []
    for batch in (3, 4096):
        out = tmp_path / f"p{batch}.csv"
        code, _, err = _predict(app, capsys, model=exp["out"] / "cnn.onnx", input=tmp_path / "in.npz",
                                output=out, batch_size=batch)
        assert code == 0, err
        frames.append(pd.read_csv(out, keep_default_na=False))
    pd.testing.assert_frame_equal(frames[0], frames[1])
    assert frames[0]["trace"].tolist() == list(range(len(strain)))


# Peak RSS of this process image: VmHWM (ru_maxrss would include the forking pytest process).
MEASURE = """
import json, sys, numpy as np
from learn.deploy.runtime import load_model, predict_file

hwm = lambda: int(next(l for l in open("/proc/self/status") if l.startswith("VmHWM")).split()[1])
model = load_model(sys.argv[1])
base = hwm()
res = predict_file(model, sys.argv[2], sys.argv[3], batch_size=int(sys.argv[4]))
print(json.dumps({"n": res["n_traces"], "base_kB": base, "peak_kB": hwm()}))
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads VmHWM from /proc")
def test_predict_memory_does_not_grow_with_the_number_of_traces(exp, tmp_path):
    """Case 12: peak RSS for 40,000 traces within a few MB of that for 2,000 (one batch was 5.7x
    the input: 40,000 x 256 float32 is 41 MB, so about 230 MB more)."""
    rng = np.random.default_rng(0)
    base = np.load(exp["out"] / "heldout_sample.npz")["strain"].astype(np.float32)
    peaks = {}
    for n in (2_000, 40_000):
        strain = base[rng.integers(0, len(base), n)] * rng.uniform(0.9, 1.1, (n, 1)).astype(np.float32)
        np.savez(tmp_path / f"in{n}.npz", strain=strain, pressure_kPa=np.full(n, 230.0, np.float32),
                 speed_kmh=np.full(n, 60.0, np.float32))
        done = subprocess.run([sys.executable, "-c", MEASURE, str(exp["out"] / "cnn.onnx"),
                               str(tmp_path / f"in{n}.npz"),
                               str(tmp_path / f"p{n}.csv"), "1000"], capture_output=True, text=True, cwd=ROOT,
                              env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        peaks[n] = json.loads(done.stdout.strip().splitlines()[-1])
        assert peaks[n]["n"] == n and len(pd.read_csv(tmp_path / f"p{n}.csv")) == n
    grow_MB = (peaks[40_000]["peak_kB"] - peaks[2_000]["peak_kB"]) / 1024
    assert grow_MB < 20, peaks


# ------------------------------------------------------------------ drive model + tracker (issue 14)

@pytest.fixture(scope="module")
def life(exp, tmp_path_factory):
    """A drive model with its card and a tracker in one directory (as scripts/export.py writes them)."""
    return drive_model_dir(exp, tmp_path_factory.mktemp("life"))


def _track(app, capsys, life, inp, out, **cfg):
    return _predict(app, capsys, model=life / "drive.onnx", tracker=life / "tracker.json", input=inp,
                    output=out, **cfg)


def test_state_out_never_overwrites_a_file_the_run_reads(life, sample, app, capsys, tmp_path):
    """state_out= the model's card (or a link to it, the tracker, state_in) was written over silently."""
    inp, out = drives_file(sample, tmp_path / "in.npz"), tmp_path / "p.csv"
    code, _, err = _track(app, capsys, life, inp, out, state_out=tmp_path / "s.json")
    assert code == 0 and (tmp_path / "s.json").is_file(), err
    out.unlink()
    before = {p: p.read_bytes() for p in life.iterdir()}
    (tmp_path / "card.json").symlink_to(life / "drive.card.json")
    for state_out, what in ((life / "drive.card.json", "model card"), (tmp_path / "card.json", "model card"),
                            (life / "tracker.json", "tracker"), (tmp_path / "s.json", "state_in")):
        code, _, err = _track(app, capsys, life, inp, out, state_in=tmp_path / "s.json", state_out=state_out)
        assert_one_error(code, err, f"state_out='{state_out}' is the {what} file")
        assert "never overwritten" in err and not out.exists()
    (tmp_path / "s.csv").write_bytes((tmp_path / "s.json").read_bytes())  # state_in of any name
    code, _, err = _track(app, capsys, life, inp, tmp_path / "s.csv", state_in=tmp_path / "s.csv")
    assert_one_error(code, err, "is the state_in file")
    assert {p: p.read_bytes() for p in life.iterdir()} == before


def test_an_unwritable_state_out_is_refused_before_any_work(life, sample, app, capsys, tmp_path):
    """state_out= a directory (or in a missing one) failed after the CSV was written, naming a temp file."""
    inp, out = drives_file(sample, tmp_path / "in.npz"), tmp_path / "p.csv"
    (tmp_path / "dir.json").mkdir()
    for state_out, needle in ((tmp_path / "dir.json", "is an existing directory; give a file path ending in .json"),
                              (tmp_path / "no" / "s.json", "directory"), (tmp_path / "s.txt", "must end in .json")):
        code, _, err = _track(app, capsys, life, inp, out, state_out=state_out)
        assert_one_error(code, err, f"state_out='{state_out}'")
        assert needle in err and not out.exists()
    assert not [p for p in tmp_path.rglob("*") if temp_target(p)]


@pytest.mark.skipif(not mount_namespaces(), reason="needs unshare -rm for a read-only file system")
def test_a_read_only_state_out_directory_is_refused_before_any_work(life, sample, tmp_path):
    mnt, inp, out = tmp_path / "ro", drives_file(sample, tmp_path / "in.npz"), tmp_path / "p.csv"
    code = f"""
import json, subprocess, sys
p = subprocess.run([sys.executable, "scripts/predict.py", "model={life / 'drive.onnx'}",
                    "tracker={life / 'tracker.json'}", "input={inp}", "output={out}", "state_out={mnt}/s.json"],
                   capture_output=True, text=True)
print(json.dumps({{"rc": p.returncode, "stderr": p.stderr}}))
"""
    res = run_on_tmpfs(mnt, code, size="64k", read_only=True)
    assert_one_error(res["rc"], res["stderr"], f"state_out='{mnt}/s.json': directory '{mnt}' is not writable")
    assert not out.exists()


@pytest.mark.parametrize("name", ["cnn.onnx", "drive.onnx"])
def test_a_truncated_onnx_model_is_one_line(exp, life, sample, app, capsys, tmp_path, name):
    """A cut .onnx gave an InvalidProtobuf traceback (the drive-model probe read it before load_model)."""
    src = exp["out"] / name if name == "cnn.onnx" else life / name
    (tmp_path / name).write_bytes(src.read_bytes()[:5000])
    shutil.copy(src.with_name(src.name.split(".")[0] + ".card.json"), tmp_path)
    tracked = {"tracker": life / "tracker.json"} if name == "drive.onnx" else {}
    code, _, err = _predict(app, capsys, model=tmp_path / name, input=drives_file(sample, tmp_path / "in.npz"),
                            output=tmp_path / "p.csv", **tracked)
    assert_one_error(code, err, f"model='{tmp_path / name}' could not be loaded as .onnx")


@pytest.mark.parametrize("key, n, at", [("strain", 8, 0.0), ("strain", 800, 0.7), ("drive_id", 8, 0.0)])
def test_a_corrupt_deflated_npz_is_one_line(life, sample, app, capsys, tmp_path, key, n, at):
    """Bad deflated data gave a zlib.error traceback: in a header, in a later batch, in the drive ids."""
    rng = np.random.default_rng(0)
    strain = sample["strain"][rng.integers(0, len(sample["strain"]), n)] * rng.uniform(0.9, 1.1, (n, 1))
    arrays = {"strain": strain, "pressure_kPa": np.full(n, 230.0), "speed_kmh": np.full(n, 60.0),
              "drive_id": rng.integers(0, 1 << 40, n)}
    np.savez_compressed(tmp_path / "in.npz", **arrays)
    break_deflated(tmp_path / "in.npz", key, at)
    code, _, err = _predict(app, capsys, model=life / "drive.onnx", input=tmp_path / "in.npz",
                            output=tmp_path / "p.csv", batch_size=64)
    assert_one_error(code, err, f"array '{key}' cannot be read")
    assert "corrupted" in err and not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize("key, dtype", [("drive_id", "integers, floats or strings"),
                                        ("tyre_id", "integers, floats or strings"), ("odometer_km", "numbers [km]")])
def test_object_arrays_are_refused_by_name(life, sample, app, capsys, tmp_path, key, dtype):
    """An object array gave 'Object arrays cannot be loaded when allow_pickle=False' as a traceback."""
    inp = drives_file(sample, tmp_path / "in.npz", **{key: np.array([f"t{i // 2}" for i in range(8)], object)})
    code, _, err = _track(app, capsys, life, inp, tmp_path / "p.csv")
    assert_one_error(code, err,
                     f"array '{key}' holds Python objects (dtype object, never unpickled); it must be {dtype}")


@pytest.mark.parametrize("key, values, suffix", [
    ("drive_id", [0, 0, 1, 1, 2, np.nan, 3, 3], ".npz"), ("drive_id", [0, 0, 1, 1, 2, np.inf, 3, 3], ".npz"),
    ("tyre_id", [0, 0, np.nan, np.nan, 1, 1, 1, 1], ".npz"),  # a drive without a tyre: was a TypeError
    ("drive_id", ["a", "a", "b", "b", "c", None, "d", "d"], ".csv"), ("drive_id", [0, 0, 1, 1, 2, None, 3, 3], ".csv")])
def test_missing_ids_are_refused_by_name(life, sample, app, capsys, tmp_path, key, values, suffix):
    """A NaN drive_id silently dropped its traces (NaN == NaN is false: a 'drive nan' of 0 traces)."""
    values = np.array(values, object if suffix == ".csv" else float)
    inp = drives_file(sample, tmp_path / f"in{suffix}", **{key: values})
    bad = int(np.flatnonzero(pd.isna(values) | (values == np.inf))[0])
    tracker = {"tracker": life / "tracker.json"}
    for tracked in (tracker, {}) if key == "drive_id" else (tracker,):  # the drive model alone, and tracked
        code, _, err = _predict(app, capsys, model=life / "drive.onnx", input=inp, output=tmp_path / "p.csv",
                                **tracked)
        assert_one_error(code, err, f"{key} has ")
        assert f"non-finite value(s) (NaN, inf, empty) in trace(s) [{bad}" in err and not (tmp_path / "p.csv").exists()
