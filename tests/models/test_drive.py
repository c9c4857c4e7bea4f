"""Drive-level estimators: the fusion's error model, calibration and coverage; the exported graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learn.models.drive import Z90, DriveFusion, DriveGraph, DriveSetNet, fuse


def _drives(rng, n_drives=1000, n_traces=100, tau=0.15, c=2.0):
    """Per-trace estimates of the module's error model: m = t + b_tyre + e, e ~ N(0, c s^2)."""
    truth = rng.uniform(4.0, 10.0, n_drives)
    bias = rng.normal(0.0, tau, n_drives)
    s = rng.uniform(0.3, 1.5, (n_drives, n_traces))
    m = truth[:, None] + bias[:, None] + rng.standard_normal(s.shape) * np.sqrt(c) * s
    ids = np.repeat(np.arange(n_drives), n_traces)
    return m.ravel(), s.ravel(), np.repeat(truth, n_traces), ids


def test_fuse_is_the_inverse_variance_mean():
    out = fuse([1.0, 3.0, 10.0], [1.0, 1.0, 4.0], [7, 7, 9])
    assert out.loc[7, "mean"] == pytest.approx(2.0) and out.loc[7, "var_stat"] == pytest.approx(0.5)
    assert out.loc[9, "mean"] == pytest.approx(10.0) and out.loc[9, "n_traces"] == 1


def test_fusion_recovers_the_error_model_and_covers_90_percent():
    rng = np.random.default_rng(0)
    fusion = DriveFusion(min_std_mm=0.0).fit(*_drives(rng)[:2], *_drives(np.random.default_rng(0))[2:])
    assert fusion.variance_scale == pytest.approx(2.0, rel=0.05)
    assert fusion.tyre_std_mm == pytest.approx(0.15, rel=0.2)
    m, s, t, ids = _drives(np.random.default_rng(1))
    per = fusion.predict(m, s, ids)
    truth = t[::100]
    inside = (truth >= per["tread_depth_lo_mm"]) & (truth <= per["tread_depth_hi_mm"])
    assert 0.86 <= inside.mean() <= 0.94
    # the tyre term keeps the interval from shrinking to the statistical error alone
    assert per["tread_depth_std_mm"].min() >= fusion.tyre_std_mm


def test_without_the_tyre_term_the_interval_lies():
    m, s, t, ids = _drives(np.random.default_rng(2), tau=0.3)
    naive = DriveFusion(variance_scale=2.0, tyre_std_mm=0.0, min_std_mm=0.0).predict(m, s, ids)
    truth = t[::100]
    inside = (truth >= naive["tread_depth_lo_mm"]) & (truth <= naive["tread_depth_hi_mm"])
    assert inside.mean() < 0.6  # correlated errors do not average away


def test_interval_is_z90_wide():
    per = DriveFusion(variance_scale=1.0, tyre_std_mm=0.1).predict([5.0, 5.2], [0.2, 0.2], [1, 1])
    sd = np.sqrt(0.02 + 0.01)
    assert per["tread_depth_std_mm"][0] == pytest.approx(sd)
    assert per["tread_depth_hi_mm"][0] - per["tread_depth_lo_mm"][0] == pytest.approx(2 * Z90 * sd)


class _FakeCNN(torch.nn.Module):
    """predict_physical returning fixed per-trace means and stds (column 0: tread depth)."""

    gaussian_nll = True

    def predict_physical(self, strain, pressure_kPa, speed_kmh):
        m = strain[:, :1].repeat(1, 2)
        return m, strain[:, 1:2].repeat(1, 2)

    def embed(self, strain, pressure_kPa, speed_kmh):
        return strain[:, :4]


def test_drive_graph_equals_the_fusion():
    rng = np.random.default_rng(3)
    strain = np.zeros((50, 8), np.float32)
    strain[:, 0] = rng.uniform(5, 7, 50)
    strain[:, 1] = rng.uniform(0.2, 1.0, 50)
    fusion = DriveFusion(variance_scale=1.7, tyre_std_mm=0.12)
    ref = fusion.predict(strain[:, 0], strain[:, 1], np.zeros(50))
    m, sd = DriveGraph(_FakeCNN(), fusion)(torch.from_numpy(strain), torch.zeros(50), torch.zeros(50))
    assert float(m[0]) == pytest.approx(ref["tread_depth_mm"][0], rel=1e-5)
    assert float(sd[0]) == pytest.approx(ref["tread_depth_std_mm"][0], rel=1e-5)


def test_drive_set_net_is_permutation_invariant_and_masks_padding():
    torch.manual_seed(0)
    net = DriveSetNet(4, hidden=16).eval()
    x = torch.randn(1, 30, 4)
    a = net(x)
    b = net(x[:, torch.randperm(30)])
    assert torch.allclose(a[0], b[0], atol=1e-5) and torch.allclose(a[1], b[1], atol=1e-5)
    padded = torch.cat([x, torch.randn(1, 10, 4) * 100], dim=1)
    mask = torch.zeros(1, 40, dtype=torch.bool)
    mask[:, :30] = True
    c = net(padded, mask)
    assert torch.allclose(a[0], c[0], atol=1e-5)


def test_drive_graph_exports_to_onnx_with_a_dynamic_trace_count(tmp_path):
    import onnxruntime as ort

    from learn.deploy.export import export_drive_onnx
    from learn.models.cnn import StrainCNN

    torch.manual_seed(0)
    net = StrainCNN(n_angles=256, channels=(4, 8), hidden=16, gaussian_nll=True).eval()
    graph = DriveGraph(net, DriveFusion(variance_scale=1.3, tyre_std_mm=0.1))
    path = export_drive_onnx(graph, tmp_path / "drive.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for n in (1, 7, 300):
        x = (1e-3 * torch.randn(n, 256), torch.full((n,), 230.0), torch.full((n,), 60.0))
        got = sess.run(None, {"strain": x[0].numpy(), "pressure_kPa": x[1].numpy(), "speed_kmh": x[2].numpy()})
        with torch.no_grad():
            ref = graph(*x)
        assert got[0].shape == (1,) and np.allclose(got[0], ref[0].numpy(), atol=1e-4)
        assert np.allclose(got[1], ref[1].numpy(), atol=1e-4)
