"""The exported drive graph answers like the eager one (shared by the drive-model tests)."""

from __future__ import annotations

import numpy as np
import torch


def tiny_gaussian_cnn():
    """A small StrainCNN with the Gaussian-NLL head on 256 angles (seeded)."""
    from learn.models.cnn import StrainCNN

    torch.manual_seed(0)
    return StrainCNN(n_angles=256, channels=(4, 8), hidden=16, gaussian_nll=True).eval()


def assert_onnx_matches_eager(graph, path, sizes=(1, 40)) -> None:
    """Export ``graph`` to ``path``; its outputs equal the eager graph's on drives of ``sizes`` traces."""
    import onnxruntime as ort

    from learn.deploy.export import export_drive_onnx

    sess = ort.InferenceSession(str(export_drive_onnx(graph, path)), providers=["CPUExecutionProvider"])
    assert [o.name for o in sess.get_outputs()] == ["tread_depth_mm", "tread_depth_std_mm", "in_range"]
    for n in sizes:
        x = (1e-3 * torch.randn(n, 256), torch.full((n,), 230.0), torch.full((n,), 60.0))
        got = sess.run(None, {"strain": x[0].numpy(), "pressure_kPa": x[1].numpy(), "speed_kmh": x[2].numpy()})
        with torch.no_grad():
            ref = graph(*x)
        assert np.allclose(got[0], ref[0].numpy(), atol=1e-3) and np.allclose(got[1], ref[1].numpy(), atol=1e-4)
        assert got[2][0] == ref[2][0]
