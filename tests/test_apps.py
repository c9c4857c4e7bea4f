"""The command-line apps as a user first meets them (issue 21): ``--help`` says what each does
with its main keys, units and current values; a composition error is one ``error:`` line and exit
status 2; a command whose extra is missing says in one line which extra to install."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from omegaconf import OmegaConf

import learn.apps.evaluate  # noqa: F401  (registers the schemas that compose() needs)
import learn.apps.export  # noqa: F401
import learn.apps.generate  # noqa: F401
from learn.cli import composition_message
from learn.config import compose
from tests.helpers import ROOT
from tests.helpers.apps import in_process

#: script -> (command name, a key its --help shows with the composed value)
APPS = {"generate.py": ("treadwear-generate", "n_traces"), "train.py": ("treadwear-train", "trainer.max_epochs"),
        "evaluate.py": ("treadwear-evaluate", "drives.duration_s"), "export.py": ("treadwear-export", "n_parity"),
        "predict.py": ("treadwear-predict", "batch_size"), "reproduce_paper.py": ("treadwear-paper", "speed_kmh")}


def _run(*args, code=None, cwd=ROOT):
    cmd = [sys.executable, "-c", code, *args] if code else [sys.executable, *args]
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=120,
                          env={**env, "PYTHONPATH": str(ROOT)})


@pytest.mark.parametrize("script", sorted(APPS))
def test_help_says_what_the_app_does(script, capsys, monkeypatch):
    command, key = APPS[script]
    res = in_process(script, "--help", capsys=capsys, monkeypatch=monkeypatch)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert out.startswith(f"{command}: ") and "is powered by Hydra" not in out
    assert "Example" in out and f"Usage: {command}" in out
    assert any(unit in out for unit in ("[mm]", "[N]", "[kPa]", "[km/h]", "[s]", "[-]"))
    if script != "predict.py":  # the value shown is the composed config's, not a copy
        assert f"{key}={OmegaConf.select(compose(script[:-3]), key)}" in out


def test_help_follows_the_overrides_and_generate_lists_no_training_groups(capsys, monkeypatch):
    out = in_process("generate.py", "n_traces=4096", "--help", capsys=capsys, monkeypatch=monkeypatch).stdout
    assert "n_traces=4096" in out
    for training in ("trainer", "callbacks", "model=", "logger", "split", "experiment"):
        assert training not in out, training
    drives = in_process("generate.py", "--config-name", "generate_drives", "--help", capsys=capsys,
                         monkeypatch=monkeypatch)
    assert drives.returncode == 0 and "n_drives=100" in drives.stdout and "drive.duration_s=600.0" in drives.stdout


def test_a_template_that_names_the_config_groups_still_lists_them(capsys, monkeypatch):
    # conf/hydra/help's templates show no group list, so it is not made for them (learn/cli.py);
    # Hydra's own template names both lists and gets them
    out = in_process("train.py", "hydra/help=default", "--help", capsys=capsys, monkeypatch=monkeypatch).stdout
    assert "== Configuration groups ==" in out and "model: cnn, cnn_nll, gbt, gpr, ridge, svr" in out


@pytest.mark.parametrize("script, override, says", [
    ("predict.py", "foo=1", "Could not override 'foo': Key 'foo' is not in struct"),
    ("train.py", "model=nope", "available options in 'model': cnn, cnn_nll, gbt, gpr, ridge, svr"),
    ("export.py", "n_parity=abc", "could not be converted to Integer"),
    ("reproduce_paper.py", "slip_ratio=[1", "no viable alternative at input '[1'"),
])
def test_a_composition_error_is_one_line_and_exit_2(script, override, says, tmp_path, capsys, monkeypatch):
    res = in_process(script, override, cwd=tmp_path, capsys=capsys, monkeypatch=monkeypatch)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.stderr, res.stderr
    assert says in lines[0] and lines[0].endswith(f"(see {script} --help)")
    assert not list(tmp_path.iterdir())  # nothing written


def test_composition_message_of_a_bad_value_names_the_key():
    from hydra.errors import ConfigCompositionException
    from omegaconf.errors import ValidationError

    exc = ConfigCompositionException("Error merging override n_parity=abc")
    cause = ValidationError("Value 'abc' of type 'str' could not be converted to Integer\n    full_key: n_parity")
    cause.full_key = "n_parity"
    exc.__cause__ = cause
    msg = composition_message(exc)
    assert msg == "Error merging override n_parity=abc: Value 'abc' of type 'str' could not be converted to Integer"


#: Starts an app with the given modules hidden, as on a core install (find_spec sees None).
HIDE = ("import sys\nfor m in sys.argv[2].split(','): sys.modules[m] = None\n"
        "sys.argv = [sys.argv[1], *sys.argv[3:]]\nimport importlib\n"
        "importlib.import_module('learn.apps.' + sys.argv[0]).main()")


@pytest.mark.parametrize("app, hidden, args, extra", [
    ("train", "torch,mlflow", ["model=ridge"], "[train]"), ("run_all", "torch,lightning", [], "[train]"),
    ("generate", "mlflow,matplotlib", ["n_traces=8"], "[train]"), ("export", "onnxscript", [], "[export]"),
])
def test_a_missing_extra_is_one_line_naming_it(app, hidden, args, extra, tmp_path):
    res = _run(app, hidden, *args, code=HIDE, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: treadwear-"), res.stderr
    assert extra in lines[0] and f"pip install 'treadwear{extra}'" in lines[0]


def test_help_works_without_the_extras():
    res = _run("train", "torch,lightning,mlflow", "--help", code=HIDE)
    assert res.returncode == 0 and res.stdout.startswith("treadwear-train: "), res.stderr


def test_run_all_help_is_its_own():
    res = _run(str(ROOT / "scripts" / "run_all.py"), "--help")
    assert res.returncode == 0 and res.stdout.startswith("usage: treadwear-run")
    assert "job id" in res.stdout and "--models" in res.stdout
