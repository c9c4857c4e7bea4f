"""simulate_batch_at_force: the slip ratio solved for a demanded F_x inside the ring-brush fixed point."""

import numpy as np
import pytest

from physics import PAPER_EXACT, TireParameters, simulate_batch, simulate_batch_at_force

N = 48


def _conditions(seed):
    rng = np.random.default_rng(seed)
    return dict(load_N=rng.uniform(2500, 6500, N), pressure_Pa=rng.uniform(1.8e5, 2.6e5, N),
                speed_mps=rng.uniform(3, 40, N), wear_m=rng.uniform(0, 6e-3, N))


@pytest.mark.parametrize("contact", ["conforming", "prescribed"])
def test_force_solve_is_the_slip_solve_at_the_slip_it_finds(contact):
    """The trace at a demanded F_x is the trace of simulate_batch, solved on its own from free rolling,
    at the slip ratio found; and it delivers the demand."""
    p = TireParameters(contact=contact)
    c = _conditions(1)
    demand = np.random.default_rng(2).uniform(-0.7, 0.7, N) * p.mu_d * c["load_N"]
    r = simulate_batch_at_force(p, Fx_N=demand, n_angles=256, **c)
    np.testing.assert_allclose(r.Fx_N, demand, rtol=0, atol=0.1)
    direct = simulate_batch(p, slip_ratio=r.slip_ratio, n_angles=256, **c)
    np.testing.assert_allclose(direct.strain, r.strain, rtol=0, atol=1e-8)
    np.testing.assert_allclose(direct.Fx_N, demand, rtol=0, atol=0.1)
    np.testing.assert_allclose(direct.rolling_radius_m, r.rolling_radius_m, rtol=0, atol=1e-9)
    big = np.abs(demand) > 100.0
    assert np.all(np.sign(r.slip_ratio[big]) == np.sign(demand[big]))  # driving forward needs kappa > 0
    assert np.abs(r.slip_ratio).max() < 0.2


def test_zero_force_needs_a_little_driving_slip():
    """Free rolling (kappa = 0) carries the rolling resistance, F_x < 0; F_x = 0 needs a small kappa > 0."""
    p = TireParameters()
    c = _conditions(3)
    free = simulate_batch(p, slip_ratio=0.0, n_angles=256, **c)
    assert np.all(free.Fx_N < 0)
    r = simulate_batch_at_force(p, Fx_N=0.0, n_angles=256, **c)
    assert np.all(r.slip_ratio > 0) and np.all(r.slip_ratio < 1e-3)
    np.testing.assert_allclose(r.Fx_N, 0.0, atol=0.1)
    slope = -free.Fx_N / r.slip_ratio  # longitudinal slip stiffness [N]: of the order of 20 F_z
    assert np.all((slope > 5 * c["load_N"]) & (slope < 60 * c["load_N"]))


def test_force_solve_refuses_bad_demands_before_any_work():
    p = TireParameters()
    with pytest.raises(ValueError, match=r"^Fx_N must lie in \(-mu_d load_N, mu_d load_N\)"):
        simulate_batch_at_force(p, 4000.0, 2.2e5, 10.0, 0.95 * p.mu_d * 4000.0 / 0.9, 0.0)
    with pytest.raises(ValueError, match="^Fx_N must be finite"):
        simulate_batch_at_force(p, 4000.0, 2.2e5, 10.0, np.nan, 0.0)
    with pytest.raises(ValueError, match="tread_shear='kinematic'"):
        simulate_batch_at_force(PAPER_EXACT, 4000.0, 2.2e5, 10.0, 100.0, 0.0)
    with pytest.raises(ValueError, match="unknown per-trace keyword"):
        simulate_batch(p, 4000.0, 2.2e5, 10.0, 0.0, 0.0, Fx_N=100.0)


@pytest.mark.parametrize("contact", ["conforming", "prescribed"])
def test_force_solve_converges_on_hard_inputs(contact):
    """Standing and slow wheels, a tread worn to its last half millimetre, mu_d = mu_s, soft and stiff
    treads and demands up to 0.99 of full sliding: every trace meets its demand with a slip ratio
    inside (-1, 1) (a Newton step from a half-converged shear field once threw kappa to -361 and
    stopped at full sliding with the demand missed by 6 kN)."""
    p = TireParameters(contact=contact)
    rng = np.random.default_rng(42)
    n = 160
    c = dict(load_N=rng.uniform(1500, 8000, n), pressure_Pa=rng.uniform(1.6e5, 3.0e5, n),
             speed_mps=np.r_[np.zeros(8), rng.uniform(0.5, 45, n - 8)], wear_m=rng.uniform(0, 7.5e-3, n),
             mu_s=rng.uniform(0.4, 1.2, n), zeta=rng.uniform(0, 0.1, n), k_x=p.k_x * rng.uniform(0.7, 1.3, n))
    c["mu_d"] = c["mu_s"] * np.r_[np.ones(n // 4), rng.uniform(0.6, 1.0, n - n // 4)]
    demand = rng.uniform(-0.99, 0.99, n) * c["mu_d"] * c["load_N"]
    r = simulate_batch_at_force(p, Fx_N=demand, n_angles=128, **c)
    np.testing.assert_allclose(r.Fx_N, demand, rtol=0, atol=0.1)
    assert np.all(np.abs(r.slip_ratio) < 0.6) and np.all(r.sliding_fraction < 1.0)
    assert np.all(r.static_friction_used <= c["mu_s"] + 1e-12) and np.all(r.static_friction_used >= c["mu_d"] - 1e-12)
