"""StrainCNN: scaling inside the graph as buffers, physical-unit forward, determinism, errors."""

import numpy as np
import pytest
import torch

from learn.cnn import PackedInputs, StrainCNN
from learn.evaluation import load_cnn, save_cnn


def _net(**kw):
    torch.manual_seed(0)
    net = StrainCNN(n_angles=256, channels=(4, 8), hidden=16, **kw)
    net.set_normalisation(torch.full((256,), 100.0), torch.full((256,), 50.0),
                          torch.tensor([230.0, 70.0]), torch.tensor([30.0, 25.0]),
                          torch.tensor([8.0, 4500.0]), torch.tensor([2.0, 1000.0]))
    return net.eval()


def _inputs(n=5):
    g = torch.Generator().manual_seed(1)
    return (1e-3 * torch.randn(n, 256, generator=g), torch.full((n,), 240.0), torch.full((n,), 60.0))


def test_buffers_hold_all_scaling():
    net = _net()
    names = set(dict(net.named_buffers()))
    assert {"strain_mean_ue", "strain_std_ue", "scalar_mean", "scalar_std",
            "target_mean", "target_std"} <= names
    td, load = net(*_inputs())
    # outputs are de-standardised by the target buffers
    x, s = net.scale_inputs(*_inputs())
    mu, _ = net.forward_scaled(x, s)
    torch.testing.assert_close(td, mu[:, 0] * 2.0 + 8.0)
    torch.testing.assert_close(load, mu[:, 1] * 1000.0 + 4500.0)
    # changing a buffer changes the physical output: the scaling is in the graph
    net.target_mean[1] += 100.0
    torch.testing.assert_close(net(*_inputs())[1], load + 100.0)


def test_save_load_roundtrip_and_packed(tmp_path):
    net = _net(gaussian_nll=True)
    path = save_cnn(net, {"n_angles": 256, "channels": [4, 8], "hidden": 16, "gaussian_nll": True},
                    tmp_path)
    again = load_cnn(path)
    for a, b in zip(net(*_inputs()), again(*_inputs()), strict=True):
        torch.testing.assert_close(a, b)
    mean, std = again.predict_physical(*_inputs())
    assert torch.all(std > 0)
    x = PackedInputs.pack(*(t.numpy() for t in _inputs()))
    packed = PackedInputs(again)(torch.from_numpy(x))
    torch.testing.assert_close(packed[:, 0], again(*_inputs())[0])


def test_batch_independent_in_eval():
    net = _net()
    full = net(*_inputs(6))[0]
    one = net(*(t[:1] for t in _inputs(6)))[0]
    torch.testing.assert_close(full[:1], one)


@pytest.mark.parametrize("kw, match", [
    ({"n_angles": 102}, "divisible"),
    ({"kernel_size": 4}, "odd"),
    ({"dropout": 1.0}, "dropout"),
    ({"channels": ()}, "channels"),
])
def test_bad_construction(kw, match):
    args = {"n_angles": 256, "channels": (4, 8), **kw}
    with pytest.raises(ValueError, match=match):
        StrainCNN(**args)


def test_bad_normalisation():
    net = StrainCNN(n_angles=256, channels=(4, 8))
    with pytest.raises(ValueError, match="strain_std_ue must be > 0"):
        net.set_normalisation(np.zeros(256), np.zeros(256), np.zeros(2), np.ones(2),
                              np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match="shape"):
        net.set_normalisation(np.zeros(10), np.ones(256), np.zeros(2), np.ones(2),
                              np.zeros(2), np.ones(2))
