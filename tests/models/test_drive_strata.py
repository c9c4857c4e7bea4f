"""The strata pooling (learn/models/drive_strata.py): invariance to the operating mix, its fit and
interval, the envelope and the fusion fallback of the exported graph."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learn.models.drive import Z90, DriveFusion
from learn.models.drive_graph import DriveGraph
from learn.models.drive_strata import TRACTION_EDGES, fit_strata_pool, strata_features
from tests.helpers.drive_onnx import assert_onnx_matches_eager, tiny_gaussian_cnn

N_S = len(TRACTION_EDGES) + 1


def _strata_drives(rng, n_tyres=400, n_traces=80, n_embed=5, tyre_sd=0.6, noise=0.3):
    """Per-trace depth estimates whose tyre error depends on the condition, as a gauge or stiffness
    error does: m = t + c_s u + noise, c_s from 0 (hard braking) to 2 (hard traction), u ~ N(0,
    tyre_sd) per tyre. The traction ratio is the first embedding column; every trace has its label."""
    truth = rng.uniform(4.0, 10.0, n_tyres)
    u = rng.normal(0.0, tyre_sd, n_tyres)
    traction = rng.uniform(-0.15, 0.12, (n_tyres, n_traces))
    c = np.linspace(0.0, 2.0, N_S)[np.searchsorted(TRACTION_EDGES, traction, side="right")]
    depth = truth[:, None] + c * u[:, None] + noise * rng.standard_normal(traction.shape)
    load = 4000.0 + 300.0 * rng.standard_normal(traction.shape)
    embed = np.concatenate([traction[..., None], rng.standard_normal((*traction.shape, n_embed - 1))], axis=-1)
    ids = np.repeat(np.arange(n_tyres), n_traces)
    flat = lambda x: x.reshape(n_tyres * n_traces, *x.shape[2:])
    return flat(depth), flat(load), flat(embed).astype(np.float32), flat(traction), np.repeat(truth, n_traces), ids


def _fit(rng, **kw):
    depth, load, embed, traction, truth, ids = _strata_drives(rng, **kw)
    n = ids.max() + 1
    pool = fit_strata_pool(depth, load, embed, traction, truth, ids, ids, ids % 4, ids >= int(0.8 * n), seed=0)
    return pool, (depth, load, embed, traction, truth, ids)


@pytest.fixture(scope="module")
def fitted():
    return _fit(np.random.default_rng(0))


def test_numpy_features_equal_the_graph_features_with_padding(fitted):
    pool, (depth, load, embed, traction, _, ids) = fitted
    rows = np.flatnonzero(ids < 3)
    with torch.no_grad():
        t = pool.traction(torch.from_numpy(embed[rows])).numpy()
    np.testing.assert_allclose(t, traction[rows], atol=0.02)  # the readout reads the traction ratio
    _, X, n = strata_features(depth[rows], load[rows], t, ids[rows], pool.edges.numpy())
    D = lambda x: torch.from_numpy(np.asarray(x, np.float32)).reshape(3, 80, *x.shape[1:])
    pad = lambda x: torch.cat([x, 50 * torch.ones(3, 7, *x.shape[2:])], dim=1)
    mask = torch.zeros(3, 87, dtype=torch.bool)
    mask[:, :80] = True
    with torch.no_grad():
        F, nn = pool.features(pad(D(depth[rows])), pad(D(load[rows])), pad(D(embed[rows])), mask)
    np.testing.assert_allclose(F.numpy(), X, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(nn.numpy(), n)


def test_the_estimate_does_not_move_with_the_mix_of_conditions(fitted):
    """The same tyre's drive with its braking revolutions repeated 5 times (a car that brakes more):
    the strata estimate stays, to float precision; the fusion's (a mean over the drive) moves."""
    pool, _ = fitted
    d, l, e, t, _, i = _strata_drives(np.random.default_rng(1), n_tyres=40)
    fusion = DriveFusion()
    moved = {"strata": [], "fusion": []}
    for tyre in range(40):
        rows = np.flatnonzero(i == tyre)
        if len(np.unique(np.searchsorted(TRACTION_EDGES, t[rows], side="right"))) < N_S:
            continue  # invariance holds where the drive covers every stratum
        braking = rows[t[rows] < -0.02]
        more = np.concatenate([rows, *([braking] * 4)])
        a = pool.predict(d[rows], l[rows], e[rows], np.zeros(len(rows)))
        b = pool.predict(d[more], l[more], e[more], np.zeros(len(more)))
        assert b["tread_depth_mm"][0] == pytest.approx(a["tread_depth_mm"][0], abs=1e-4)
        moved["strata"].append(abs(b["tread_depth_mm"][0] - a["tread_depth_mm"][0]))
        fa, fb = (fusion.predict(d[r], np.full(len(r), 0.5), np.zeros(len(r)))["tread_depth_mm"][0]
                  for r in (rows, more))
        moved["fusion"].append(abs(fb - fa))
    assert len(moved["strata"]) >= 10
    assert np.mean(moved["fusion"]) > 0.1 > 100 * np.mean(moved["strata"])  # the plain mean follows the mix


def test_the_fit_separates_the_tyre_error_from_wear_and_covers_90_percent(fitted):
    pool, _ = fitted
    d, l, e, t, truth, ids = _strata_drives(np.random.default_rng(2))
    per = pool.predict(d, l, e, ids)
    err = per["tread_depth_mm"].to_numpy() - truth[::80]
    plain = np.array([d[ids == k].mean() for k in range(ids.max() + 1)]) - truth[::80]
    assert np.sqrt(np.mean(err**2)) < 0.5 * np.sqrt(np.mean(plain**2))  # the strata tell u from t
    inside = np.abs(err) <= Z90 * per["tread_depth_std_mm"].to_numpy()
    assert 0.84 <= inside.mean() <= 0.98
    assert pool.as_dict()["tyre_std_mm"] >= 0 and np.isfinite(pool.as_dict()["ridge_alpha"])


class _Embedder(torch.nn.Module):
    """A CNN stand-in: column 0 of the 'strain' is the traction ratio, 1 the depth estimate, 2 its std."""

    gaussian_nll = True

    def embed_and_predict(self, strain, pressure_kPa, speed_kmh):
        mean = torch.stack([strain[:, 1], torch.full_like(strain[:, 1], 4000.0)], dim=1)
        std = torch.stack([strain[:, 2], strain[:, 2]], dim=1)
        return torch.cat([strain[:, :1], strain[:, 3:7]], dim=1), mean, std


def test_outside_the_envelope_the_graph_answers_with_the_fusion(fitted):
    pool, _ = fitted
    d, _, e, _, _, ids = _strata_drives(np.random.default_rng(3), n_tyres=6)
    fusion = DriveFusion(variance_scale=1.2, tyre_std_mm=0.3)
    graph = DriveGraph(_Embedder(), pool, fusion)
    rows = ids == 0
    x = np.c_[e[rows, :1], d[rows], np.full(rows.sum(), 0.5), e[rows, 1:]].astype(np.float32)
    zeros = torch.zeros(int(rows.sum()))
    m, sd, inside = graph(torch.from_numpy(x), zeros, zeros)
    ref = pool.predict(d[rows], np.full(rows.sum(), 4000.0), e[rows], np.zeros(rows.sum()))
    assert float(inside[0]) == 1.0 and float(m[0]) == pytest.approx(ref["tread_depth_mm"][0], abs=1e-4)
    x[:, 1] += 40.0  # a drive unlike any fitted one: its strata features far outside the envelope
    m, sd, inside = graph(torch.from_numpy(x), zeros, zeros)
    fused = fusion.predict(x[:, 1], x[:, 2], np.zeros(len(x)))
    assert float(inside[0]) == 0.0
    assert float(m[0]) == pytest.approx(fused["tread_depth_mm"][0], rel=1e-5)
    assert float(sd[0]) == pytest.approx(fused["tread_depth_std_mm"][0], rel=1e-5)


def test_strata_drive_graph_exports_to_onnx(fitted, tmp_path):
    net = tiny_gaussian_cnn()
    depth, load, embed, traction, truth, ids = _strata_drives(np.random.default_rng(4), n_tyres=60, n_embed=16)
    pool = fit_strata_pool(depth, load, embed, traction, truth, ids, ids, ids % 4, ids >= 48, seed=0)
    assert_onnx_matches_eager(DriveGraph(net, pool, DriveFusion()).eval(), tmp_path / "drive.onnx")
