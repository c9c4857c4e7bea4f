"""The load-dependent Unitire footprint of the prescribed contact (membrane law, docs/physics.md Sec. 5.2).

The law's shape is checked with c0 = 1 (the centre line load p0 b); c0 scales A* alone.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

from physics import TireParameters, footprint_shape, simulate_batch
from physics.contact import unitire_shape
from physics.footprint import PARABOLA_CENTRE, membrane_centre_coefficient

P = TireParameters(contact="prescribed", footprint_centre_ratio=1.0)


def law(load, pressure, **kw):
    """(n, lambda, centre value eta(0)) of the default tyre at its own solved contact length."""
    r = simulate_batch(P.replace(**kw) if kw else P, load, pressure, 40 / 3.6, 0.0, 0.0)
    n, lam = footprint_shape(load, pressure, r.contact_half_length_m, P.b, P.unitire_n, P.unitire_lambda)
    return n, lam, unitire_shape(np.zeros(1), n[:, None], lam[:, None], 0.0)[:, 0], r


def test_higher_load_gives_a_flatter_then_concave_footprint():
    loads = np.array([2000.0, 3000.0, 3800.0, 4600.0, 6000.0, 7000.0])
    n, lam, eta0, _ = law(loads, 2.1e5)
    assert np.all(np.diff(eta0) <= 0) and eta0[0] > eta0[-1]  # centre share of the load falls
    assert eta0[0] == pytest.approx(PARABOLA_CENTRE)  # light load: the parabola of Eq. 19
    assert np.all(np.diff(n) >= 0) and np.all(np.diff(lam) >= 0)
    assert n[0] == pytest.approx(1.0) and lam[0] == 0.0
    assert lam[-1] > 1.0  # saddle: the centre is a local minimum of eta (d eta/d u^2n > 0 at 0)
    u = np.linspace(-1, 1, 2001)
    eta = unitire_shape(u, n[-1], lam[-1], 0.0)
    assert eta[1000] < eta.max() - 0.1


def test_lower_pressure_gives_a_flatter_footprint():
    n, lam, eta0, _ = law(3400.0, np.array([2.6e5, 2.3e5, 2.1e5, 1.9e5, 1.7e5]))
    assert np.all(np.diff(eta0) < 0)
    assert np.all(np.diff(n) >= 0) and np.all(np.diff(lam) >= 0)


@pytest.mark.parametrize("load", [2000.0, 3800.0, 5500.0, 7000.0])
@pytest.mark.parametrize("pressure", [1.8e5, 2.4e5, 3.0e5])
@pytest.mark.parametrize("skew", [0.0, 0.05])
def test_unitire_normalisation_holds_along_the_law(load, pressure, skew):
    n, lam, _, r = law(load, pressure)
    f = lambda u: float(unitire_shape(np.array(u), n[0], lam[0], skew))  # noqa: E731
    assert quad(f, -1, 1, limit=200)[0] == pytest.approx(2.0, rel=1e-9)
    assert quad(lambda u: u * f(u), -1, 1, limit=200)[0] == pytest.approx(2 * skew, abs=1e-10)
    assert np.all(unitire_shape(np.linspace(-1, 1, 2001), n[0], lam[0], skew) >= 0)


def test_centre_pressure_is_the_inflation_pressure():
    """NBS Monograph 122, Eq. 5.9: the flattened centre carries the inflation line load p0 b."""
    a = 0.0617
    for load, pressure in ((3800.0, 2.1e5), (4600.0, 2.1e5), (3400.0, 1.9e5)):
        n, lam = footprint_shape(load, pressure, a, P.b, 2.0)
        q0 = load / (2 * a) * unitire_shape(np.zeros(1), n, lam, 0.0)[0]
        assert q0 == pytest.approx(pressure * P.b, rel=1e-12)
    # ... and c0 times it with footprint_centre_ratio = c0
    n, lam = footprint_shape(3800.0, 2.1e5, a, P.b, 2.0, centre_ratio=0.9)
    assert 3800.0 / (2 * a) * unitire_shape(np.zeros(1), n, lam, 0.0)[0] == pytest.approx(0.9 * 2.1e5 * P.b)


def test_law_is_continuous_and_the_offset_adds_to_lambda():
    A_flat = (2 * 2.0 + 1) / (2 * 2.0)
    a = np.array([1 - 1e-9, 1 + 1e-9]) * A_flat * 3800.0 / (2 * 2.1e5 * P.b)
    n, lam = footprint_shape(3800.0, 2.1e5, a, P.b, 2.0)
    assert_allclose(n, 2.0, atol=1e-6) and assert_allclose(lam, 0.0, atol=1e-6)
    a_cap = np.array([1 - 1e-9, 1 + 1e-9]) * PARABOLA_CENTRE * 3800.0 / (2 * 2.1e5 * P.b)
    n, lam = footprint_shape(3800.0, 2.1e5, a_cap, P.b, 2.0)
    assert_allclose(n, 1.0, atol=1e-6)
    n0, lam0 = footprint_shape(4600.0, 2.1e5, 0.0676, P.b, 2.0)
    n1, lam1 = footprint_shape(4600.0, 2.1e5, 0.0676, P.b, 2.0, lambda_offset=0.2)
    assert n1 == n0 and lam1 == pytest.approx(lam0 + 0.2)
    assert membrane_centre_coefficient(3800.0, 2.1e5, 0.0617, P.b) == pytest.approx(2.1e5 * P.b * 0.1234 / 3800.0)


def test_centre_ratio_from_the_contact_width():
    """The default c0 carries the inflation over the contact width b_t, not the ring width b."""
    p = TireParameters()
    assert p.footprint_centre_ratio == pytest.approx(p.b_t / p.b, abs=0.005)
    r = simulate_batch(p.replace(contact="prescribed"), 3800.0, 2.1e5, 40 / 3.6, 0.0, 0.0)
    a = r.contact_half_length_m[0]
    n, lam = footprint_shape(3800.0, 2.1e5, a, p.b, p.unitire_n, p.unitire_lambda, p.footprint_centre_ratio)
    q0 = 3800.0 / (2 * a) * unitire_shape(np.zeros(1), n, lam, 0.0)[0]
    assert q0 == pytest.approx(2.1e5 * p.b_t, rel=0.01)


def test_constant_footprint_keeps_the_papers_factors_and_validation_follows_the_variant():
    r_law = simulate_batch(P, 4600.0, 2.1e5, 40 / 3.6, 0.0, 0.0)
    r_fix = simulate_batch(P.replace(footprint="constant"), 4600.0, 2.1e5, 40 / 3.6, 0.0, 0.0)
    assert np.abs(r_law.strain - r_fix.strain).max() > 1e-4  # the shape matters
    TireParameters(footprint="constant", unitire_n=0.7)  # fine for fixed factors
    with pytest.raises(ValueError, match="unitire_n"):
        TireParameters(unitire_n=0.7)  # the law needs a flattest uniformity >= 1
    with pytest.raises(ValueError, match="unitire_skew"):
        TireParameters(unitire_skew=0.21)  # |B| > 1 at n = 1, which the law reaches
    TireParameters(footprint="constant", unitire_skew=0.21)


def test_a_soft_tyres_contact_length_converges_where_the_plain_fixed_point_oscillates():
    """At a very low pressure the load-dependent shape makes the contact-length map oscillate (slope
    near -1; 8 kN at 3 kPa never settled in 2,000 plain steps): the half steps that follow find its
    fixed point, which is the same contact a full step from it keeps."""
    from physics.footprint import _FIXED_POINT_TOL_M

    pressures = np.array([3e3, 1e4, 3e4, 1e5])
    r = simulate_batch(P, 8000.0, pressures, 10.0, 0.0, 0.003)
    a = r.contact_half_length_m
    assert np.all(np.isfinite(r.strain)) and np.all((0.05 < a) & (a < 0.1))
    again = simulate_batch(P, 8000.0, pressures, 10.0, 0.0, 0.003, contact_half_length_m=a)
    assert_allclose(again.deflection_m, r.deflection_m, rtol=0, atol=1e-12)
    assert _FIXED_POINT_TOL_M <= 1e-12


def test_a_contact_too_short_for_the_load_grid_is_refused_by_load():
    """Below 8 load-grid steps the prescribed load no longer integrates to F_z (10 N: 3.7 mm against
    7.4 mm at 2048 points): refused, naming the load; a finer grid resolves it."""
    with pytest.raises(ValueError, match=r"load_N too low for the prescribed contact: at load_N=10,"):
        simulate_batch(P, [10.0, 3800.0], 2.1e5, 10.0, 0.0, 0.003)
    with pytest.raises(ValueError, match=r"load_N too low .* load_N=10,"):
        simulate_batch(TireParameters(footprint="constant", contact="prescribed"), 10.0, 2.1e5, 10.0, 0.0, 0.003)
    fine = simulate_batch(P, [10.0, 3800.0], 2.1e5, 10.0, 0.0, 0.003, load_grid=8192)
    assert 8 * 2 * np.pi / 8192 * P.R < fine.contact_half_length_m[0] < 0.005
