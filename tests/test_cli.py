"""learn.cli: every user-facing error of the apps is one ``error:`` line and exit status 2, never a
traceback; a bug keeps its traceback (issue 11, cases 4 and 10)."""

from __future__ import annotations

import errno
from dataclasses import dataclass

import pytest
from hydra.errors import InstantiationException
from omegaconf import OmegaConf
from omegaconf.errors import ValidationError

from learn.cli import error_message, one_line_errors
from learn.config import ConfigError
from tests.helpers.apps import in_process


def test_error_message_of_each_kind():
    assert error_message(ConfigError("n_traces must be >= 1, got 0\nmore")) == "n_traces must be >= 1, got 0"
    assert error_message(OSError(errno.ENOSPC, "No space left on device", "/d/x.npy")).startswith(
        "/d/x.npy: no space left on the device")
    assert error_message(PermissionError(errno.EACCES, "Permission denied", "/ro/p.csv")) == \
        "/ro/p.csv: Permission denied"
    wrapped = InstantiationException("Error in call to target 'WearDataModule':\nConfigError(...)")
    wrapped.__cause__ = ConfigError("data.batch_size must be an integer >= 1, got 0")
    assert error_message(wrapped) == "data.batch_size must be an integer >= 1, got 0"
    bug = InstantiationException("Error in call")
    bug.__cause__ = KeyError("x")
    assert error_message(bug) is None and error_message(KeyError("x")) is None
    with pytest.raises(ValidationError) as exc:
        OmegaConf.structured(_Typed).n = "many"
    assert "many" in error_message(exc.value) and "\n" not in error_message(exc.value)


@dataclass
class _Typed:
    n: int = 0


def test_one_line_errors_exit_2_and_keeps_bugs(capsys):
    @one_line_errors
    def bad():
        raise ConfigError("seed must be >= 0, got -1")

    with pytest.raises(SystemExit) as exc:
        bad()
    assert exc.value.code == 2 and capsys.readouterr().err == "error: seed must be >= 0, got -1\n"

    @one_line_errors
    def buggy():
        raise ZeroDivisionError("a bug")

    with pytest.raises(ZeroDivisionError):
        buggy()


def test_a_config_error_of_generate_is_one_line(tmp_path, capsys, monkeypatch):
    """A ConfigError printed a traceback (exit 1): now one line, exit 2, nothing created
    (scripts/generate.py's main() in this process, as its command line runs it)."""
    res = in_process("generate.py", f"out_dir={tmp_path / 'd'}", "n_traces=0", f"hydra.run.dir={tmp_path / 'h'}",
                     capsys=capsys, monkeypatch=monkeypatch)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == "error: n_traces must be [1, 1073741824], got 0"
    assert not (tmp_path / "d").exists()


def test_training_on_a_corrupted_dataset_exits_2_naming_the_file(tmp_path, capsys):
    """Case 4: a training run on a flipped-byte dataset exited 0; now it stops before any fit
    (the train app's task function, as scripts/train.py runs it under Hydra)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import open_dict

    from learn.config import CONF_DIR
    from learn.data import make_tiny_dataset
    from learn.experiment.train import train

    ds = make_tiny_dataset(tmp_path / "data", n_traces=96, seed=1)
    shard = ds.path / "shard-00001.strain.npy"
    with open(shard, "r+b") as f:
        f.seek(128 + 403)
        f.write(b"\x7b")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=["model=ridge", "experiment=tiny", "logger=none", f"data.path={ds.path}",
                                          f"paths.output_dir={tmp_path / 'run'}"])
    with open_dict(cfg):
        cfg.hydra = None
    with pytest.raises(SystemExit) as exc:
        one_line_errors(train)(cfg)
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("INFO")]
    assert exc.value.code == 2 and len(err) == 1, err
    assert err[0].startswith(f"error: {ds.path} is corrupted: shard-00001.strain.npy: SHA-256 mismatch")
    assert not (tmp_path / "run" / "metrics.json").exists()
