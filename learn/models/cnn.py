"""1D-CNN that regresses tread depth [mm] and wheel load [N] from one strain trace.

:class:`StrainCNN` is a plain ``nn.Module`` whose ``forward(strain, pressure_kPa, speed_kmh)``
takes physical units (strain [-], pressure [kPa], speed [km/h]) and returns
``(tread_depth_mm, load_N)``. Every constant (the DFT basis, feature and target means / stds)
is a registered buffer, so the graph exported by ``torch.export`` / ONNX contains all of its
input and output scaling.

It is a plain ``nn.Module`` (no Lightning): training lives in
:class:`learn.models.lightning_module.WearCNN`, export in :mod:`learn.deploy.export`.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from ..config import ConfigError
from ..targets import TARGETS

__all__ = ["StrainCNN", "PackedInputs", "TARGETS"]

_MICRO = 1e6


class StrainCNN(nn.Module):
    """Two views of one trace, fused with the known scalars by an MLP.

    * a **spectral branch**: a fixed real DFT (a buffer, so it exports as one matrix product)
      gives the ring harmonics n = 2..``n_harmonics`` of the trace. In the ring model the wear
      enters the longitudinal-stress forcing of mode n through the factor 1 + (1 - n^2) l / R
      (Eq. 50 with q_beta = l q_v, Eq. 57), so the bristle length shows as a shape of the
      spectrum; harmonics 0 and 1 carry the gauge offset and drift and no bending strain;
    * a **convolutional branch**: strided 1-D convolutions over the contact region (the central
      ``window`` fraction of the revolution, decimated by ``decimate``), global average and max
      pooled, for the local shape of the peaks.

    Both views are divided by the trace's spectral norm, so that a gauge-gain error cannot pass
    for wear; the log of that norm joins pressure and speed as a scalar input.

    Parameters
    ----------
    n_angles : int
        Samples per revolution.
    channels : sequence of int
        Output channels of the conv blocks; each block halves the length.
    kernel_size : int
        Odd convolution kernel size [samples].
    hidden : int
        Width of the fusion MLP.
    dropout : float
        Dropout before the output layer, in [0, 1).
    gaussian_nll : bool
        Add a log-variance head (uncertainty per prediction).
    remove_offset : bool
        Subtract each trace's mean first (the gauge's zero offset) in the conv branch.
    n_harmonics : int
        Highest ring harmonic of the spectral branch (2 <= n_harmonics < n_angles / 2).
    window : float
        Fraction of the revolution, centred on the contact, seen by the conv branch (0, 1].
    decimate : int
        Keep every ``decimate``-th sample of the window in the conv branch.
    """

    def __init__(self, n_angles: int = 1024, channels=(8, 16, 32, 32), kernel_size: int = 7,
                 hidden: int = 256, dropout: float = 0.0, gaussian_nll: bool = False,
                 remove_offset: bool = True, n_harmonics: int = 48, window: float = 0.5,
                 decimate: int = 2):
        super().__init__()
        channels = tuple(int(c) for c in channels)
        if not channels or min(channels) < 1:
            raise ConfigError(f"model.channels must be a non-empty list of positive ints, got {channels}")
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ConfigError(f"model.kernel_size must be a positive odd integer, got {kernel_size}")
        if not 0 <= dropout < 1:
            raise ConfigError(f"model.dropout must lie in [0, 1), got {dropout}")
        if not 2 <= n_harmonics < n_angles // 2:
            raise ConfigError(f"model.n_harmonics must lie in [2, n_angles/2), got {n_harmonics}")
        if not 0 < window <= 1:
            raise ConfigError(f"model.window must lie in (0, 1], got {window}")
        if decimate < 1:
            raise ConfigError(f"model.decimate must be a positive integer, got {decimate}")
        half = int(round(window * n_angles / 2))
        self.n_angles = int(n_angles)
        self.start, self.stop = n_angles // 2 - half, n_angles // 2 + half  # phi = 0 at n_angles/2
        self.decimate = int(decimate)
        n_window = len(range(self.start, self.stop, self.decimate))
        if n_window < 2 ** len(channels):
            raise ConfigError(f"model.window keeps {n_window} samples, fewer than the "
                             f"2**len(model.channels) = {2 ** len(channels)} the conv blocks need")
        self.gaussian_nll = bool(gaussian_nll)
        self.remove_offset = bool(remove_offset)
        blocks, c_in = [], 1
        for c in channels:
            blocks += [nn.Conv1d(c_in, c, kernel_size, stride=2, padding=kernel_size // 2, bias=False),
                       nn.BatchNorm1d(c), nn.GELU()]
            c_in = c
        self.features = nn.Sequential(*blocks)
        # Real DFT over phi_k = -pi + 2 pi k / K: columns cos(n phi), -sin(n phi), n = 2..N.
        phi = -math.pi + 2 * math.pi * torch.arange(n_angles, dtype=torch.float64) / n_angles
        n = torch.arange(2, n_harmonics + 1, dtype=torch.float64)
        arg = phi[:, None] * n[None, :]
        dft = torch.cat([torch.cos(arg), -torch.sin(arg)], dim=1)
        # Stored in float16 (half the exported file); the product runs in float32. The rounding
        # is a fixed linear map learned through like any other, and loses no information.
        self.register_buffer("dft", dft.half())
        self.dft_scale = 2.0 / n_angles
        n_side = dft.shape[1] + 3  # spectrum + pressure, speed, log spectral norm
        n_out = len(TARGETS) * (2 if gaussian_nll else 1)
        self.fuse1 = nn.Linear(2 * c_in + n_side, hidden)
        self.fuse2 = nn.Linear(hidden, hidden)
        self.act = nn.GELU()
        self.drop = nn.Dropout(dropout)
        self.out = nn.Linear(hidden, n_out)
        # Normalisation constants, fitted on training traces by fit_normalisation.
        self.register_buffer("window_mean", torch.zeros(n_window))
        self.register_buffer("window_std", torch.ones(n_window))
        self.register_buffer("side_mean", torch.zeros(n_side))
        self.register_buffer("side_std", torch.ones(n_side))
        self.register_buffer("target_mean", torch.zeros(len(TARGETS)))
        self.register_buffer("target_std", torch.ones(len(TARGETS)))

    def _views(self, strain, pressure_kPa, speed_kmh):
        """Unstandardised (window (B, W), side features (B, 2M + 3)) from physical inputs."""
        ue = strain * _MICRO
        if self.remove_offset:
            ue = ue - ue.mean(dim=-1, keepdim=True)
        spec = (ue @ self.dft.float()) * self.dft_scale
        norm = torch.sqrt((spec * spec).sum(dim=-1, keepdim=True)) + 1e-6
        window = ue[:, self.start:self.stop:self.decimate] / norm
        side = torch.cat([spec / norm, pressure_kPa[:, None], speed_kmh[:, None], torch.log(norm)], dim=1)
        return window, side

    @torch.no_grad()
    def fit_normalisation(self, strain, pressure_kPa, speed_kmh, targets):
        """Set every scaling buffer from training traces (arrays or tensors).

        strain [-] (B, n_angles), pressure [kPa] (B,), speed [km/h] (B,), targets (B, 2) as
        (tread_depth_mm, load_N).
        """
        t = [torch.tensor(np.asarray(v, dtype=np.float32)) for v in (strain, pressure_kPa, speed_kmh, targets)]
        if t[0].ndim != 2 or t[0].shape[1] != self.n_angles or t[0].shape[0] < 2:
            raise ValueError(f"strain must have shape (B >= 2, {self.n_angles}), got {tuple(t[0].shape)}")
        if t[3].shape != (t[0].shape[0], len(TARGETS)):
            raise ValueError(f"targets must have shape (B, {len(TARGETS)}), got {tuple(t[3].shape)}")
        if not all(torch.isfinite(v).all() for v in t):
            raise ValueError("normalisation inputs must be finite")
        window, side = self._views(*t[:3])
        for name, value in (("window", window), ("side", side), ("target", t[3])):
            std = value.std(0)
            getattr(self, f"{name}_mean").copy_(value.mean(0))
            # floor: features that barely vary must not blow noise up to unit variance
            getattr(self, f"{name}_std").copy_(torch.clamp(std, min=1e-3 * float(std.max()) + 1e-9))

    def scale_inputs(self, strain, pressure_kPa, speed_kmh):
        """Physical inputs -> (standardised window (B, 1, W), standardised side features)."""
        window, side = self._views(strain, pressure_kPa, speed_kmh)
        x = (window - self.window_mean) / self.window_std
        return x.unsqueeze(1), (side - self.side_mean) / self.side_std

    def hidden(self, x, s):
        """Standardised inputs -> the trunk's per-trace embedding (B, hidden) before the head."""
        g = self.features(x)
        h = torch.cat([g.mean(dim=-1), g.amax(dim=-1), s], dim=1)
        h = self.act(self.fuse1(h))
        return self.act(self.fuse2(h))

    def embed(self, strain, pressure_kPa, speed_kmh):
        """Physical inputs -> per-trace embedding (B, hidden) (the drive model's input)."""
        return self.hidden(*self.scale_inputs(strain, pressure_kPa, speed_kmh))

    def forward_scaled(self, x, s):
        """Standardised inputs -> (standardised means (B, 2), log-variances (B, 2) or None)."""
        return self._head(self.hidden(x, s))

    def _head(self, h):
        out = self.out(self.drop(h))
        if self.gaussian_nll:
            return out[:, :len(TARGETS)], out[:, len(TARGETS):].clamp(-12.0, 6.0)
        return out, None

    def _physical(self, mu, log_var):
        mean = mu * self.target_std + self.target_mean
        return mean, None if log_var is None else torch.exp(0.5 * log_var) * self.target_std

    def predict_physical(self, strain, pressure_kPa, speed_kmh):
        """Means and standard deviations (None without the NLL head) in target units."""
        return self._physical(*self.forward_scaled(*self.scale_inputs(strain, pressure_kPa, speed_kmh)))

    def embed_and_predict(self, strain, pressure_kPa, speed_kmh):
        """Physical inputs -> (embedding (B, hidden), means (B, 2), stds (B, 2) or None) in one pass."""
        h = self.embed(strain, pressure_kPa, speed_kmh)
        return (h, *self._physical(*self._head(h)))

    def forward(self, strain, pressure_kPa, speed_kmh):
        """Strain [-] (B, n_angles), pressure [kPa] (B,), speed [km/h] (B,) ->
        (tread_depth_mm (B,), load_N (B,))."""
        mean, _ = self.predict_physical(strain, pressure_kPa, speed_kmh)
        return mean[:, 0], mean[:, 1]


class PackedInputs(nn.Module):
    """One-tensor view of :class:`StrainCNN` for MLflow's pytorch flavour.

    Input (B, n_angles + 2): the strain trace [-], then pressure [kPa] and speed [km/h];
    output (B, 2): tread depth [mm], load [N]. All scaling stays in the wrapped net's buffers.
    """

    def __init__(self, net: StrainCNN):
        super().__init__()
        self.net = net

    @staticmethod
    def pack(strain, pressure_kPa, speed_kmh):
        """NumPy arrays (B, K), (B,), (B,) -> (B, K + 2) float32."""
        import numpy as np

        return np.concatenate([np.asarray(strain, np.float32),
                               np.asarray(pressure_kPa, np.float32)[:, None],
                               np.asarray(speed_kmh, np.float32)[:, None]], axis=1)

    def forward(self, packed):
        td, load = self.net(packed[:, :-2], packed[:, -2], packed[:, -1])
        return torch.stack([td, load], dim=1)
