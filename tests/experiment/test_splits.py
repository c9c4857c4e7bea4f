"""Wear-level splits: nothing of a held-out level reaches train or val."""

import numpy as np
import pytest

from learn.experiment.splits import WearLevelSplit

LEVELS = np.arange(13) * 0.5


def _wear(n_per=20, seed=0):
    rng = np.random.default_rng(seed)
    return rng.permutation(np.repeat(LEVELS, n_per))


def test_heldout_levels_never_in_train_or_val():
    w = _wear()
    s = WearLevelSplit(seed=3)
    idx = s.split(w)
    held = [1.5, 3.0, 4.5, 6.0]
    assert not np.isin(w[idx.train], held).any()
    assert not np.isin(w[idx.val], held).any()
    assert set(w[idx.heldout["interpolation"]]) == {1.5, 3.0, 4.5}
    assert set(w[idx.heldout["extrapolation"]]) == {6.0}
    everything = np.concatenate([idx.train, idx.val, *idx.heldout.values()])
    assert np.array_equal(np.sort(everything), np.arange(w.size))  # a partition
    assert idx.train_levels_mm == tuple(x for x in LEVELS if x not in held)


def test_val_is_stratified_and_seeded():
    w = _wear(50)
    a, b = WearLevelSplit(seed=1).split(w), WearLevelSplit(seed=1).split(w)
    c = WearLevelSplit(seed=2).split(w)
    assert np.array_equal(a.val, b.val) and not np.array_equal(a.val, c.val)
    counts = {x: int((w[a.val] == x).sum()) for x in a.train_levels_mm}
    assert set(counts.values()) == {5}


def test_leave_one_level_out_folds():
    w = _wear()
    s = WearLevelSplit()
    idx = s.split(w)
    folds = list(s.leave_one_level_out(w, idx.train))
    inner = idx.train_levels_mm[1:-1]
    assert [f[0] for f in folds] == list(inner)
    for level, fit, test in folds:
        assert set(w[test]) == {level} and level not in set(w[fit])
    with pytest.raises(ValueError, match="held-out level"):
        list(s.leave_one_level_out(w, np.arange(w.size)))


@pytest.mark.parametrize("kwargs, match", [
    ({"heldout": {"interpolation": [1.0], "extrapolation": [1.0]}}, "in both"),
    ({"heldout": {"interpolation": []}}, "at least one"),
    ({"heldout": {}}, "non-empty"),
    ({"val_fraction": 0.0}, "val_fraction"),
    ({"heldout": {"interpolation": [-1.0]}}, ">= 0"),
])
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WearLevelSplit(**kwargs)


def test_missing_level_and_too_few_training_levels():
    w = _wear()
    with pytest.raises(ValueError, match="have no trace"):
        WearLevelSplit(heldout={"interpolation": [2.25]}).split(w)
    with pytest.raises(ValueError, match="two training wear levels"):
        WearLevelSplit(heldout={"interpolation": list(LEVELS[1:])}).split(w)


def test_set_names_must_match_the_training_levels():
    w = _wear()  # levels 0 to 6 mm
    with pytest.raises(ValueError, match=r"split.heldout.interpolation levels \[0.0\] mm must lie inside the "
                                         r"training range \(0.5, 5.5\) mm"):
        WearLevelSplit(heldout={"interpolation": [0.0], "extrapolation": [6.0]}).split(w)
    with pytest.raises(ValueError, match=r"split.heldout.extrapolation levels \[3.0\] mm must lie outside"):
        WearLevelSplit(heldout={"interpolation": [1.5], "extrapolation": [3.0]}).split(w)
    # the most and the least worn level are both extrapolation; other names are not checked
    WearLevelSplit(heldout={"interpolation": [3.0], "extrapolation": [0.0, 6.0], "other": [0.5]}).split(w)
