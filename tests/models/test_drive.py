"""Drive-level estimators: the fusion's error model, calibration and coverage; the exported graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learn.models.drive import Z90, DriveFusion, fuse, physical_interval, sub_drive_means
from learn.models.drive_graph import DriveGraph
from learn.models.drive_pool import fit_mean_pool
from tests.helpers.drive_onnx import assert_onnx_matches_eager, tiny_gaussian_cnn


def _drives(rng, n_drives=1000, n_traces=100, tau=0.15, c=2.0, offset=0.0, slope=1.0):
    """Per-trace estimates of the module's error model: m = a + b (t + u_tyre) + e, e ~ N(0, c s^2)."""
    truth = rng.uniform(4.0, 10.0, n_drives)
    bias = rng.normal(0.0, tau, n_drives)
    s = rng.uniform(0.3, 1.5, (n_drives, n_traces))
    m = offset + slope * (truth[:, None] + bias[:, None]) + rng.standard_normal(s.shape) * np.sqrt(c) * s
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


def test_fusion_undoes_the_shrinkage_of_per_trace_estimates():
    """Estimates shrunk towards the middle (m = 2 + 0.7 t): the fitted line is inverted, so the
    fused drives are unbiased at every depth and their intervals still cover 90 %."""
    fusion = DriveFusion(min_std_mm=0.0).fit(*_drives(np.random.default_rng(4), offset=2.0, slope=0.7))
    assert fusion.slope == pytest.approx(0.7, rel=0.03) and fusion.offset_mm == pytest.approx(2.0, abs=0.2)
    assert fusion.tyre_std_mm == pytest.approx(0.15, rel=0.25)
    m, s, t, ids = _drives(np.random.default_rng(5), offset=2.0, slope=0.7)
    per = fusion.predict(m, s, ids)
    truth = t[::100]
    err = per["tread_depth_mm"].to_numpy() - truth
    deep, shallow = truth > 8.5, truth < 5.5
    assert abs(err[deep].mean()) < 0.05 and abs(err[shallow].mean()) < 0.05
    assert 0.86 <= ((truth >= per["tread_depth_lo_mm"]) & (truth <= per["tread_depth_hi_mm"])).mean() <= 0.94
    naive = fuse(m, s**2, ids)["mean"].to_numpy() - truth
    assert naive[deep].mean() < -0.3 < 0.3 < naive[shallow].mean()  # what the line removes


@pytest.mark.parametrize("n_tyres", [3, 5])
def test_fusion_calibrated_on_few_tyres_still_covers_90_percent(n_tyres):
    """A calibration on a few tyres (two drives each, shrunk estimates m = 0.5 + 0.9 t + u + e,
    tau 0.5 mm): the line's degrees of freedom and Student's quantile keep the intervals honest
    across calibrations (mean coverage of new tyres measured 0.94 / 0.87 at 3 / 5 tyres, 0.85 / 0.88
    at 8 / 20; without them 0.48 / 0.67 / 0.73 / 0.85: with two depths the line went through both
    means and left tau at 0)."""
    rng = np.random.default_rng(n_tyres)

    def tyres(n, drives):
        t, u = rng.choice(np.arange(1.0, 10.0), n), rng.normal(0.0, 0.5, n)
        k = np.repeat(np.arange(n), drives * 40)
        drive = k * drives + np.tile(np.repeat(np.arange(drives), 40), n)
        return 0.5 + 0.9 * t[k] + u[k] + rng.normal(0.0, 1.0, k.size), np.ones(k.size), t[k], drive, k

    cover = []
    for _ in range(60):
        fusion = DriveFusion().fit(*tyres(n_tyres, 2))
        m, s, t, drive, _ = tyres(100, 1)
        per = fusion.predict(m, s, drive)
        truth = t[::40]
        cover.append(((truth >= per["tread_depth_lo_mm"]) & (truth <= per["tread_depth_hi_mm"])).mean())
    assert np.mean(cover) >= 0.85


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
    """embed_and_predict returning fixed per-trace means and stds (column 0: tread depth)."""

    gaussian_nll = True

    def embed_and_predict(self, strain, pressure_kPa, speed_kmh):
        return strain[:, :4], strain[:, :1].repeat(1, 2), strain[:, 1:2].repeat(1, 2)


def test_drive_graph_equals_the_fusion():
    rng = np.random.default_rng(3)
    strain = np.zeros((50, 8), np.float32)
    strain[:, 0] = rng.uniform(5, 7, 50)
    strain[:, 1] = rng.uniform(0.2, 1.0, 50)
    fusion = DriveFusion(variance_scale=1.7, tyre_std_mm=0.12, offset_mm=1.5, slope=0.8)
    ref = fusion.predict(strain[:, 0], strain[:, 1], np.zeros(50))
    m, sd, inside = DriveGraph(_FakeCNN(), fusion)(torch.from_numpy(strain), torch.zeros(50), torch.zeros(50))
    assert float(m[0]) == pytest.approx(ref["tread_depth_mm"][0], rel=1e-5)
    assert float(sd[0]) == pytest.approx(ref["tread_depth_std_mm"][0], rel=1e-5)
    assert float(inside[0]) == 1.0


@pytest.mark.parametrize("mean", [-20.0, -0.5, 0.3, 5.0, 10.5, 13.0, 40.0])
def test_physical_interval_never_leaves_the_tyre_range(mean):
    """The drive estimate on the physical range [0, new depth]: inside it, far from the ends, the
    Gaussian's own mean and 90 % interval; beyond an end, pulled into the range, never out."""
    new = 10.76
    med, lo, hi = physical_interval(np.array([mean]), np.array([0.4]), new)
    assert med[0] == pytest.approx(min(max(mean, 0.0), new))
    assert 0.0 <= lo[0] <= med[0] <= hi[0] <= new
    if 2.0 < mean < new - 2.0:
        assert med[0] == pytest.approx(mean, abs=1e-9)
        assert hi[0] - lo[0] == pytest.approx(2 * Z90 * 0.4, rel=1e-6)
    if mean < -5 or mean > new + 5:
        assert hi[0] - lo[0] < 0.4  # all the mass at the end: a narrow interval at it
        assert med[0] == pytest.approx(0.0 if mean < 0 else new, abs=0.1)


def test_physical_interval_keeps_90_percent_coverage_at_the_ends():
    """A tyre at 0.2 mm, at new depth or in between, estimated with Gaussian errors: the intervals
    on the range still cover it about 90 % of the time (a prior, not a clip of the interval)."""
    rng = np.random.default_rng(0)
    for truth in (0.0, 0.2, 5.0, 10.76):
        est = truth + 0.5 * rng.standard_normal(20000)
        _, lo, hi = physical_interval(est, np.full(est.size, 0.5), 10.76)
        assert 0.86 <= np.mean((lo <= truth) & (truth <= hi)) <= 0.96


def _embedded_drives(rng, n_tyres=300, n_traces=60, n_embed=6, noise=0.5, tyre_sd=0.05):
    """Embeddings whose drive mean is linear in the truth: e = t w + g_tyre + noise; the linear
    pooled head can recover t to about tyre_sd / |w| per tyre plus noise / sqrt(n)."""
    w = rng.normal(size=n_embed)
    truth = rng.uniform(4.0, 10.0, n_tyres)
    g = rng.normal(0.0, tyre_sd, (n_tyres, n_embed))
    e = truth[:, None, None] * w + g[:, None, :] + noise * rng.standard_normal((n_tyres, n_traces, n_embed))
    ids = np.repeat(np.arange(n_tyres), n_traces)
    return e.reshape(-1, n_embed).astype(np.float32), np.repeat(truth, n_traces), ids


def test_sub_drive_means_are_means_of_the_drive_traces():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(50, 3))
    ids = np.repeat([3, 8], 25)
    means, who, n = sub_drive_means(e, ids, rng=rng, n_sub=3, min_traces=5)
    full = (n == 25)
    assert set(who[full]) == {3, 8}
    assert np.allclose(means[full & (who == 3)][0], e[:25].mean(0))
    assert n.min() >= 5 and n.max() == 25


def test_mean_pool_recovers_a_linear_truth_and_covers_90_percent():
    e, t, ids = _embedded_drives(np.random.default_rng(1))
    val = ids >= 240  # the last 60 tyres calibrate the interval
    pool = fit_mean_pool(e, t, ids, ids, val, seed=0)
    e2, t2, ids2 = _embedded_drives(np.random.default_rng(1))  # same w: same embedding
    with torch.no_grad():
        m, sd = pool(torch.from_numpy(e2).reshape(300, 60, -1))
    err = m.numpy() - t2[::60]
    assert np.sqrt(np.mean(err**2)) < 0.1
    assert 0.85 <= np.mean(np.abs(err) <= Z90 * sd.numpy()) <= 0.97
    # longer drives: a narrower interval, never below the tyre term
    with torch.no_grad():
        _, sd_short = pool(torch.from_numpy(e2).reshape(300, 60, -1)[:, :10])
    assert (sd_short > sd).all() and (sd >= torch.sqrt(pool.tyre_var_mm2)).all()


def test_mean_pool_is_permutation_invariant_and_masks_padding():
    e, t, ids = _embedded_drives(np.random.default_rng(2), n_tyres=40)
    pool = fit_mean_pool(e, t, ids, ids, ids >= 30, seed=0)
    x = torch.from_numpy(e[:60]).unsqueeze(0)
    a = pool(x)
    b = pool(x[:, torch.randperm(60)])
    assert torch.allclose(a[0], b[0], atol=1e-4) and torch.allclose(a[1], b[1])
    padded = torch.cat([x, 100 * torch.randn(1, 10, x.shape[-1])], dim=1)
    mask = torch.zeros(1, 70, dtype=torch.bool)
    mask[:, :60] = True
    c = pool(padded, mask)
    assert torch.allclose(a[0], c[0], atol=1e-4) and torch.allclose(a[1], c[1])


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
        assert np.allclose(got[1], ref[1].numpy(), atol=1e-4) and got[2][0] == ref[2][0] == 1.0


def test_learned_drive_graph_exports_to_onnx(tmp_path):
    net = tiny_gaussian_cnn()
    e, t, ids = _embedded_drives(np.random.default_rng(0), n_tyres=40, n_embed=16)
    graph = DriveGraph(net, fit_mean_pool(e, t, ids, ids, ids >= 30, seed=0), DriveFusion()).eval()
    assert_onnx_matches_eager(graph, tmp_path / "drive.onnx", sizes=(1, 50))


def test_drives_outside_the_training_range_get_wider_intervals():
    """A drive whose embedding is shifted off the fitting distribution (a gauge or tyre the
    training never saw) is flagged (range ratio > 1) and its interval widened by that ratio;
    in-distribution drives stay inside the range about 99 % of the time."""
    rng = np.random.default_rng(6)
    e, t, ids = _embedded_drives(rng)
    pool = fit_mean_pool(e, t, ids, ids, ids >= 240, seed=0)
    inside, _, _ = _embedded_drives(np.random.default_rng(6))
    x = torch.from_numpy(inside).reshape(300, 60, -1)
    with torch.no_grad():
        ratio = pool.range_ratio(x.mean(1))
        m, sd = pool(x)
        shifted = x + torch.from_numpy(rng.normal(0, 0.5, x.shape[-1]).astype(np.float32))
        ratio_out = pool.range_ratio(shifted.mean(1))
        _, sd_out = pool(shifted)
    assert (ratio <= 1).float().mean() >= 0.95
    assert (ratio_out > 1).all()
    base = torch.sqrt(pool.tyre_var_mm2 + pool.trace_var_mm2 / 60)
    assert torch.allclose(sd_out, base * ratio_out, rtol=1e-5)
    assert torch.allclose(sd[ratio <= 1], base.expand(int((ratio <= 1).sum())), rtol=1e-5)


def test_mean_pool_predict_over_many_drives_equals_its_forward_per_drive():
    e, t, ids = _embedded_drives(np.random.default_rng(7), n_tyres=40)
    pool = fit_mean_pool(e, t, ids, ids, ids >= 30, seed=0)
    keep = np.random.default_rng(8).random(len(ids)) < 0.7  # drives of different lengths
    frame = pool.predict(e[keep], ids[keep])
    for d in (0, 17, 39):
        with torch.no_grad():
            m, sd = pool(torch.from_numpy(e[keep & (ids == d)]).unsqueeze(0))
        row = frame.set_index("drive_id").loc[d]
        assert row["tread_depth_mm"] == pytest.approx(float(m[0]), abs=1e-5)
        assert row["tread_depth_std_mm"] == pytest.approx(float(sd[0]), rel=1e-5)
        assert row["n_traces"] == int((keep & (ids == d)).sum())
