"""The paper-exact variant reproduces the model of commit b048281 (before issue 9) to 1e-9.

``test_physics_v1_reference.npz`` holds traces and diagnostics computed by that commit's
``simulate_batch`` for the inputs built by :func:`reference_inputs` (12 operating points from
free rolling to full sliding, with every per-trace parameter varied, once with the contact
length solved and once prescribed on other grids).
"""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from physics import PAPER_EXACT, TireParameters, simulate_batch

REFERENCE = Path(__file__).with_name("test_physics_v1_reference.npz")
FIELDS = ("strain", "contact_half_length_m", "deflection_m", "Fx_N", "sliding_fraction", "omega_rad_s")


def reference_inputs():
    """The inputs of the stored reference (same seed and draw order as when it was made)."""
    rng = np.random.default_rng(20250825)
    n = 12
    cond = dict(load_N=rng.uniform(2500, 6500, n), pressure_Pa=rng.uniform(1.8e5, 2.8e5, n),
                speed_mps=rng.uniform(3, 35, n),
                slip_ratio=np.array([0.0, 0.0005, -0.002, 0.003, 0.01, -0.01, 0.02, -0.03, 0.05, -0.08, 0.3, -0.6]),
                wear_m=rng.choice(np.arange(0, 6.5, 0.5), n) * 1e-3)
    per = dict(mu_s=rng.uniform(0.7, 1.1, n), unitire_n=rng.uniform(1.5, 3.0, n),
               unitire_lambda=rng.uniform(0, 0.3, n), unitire_skew=rng.uniform(0, 0.1, n),
               zeta=rng.uniform(0.03, 0.06, n), k_w=9.5e5 * rng.uniform(0.95, 1.05, n),
               k_v=2.1e5 * rng.uniform(0.95, 1.05, n), E=6e8 * rng.uniform(0.95, 1.05, n),
               k_x=9e6 * rng.uniform(0.9, 1.1, n))
    per["mu_d"] = per["mu_s"] * rng.uniform(0.7, 0.9, n)
    a2 = rng.uniform(0.045, 0.075, n)
    return cond, per, a2


def paper_exact():
    """The paper's model: every switch that issues 9 and 17 added set to the paper's choice."""
    return TireParameters(contact="prescribed", footprint="constant", tread_shear="slip_only",
                          tread_stiffness="constant")


@pytest.fixture(scope="module")
def stored():
    return dict(np.load(REFERENCE))


def test_reference_inputs_are_the_stored_ones(stored):
    cond, per, a2 = reference_inputs()
    for k, v in cond.items():
        assert_allclose(stored["cond_" + k], v, rtol=0, atol=0)
    for k, v in per.items():
        assert_allclose(stored["per_" + k], v, rtol=0, atol=0)
    assert_allclose(stored["a2"], a2, rtol=0, atol=0)


def test_paper_exact_variant_equals_the_previous_model(stored):
    cond, per, a2 = reference_inputs()
    p = paper_exact()
    r1 = simulate_batch(p, **cond, **per)
    r2 = simulate_batch(p, **cond, contact_half_length_m=a2, n_angles=256, load_grid=4096)
    assert p == PAPER_EXACT
    # r1 solves its contact length: the stored solve's fixed point stopped within 1e-8 m of it
    # (measured 4e-10 m: 5e-9 of a), today's converges each trace to 1e-12 m
    for tag, r, rtol in (("r1", r1, 2e-8), ("r2", r2, 1e-9)):
        assert_allclose(r.strain, stored[f"{tag}_strain"], rtol=0, atol=1e-9)
        for f in FIELDS[1:]:
            assert_allclose(getattr(r, f), stored[f"{tag}_{f}"], rtol=rtol, atol=1e-12)
