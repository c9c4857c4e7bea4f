"""``python scripts/compile_kernels.py``: compile and cache the numba kernels once (``make setup`` runs it).

The physics and sensor kernels are compiled on their first call and cached next to their sources
(``__pycache__``, numba's ``cache=True``). Without this step every process that starts before the
cache exists compiles them again: about 15 s of CPU each on a 2-core machine, paid by both test
workers and each generation worker of a fresh checkout. It runs every model variant once (the
default, the paper's brush, the prescribed contact, a demanded F_x) and a tiny generation of each
dataset layout (traces, drives, lives) and the passage trigger in both precisions.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def main() -> int:
    from learn.data import make_tiny_dataset, make_tiny_drive_dataset, make_tiny_life_dataset
    from learn.dataset.passage import passage_crossings
    from physics import PAPER_EXACT, TireParameters, simulate_batch, simulate_batch_at_force

    t0 = time.perf_counter()
    load, pressure, speed, wear = np.array([4000.0, 5000.0]), 2.2e5, 16.0, 0.002
    tyre = TireParameters()
    for params in (tyre, replace(tyre, tread_shear="slip_only"), replace(tyre, contact="prescribed"), PAPER_EXACT):
        simulate_batch(params, load, pressure, speed, np.array([0.0, 0.03]), wear)
    simulate_batch_at_force(tyre, load, pressure, speed, np.array([100.0, -300.0]), wear)
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):  # their reports
        make_tiny_dataset(Path(tmp) / "traces", n_traces=8, shard_size=8)
        make_tiny_drive_dataset(Path(tmp) / "drives", n_drives=1, duration_s=10.0, drives_per_shard=1)
        make_tiny_life_dataset(Path(tmp) / "life", n_tyres=1, duration_s=10.0)
    phi = np.linspace(-np.pi, np.pi, 256, endpoint=False)
    for dtype in (np.float32, np.float64):  # the trigger on stored traces and on recordings
        passage_crossings(np.exp(-(phi / 0.2) ** 2)[None, :].astype(dtype))
    print(f"numba kernels compiled and cached in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
