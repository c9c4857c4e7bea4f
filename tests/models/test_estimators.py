"""Feature pipelines: each family learns a known function, GP std, skops round trip, errors."""

import numpy as np
import pandas as pd
import pytest

from learn.models import estimators as models
from learn.models.artifacts import load_feature_model, save_feature_model
from learn.models.features import FEATURE_NAMES, KNOWN_INPUTS

COLS = list(FEATURE_NAMES) + list(KNOWN_INPUTS)


def _data(n=300, seed=0):
    rng = np.random.default_rng(seed)
    X = pd.DataFrame(rng.standard_normal((n, len(COLS))), columns=COLS)
    y = np.stack([10.0 - 2.0 * np.tanh(X.iloc[:, 0]) + 0.5 * X.iloc[:, 1],
                  4000 + 800 * X.iloc[:, 2] + 200 * X.iloc[:, 3] ** 2], 1)
    return X, y


FAMILIES = {
    "ridge": lambda: models.ridge(alpha=1.0, degree=2),
    "gpr": lambda: models.gpr(),
    "svr": lambda: models.svr(C=10.0, epsilon=0.01),
    "gbt": lambda: models.gbt(max_iter=60),
}


@pytest.mark.parametrize("name", FAMILIES)
def test_family_learns_and_roundtrips(name, tmp_path):
    X, y = _data(300 if name == "gpr" else 1000)
    Xt, yt = _data(200, seed=1)
    est = FAMILIES[name]().fit(X, y)
    mean, std = models.predict_with_std(est, Xt)
    assert mean.shape == (200, 2)
    rel = np.sqrt(np.mean((mean - yt) ** 2, 0)) / yt.std(0)
    assert np.all(rel < 0.5), rel  # far better than predicting the mean (rel = 1)
    if name == "gpr":
        assert std.shape == (200, 2) and np.all(std > 0)
        far = models.predict_with_std(est, Xt * 10)[1]  # far from the data: more uncertain
        assert np.median(far[:, 0]) > np.median(std[:, 0])
    else:
        assert std is None
    path = save_feature_model(est, name, 5, tmp_path)
    assert path.name == f"{name}.skops"
    again = load_feature_model(path)
    np.testing.assert_allclose(models.predict_with_std(again, Xt)[0], mean, rtol=1e-10)


@pytest.mark.parametrize("factory, kwargs, match", [
    (models.ridge, {"alpha": 0.0}, "alpha"),
    (models.ridge, {"degree": 0}, "degree"),
    (models.gpr, {"length_scale": -1.0}, "length_scale"),
    (models.svr, {"C": 0.0}, "C"),
    (models.gbt, {"learning_rate": 0.0}, "learning_rate"),
])
def test_bad_hyperparameters(factory, kwargs, match):
    with pytest.raises(ValueError, match=match):
        factory(**kwargs)


def test_gpr_finds_a_weak_signal_in_many_noisy_features():
    """Tread depth from one trace is a weak signal spread over ~20 correlated features: the GP must
    not settle on a short length scale that explains it as noise and predicts ~the mean (this
    seed does so with a lower length-scale bound of 0.01: R^2 -0.01 instead of 0.18)."""
    rng = np.random.default_rng(11)
    X = rng.standard_normal((900, 23))
    X[:, 12:] = X[:, :11] + 0.3 * rng.standard_normal((900, 11))
    signal = X @ rng.normal(size=23)
    y = np.stack([8.0 + 0.5 * signal / signal.std() + rng.normal(0, 1.0, 900), 4000 + 800 * X[:, 2]], 1)
    X = pd.DataFrame(np.c_[X, np.zeros((900, len(COLS) - 23))], columns=COLS)
    est = models.gpr().fit(X.iloc[:600], y[:600])
    mean, _ = models.predict_with_std(est, X.iloc[600:])
    r2 = 1 - np.mean((mean[:, 0] - y[600:, 0]) ** 2) / np.var(y[600:, 0])
    assert r2 > 0.1, r2
