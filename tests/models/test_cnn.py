"""StrainCNN: scaling inside the graph as buffers, physical-unit forward, determinism, errors."""

import pytest
import torch

from learn.models.artifacts import load_cnn, save_cnn
from learn.models.cnn import PackedInputs, StrainCNN


def _fit_sample(n=64):
    g = torch.Generator().manual_seed(7)
    phi = torch.linspace(-torch.pi, torch.pi, 257)[:-1]
    amp = 1 + 0.3 * torch.rand(n, 1, generator=g)
    strain = 1e-3 * amp * torch.exp(-(phi / 0.3) ** 2) + 1e-5 * torch.randn(n, 256, generator=g)
    targets = torch.stack([8.0 + 2.0 * torch.randn(n, generator=g), 4500.0 + 1000.0 * torch.randn(n, generator=g)], 1)
    return strain, 230.0 + 30.0 * torch.randn(n, generator=g), 70.0 + 25.0 * torch.randn(n, generator=g), targets


def _net(**kw):
    torch.manual_seed(0)
    net = StrainCNN(n_angles=256, channels=(4, 8), hidden=16, n_harmonics=24, **kw)
    net.fit_normalisation(*_fit_sample())
    return net.eval()


def _inputs(n=5):
    g = torch.Generator().manual_seed(1)
    return (1e-3 * torch.randn(n, 256, generator=g), torch.full((n,), 240.0), torch.full((n,), 60.0))


def test_buffers_hold_all_scaling():
    net = _net()
    names = set(dict(net.named_buffers()))
    assert {"dft", "window_mean", "window_std", "side_mean", "side_std",
            "target_mean", "target_std"} <= names
    td, load = net(*_inputs())
    # outputs are de-standardised by the target buffers
    x, s = net.scale_inputs(*_inputs())
    mu, _ = net.forward_scaled(x, s)
    torch.testing.assert_close(td, mu[:, 0] * net.target_std[0] + net.target_mean[0])
    torch.testing.assert_close(load, mu[:, 1] * net.target_std[1] + net.target_mean[1])
    _, _, _, targets = _fit_sample()
    torch.testing.assert_close(net.target_mean, targets.mean(0))
    # changing a buffer changes the physical output: the scaling is in the graph
    net.target_mean[1] += 100.0
    torch.testing.assert_close(net(*_inputs())[1], load + 100.0)


def test_save_load_roundtrip_and_packed(tmp_path):
    net = _net(gaussian_nll=True)
    path = save_cnn(net, {"n_angles": 256, "channels": [4, 8], "hidden": 16, "n_harmonics": 24,
                          "gaussian_nll": True}, tmp_path)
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


def test_gain_error_cannot_pass_for_wear():
    """Both views are divided by the spectral norm: a 2 % gauge gain changes only log(norm)."""
    net = _net()
    strain, p, v = _inputs()
    x1, s1 = net.scale_inputs(strain, p, v)
    x2, s2 = net.scale_inputs(1.02 * strain, p, v)
    torch.testing.assert_close(x1, x2, rtol=1e-5, atol=1e-4)  # float32 rounding of standardised values
    torch.testing.assert_close(s1[:, :-1], s2[:, :-1], rtol=1e-5, atol=1e-4)
    assert torch.all(s2[:, -1] > s1[:, -1])


def test_spectral_branch_is_the_ring_harmonics():
    """The DFT buffer returns the coefficients of cos(n phi) / sin(n phi), n >= 2."""
    net = _net()
    phi = torch.linspace(-torch.pi, torch.pi, 257)[:-1]
    trace = 1e-3 * (0.7 * torch.cos(3 * phi) - 0.2 * torch.sin(5 * phi))[None, :]
    spec = (trace * 1e6) @ net.dft.float() * net.dft_scale
    m = net.dft.shape[1] // 2
    # float16 basis: coefficients to 1e-3 relative, the other harmonics near zero
    torch.testing.assert_close(spec[0, 1], torch.tensor(700.0), atol=0.0, rtol=1e-3)  # n = 3, cosine
    torch.testing.assert_close(spec[0, m + 3], torch.tensor(200.0), atol=0.0, rtol=1e-3)  # n = 5, -sine
    assert float(spec[0].abs().sum()) == pytest.approx(900.0, rel=5e-3)


@pytest.mark.parametrize("kw, match", [
    ({"n_harmonics": 200}, "n_harmonics"),
    ({"kernel_size": 4}, "odd"),
    ({"dropout": 1.0}, "dropout"),
    ({"channels": ()}, "channels"),
    ({"window": 0.0}, "window"),
    ({"window": 0.02}, "window"),
    ({"decimate": 0}, "decimate"),
])
def test_bad_construction(kw, match):
    args = {"n_angles": 256, "channels": (4, 8), "n_harmonics": 24, **kw}
    with pytest.raises(ValueError, match=match):
        StrainCNN(**args)


def test_bad_normalisation():
    net = StrainCNN(n_angles=256, channels=(4, 8), n_harmonics=24)
    strain, p, v, t = _fit_sample()
    with pytest.raises(ValueError, match="strain must have shape"):
        net.fit_normalisation(strain[:, :10], p, v, t)
    with pytest.raises(ValueError, match="targets"):
        net.fit_normalisation(strain, p, v, t[:, :1])
    bad = strain.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="finite"):
        net.fit_normalisation(bad, p, v, t)
