"""Bad training settings fail up front with one ``error:`` line naming the key and its valid range
(scripts/train.py run in-process), instead of a traceback or a run that trains nothing."""

import pytest

from learn.config import ConfigError
from learn.experiment.schema import check_model, check_trainer
from tests.helpers.apps import in_process

#: override(s) -> what the one error line says (the key and its valid range).
BAD = {
    "trainer.max_epochs=-1": "trainer.max_epochs must be >= 1, got -1",  # Lightning: no limit
    "trainer.max_epochs=0": "trainer.max_epochs must be >= 1, got 0",    # trained nothing, wrote a report
    "trainer.max_epochs=abc": "trainer.max_epochs must be an integer >= 1, got 'abc'",
    "trainer.max_epochs=1.5": "trainer.max_epochs must be an integer >= 1, got 1.5",
    "trainer.min_epochs=-3": "trainer.min_epochs must be [0, 1], got -3",
    "trainer.min_epochs=2": "trainer.min_epochs must be [0, 1], got 2",  # above max_epochs (experiment=tiny: 1)
    "trainer.accumulate_grad_batches=0": "trainer.accumulate_grad_batches must be >= 1, got 0",
    "model=ridge model.max_train_traces=0": "model.max_train_traces must be >= 2, got 0",
    "model=ridge model.max_train_traces=-5": "model.max_train_traces must be >= 2, got -5",
    "model=ridge model.smooth_samples=-1": "model.smooth_samples must be >= 1, got -1",
    "model=ridge model.learning_curve_fractions=[1.5]": "model.learning_curve_fractions must lie in (0, 1), got 1.5",
    "model=gbt model.estimator.max_leaf_nodes=1": "model.estimator.max_leaf_nodes must be an integer >= 2, got 1",
    "model.module.optimizer.lr=-1": "model.module.optimizer.lr must lie in (0, inf], got -1",
    "data.norm_traces=0": "data.norm_traces must be >= 2, got 0",
    "data.norm_traces=1": "data.norm_traces must be >= 2, got 1",  # a std needs two traces
    # the named sets must be what splits.py says they are (the tiny data: levels 0 to 6 mm)
    "split.heldout.interpolation=[0.0]": "split.heldout.interpolation levels [0.0] mm must lie inside the "
                                         "training range (0.5, 5.5) mm",
    "split.heldout.extrapolation=[3.0] split.heldout.interpolation=[1.5]":
        "split.heldout.extrapolation levels [3.0] mm must lie outside the training range (0, 6) mm",
}


@pytest.mark.parametrize("override", list(BAD))
def test_bad_setting_is_one_error_line_before_any_work(override, tiny, tmp_path, capsys, monkeypatch):
    res = in_process("train.py", f"data.path={tiny}", "logger=none", "experiment=tiny", "torch_threads=1",
                     f"hydra.run.dir={tmp_path / 'run'}", *override.split(), cwd=tmp_path, capsys=capsys,
                     monkeypatch=monkeypatch)
    errors = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
    assert res.returncode == 2 and "Traceback" not in res.stderr + res.stdout, res.stderr
    assert len(errors) == 1 and errors[0].startswith(f"error: {BAD[override]}"), res.stderr
    assert not list(tmp_path.rglob("metrics.json")) and not list(tmp_path.rglob("model"))


def test_good_trainer_and_model_sections_pass():
    check_trainer({"max_epochs": 3, "min_epochs": 3, "num_sanity_val_steps": -1, "gradient_clip_val": None})
    check_model({"max_train_traces": None, "smooth_samples": 1, "learning_curve_fractions": None})
    with pytest.raises(ConfigError, match=r"^trainer.max_epochs must be an integer >= 1, got None$"):
        check_trainer({"min_epochs": 1})  # null would be Lightning's 1000 epochs, cosine T_max null
