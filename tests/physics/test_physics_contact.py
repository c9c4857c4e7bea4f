"""Unitire pressure, brush stress and the projection of road loads on the ring."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

from physics.contact import brush_stress, project_on_ring, unitire_coefficients, unitire_shape


@pytest.mark.parametrize("n", [0.5, 1.0, 2.0, 3.7])
@pytest.mark.parametrize("lam", [-0.5, 0.0, 0.8])
@pytest.mark.parametrize("skew", [-0.06, 0.0, 0.05])
def test_unitire_normalisation_and_centre_of_pressure(n, lam, skew):
    """Eq. 21: integral of eta = 2 (so q_z integrates to F_z), integral of eta u = 2 Delta/a."""
    f = lambda u: float(unitire_shape(np.array(u), n, lam, skew))  # noqa: E731
    assert quad(f, -1, 1, limit=200)[0] == pytest.approx(2.0, rel=1e-9)
    assert quad(lambda u: u * f(u), -1, 1, limit=200)[0] == pytest.approx(2 * skew, abs=1e-10)
    assert f(-1.0) == pytest.approx(0.0, abs=1e-12) and f(1.0) == pytest.approx(0.0, abs=1e-12)
    u = np.linspace(-1, 1, 2001)
    assert np.all(unitire_shape(u, n, lam, skew) >= 0)


def test_unitire_reduces_to_parabola():
    """n = 1, lambda = 0, Delta = 0 is the classical 3 F_z / (4 a) (1 - (x/a)^2) (Eq. 19)."""
    u = np.linspace(-1, 1, 101)
    assert_allclose(unitire_shape(u, 1.0, 0.0, 0.0), 1.5 * (1 - u**2), atol=1e-14)
    A, B = unitire_coefficients(1.0, 0.0, 0.0)
    assert A == pytest.approx(1.5) and B == 0.0


def test_unitire_rejects_negative_pressure_shape():
    with pytest.raises(ValueError, match="unitire_skew"):
        unitire_shape(np.zeros(3), 2.0, 0.0, 0.3)


def contact(a=0.06, Fz=3800.0, G=4001):
    x = np.linspace(a, -a, G)  # leading edge first
    q_z = Fz / (2 * a) * unitire_shape(x / a, 2.0, 0.0, 0.0)
    return x, q_z


@pytest.mark.parametrize("slip", [1e-4, -1e-4])
def test_brush_full_adhesion_for_small_slip(slip):
    """Small slip: adhesion but for a sliver at the trailing edge (where q_z -> 0), so
    F_x = 2 k_x a^2 kappa, the brush slip stiffness."""
    a, k_x = 0.06, 9e6
    x, q_z = contact(a)
    tau, sliding = brush_stress(x, a, q_z, slip, k_x, 1.0, 0.8)
    assert 0 < np.mean(sliding) < 1e-3 and sliding[-2]
    Fx = -np.trapezoid(tau, x)
    assert Fx == pytest.approx(2 * k_x * a**2 * slip, rel=1e-3)
    assert np.sign(Fx) == np.sign(slip)  # driving pushes the tyre forward, braking backward


@pytest.mark.parametrize("slip", [0.9, -0.9])
def test_brush_full_sliding_for_large_slip(slip):
    """Large slip: the whole contact slides, F_x -> mu_d F_z sgn(kappa)."""
    a, Fz = 0.06, 3800.0
    x, q_z = contact(a, Fz)
    tau, sliding = brush_stress(x, a, q_z, slip, 9e6, 1.0, 0.8)
    assert sliding[1:-1].all()
    assert -np.trapezoid(tau, x) == pytest.approx(0.8 * Fz * np.sign(slip), rel=1e-5)


def test_brush_slides_from_the_rear_and_respects_friction_bound():
    a, Fz = 0.06, 3800.0
    x, q_z = contact(a, Fz)
    tau, sliding = brush_stress(x, a, q_z, 0.03, 9e6, 1.0, 0.8)
    first = np.argmax(sliding)
    assert 0 < first < x.size - 1 and sliding[first:-1].all() and not sliding[:first].any()
    assert np.all(np.abs(tau) <= 1.0 * q_z + 1e-9)


def test_projection_balances_vertical_and_longitudinal_force():
    """Resultant of the ring loads (q_w e_r + q_v e_theta over R dphi) equals (F_x, F_z)."""
    R, l, a, Fz = 0.3023, 0.009, 0.065, 4200.0
    phi = np.linspace(-a / R, a / R, 20001)
    x = -R * phi
    q_z = Fz / (2 * a) * unitire_shape(x / a, 1.7, 0.3, 0.04)
    tau, _ = brush_stress(x, a, q_z, 0.02, 9e6, 1.0, 0.8)
    q_w, q_v, q_beta = project_on_ring(phi, q_z, tau, l)
    # e_r = (-sin, -cos), e_theta = (-cos, sin) in (x forward, z up) at ring angle phi.
    fx = np.trapezoid((-q_w * np.sin(phi) - q_v * np.cos(phi)) * R, phi)
    fz = np.trapezoid((-q_w * np.cos(phi) + q_v * np.sin(phi)) * R, phi)
    Fx = np.trapezoid(tau * R, phi)
    assert fz == pytest.approx(Fz, rel=1e-6)
    assert fx == pytest.approx(Fx, rel=1e-6)
    assert abs(Fx) > 100  # the check is not trivially 0 = 0
    # Eq. 57: the bristle moment is l times the tangential part of the longitudinal stress.
    assert_allclose(q_beta, -l * tau * np.cos(phi), atol=1e-9)
