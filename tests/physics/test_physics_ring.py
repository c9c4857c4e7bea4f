"""Modal ring solver against an independent solver, its own limits and the rotating frame."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from physics import TireParameters, point_load_response, ring_response
from physics.reference import finite_difference_response
from physics.ring import _dynamic_stiffness, dynamic_stiffness_of_speed

P0 = 2.1e5
SIG = 0.08  # width of the smooth test loads [rad]


def smooth_loads(params, q0=3.0e4, t0=2.0e4):
    """Gaussian radial load, odd tangential load and its bristle moment (all smooth)."""
    qw = lambda f: -q0 * np.exp(-0.5 * (f / SIG) ** 2)  # noqa: E731
    qv = lambda f: t0 * (f / SIG) * np.exp(-0.5 * (f / SIG) ** 2)  # noqa: E731
    qb = lambda f: params.l * qv(f)  # noqa: E731
    return qw, qv, qb


GRID = np.linspace(-0.8, 0.8, 1601)  # loads are < 1e-40 of their peak beyond |phi| = 0.8


def modal(params, phi_eval, omega=30.0, pressure=P0):
    qw, qv, qb = smooth_loads(params)
    return ring_response(params, pressure, omega, GRID, qw(GRID), qv(GRID), qb(GRID), phi_eval, -params.y)


def rel_err(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def test_agrees_with_finite_difference_solver():
    """Modal sum (60 modes) vs periodic finite differences of the steady ODE (undamped)."""
    p = TireParameters(zeta=0.0)
    qw, qv, qb = smooth_loads(p)
    phi1, V1, W1, e1 = finite_difference_response(p, P0, qw, qv, qb, -p.y, n_points=1024)
    phi0, V0, W0, e0 = finite_difference_response(p, P0, qw, qv, qb, -p.y, n_points=512)
    r = modal(p, phi1)
    assert rel_err(V1, r.v) < 1e-4
    assert rel_err(W1, r.w) < 5e-4
    assert rel_err(e1, r.strain) < 2e-3
    # The FD error is second order: Richardson extrapolation on the shared points closes the gap.
    e_rich = (4 * e1[::2] - e0) / 3
    assert rel_err(e_rich, r.strain[::2]) < 1e-4
    assert rel_err(e0, r.strain[::2]) / rel_err(e1, r.strain) == pytest.approx(4.0, rel=0.15)


def test_60_and_120_modes_converge():
    phi = np.linspace(-np.pi, np.pi, 1024, endpoint=False)
    r60 = modal(TireParameters(), phi)
    r120 = modal(TireParameters(n_modes=120), phi)
    assert rel_err(r60.strain, r120.strain) < 1e-3


def test_undamped_response_independent_of_speed():
    p = TireParameters(zeta=0.0)
    phi = np.linspace(-np.pi, np.pi, 512, endpoint=False)
    slow, fast = modal(p, phi, omega=1.0), modal(p, phi, omega=60.0)
    assert_allclose(fast.strain, slow.strain, rtol=0, atol=1e-12 * np.abs(slow.strain).max())
    assert_allclose(fast.v, slow.v, rtol=1e-12, atol=1e-18)


def test_undamped_symmetric_load_gives_symmetric_strain():
    p = TireParameters(zeta=0.0)
    phi = np.linspace(-1.0, 1.0, 401)
    qw = -3e4 * np.exp(-0.5 * (GRID / SIG) ** 2)
    r = ring_response(p, P0, 30.0, GRID, qw, 0 * GRID, 0 * GRID, phi, -p.y)
    assert_allclose(r.strain, r.strain[::-1], atol=1e-10 * np.abs(r.strain).max())
    assert_allclose(r.v, -r.v[::-1], atol=1e-10 * np.abs(r.v).max())


def test_damping_lags_response_towards_trailing_edge():
    """zeta > 0: every mode is delayed, the strain centroid moves to phi > 0 (trailing)."""
    phi = np.linspace(-0.6, 0.6, 1201)
    qw = -3e4 * np.exp(-0.5 * (GRID / SIG) ** 2)
    centroids = []
    for zeta in (0.0, 0.05, 0.15):
        r = ring_response(TireParameters(zeta=zeta), P0, 35.0, GRID, qw, 0 * GRID, 0 * GRID, phi, -TireParameters().y)
        tension = np.clip(r.strain, 0, None)
        centroids.append(np.sum(phi * tension) / np.sum(tension))
    assert abs(centroids[0]) < 1e-9
    assert 0 < centroids[1] < centroids[2]


def test_fixed_frame_equals_rotating_frame_modal_equations():
    """D_n reproduces the rotating-frame 2x2 system of Eq. 47 (damped) under steady forcing.

    In the rotating frame the contact force on mode n oscillates at n Omega; the real system
    m a'' + c a' - g b' + k a = xi, m b'' + c b' + g a' + k b = eta is solved directly for the
    harmonic amplitudes and compared with C_n = F_n / D_n.
    """
    p = TireParameters(zeta=0.05)
    Om, n = 40.0, np.arange(0, 31)
    R, A, I = p.R, p.A, p.I
    rhoA = p.rho * A
    sigma0A = P0 * p.b * R + rhoA * R**2 * Om**2
    n2 = n**2.0
    m = rhoA * (1 + n2)
    g = 4 * n * rhoA * Om
    k = ((p.E * I * n2 / R**4 + sigma0A / R**2) * (n2 - 1) ** 2 + (P0 * p.b / R) * (n2 - 1)
         + p.k_v + p.k_w * n2 - rhoA * Om**2 * (1 + n2))
    c = 2 * p.zeta * np.sqrt(m * k)
    F = np.exp(1j * 0.3 * n) * (1 + 0.5j)  # arbitrary complex modal forces
    w = n * Om
    # a(t) = Re(Ca e^{iwt}), b(t) = Re(Cb e^{iwt}); forcing xi - i eta = F e^{iwt}.
    Ca, Cb = np.zeros(n.size, complex), np.zeros(n.size, complex)
    for j in range(n.size):
        Zd = -m[j] * w[j] ** 2 + 1j * w[j] * c[j] + k[j]
        G = 1j * w[j] * g[j]
        M = np.array([[Zd, -G], [G, Zd]])
        Ca[j], Cb[j] = np.linalg.solve(M, np.array([F[j], 1j * F[j]]))  # xi = F, eta = iF
    # The steady solution is a forward-travelling wave: b = Re(i Ca e^{iwt}), v = Re(Ca e^{in(theta+Omega t)}).
    assert_allclose(Cb, 1j * Ca, rtol=1e-10)
    D = _dynamic_stiffness(p, P0, Om, n)
    assert_allclose(Ca, F / D, rtol=1e-10)


def test_point_load_is_limit_of_narrow_distributed_load():
    p = TireParameters()
    phi = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    width = 2e-4
    grid = np.linspace(-0.01, 0.01, 2001)
    density = np.exp(-0.5 * (grid / width) ** 2) / (np.sqrt(2 * np.pi) * width)
    Qw, Qv, Qb = -1000.0, 300.0, 5.0
    dist = ring_response(p, P0, 30.0, grid, Qw * density, Qv * density, Qb * density, phi, -p.y)
    point = point_load_response(p, P0, 30.0, 0.0, Qw, Qv, Qb, phi, -p.y)
    assert rel_err(dist.strain, point.strain) < 1e-3
    assert rel_err(dist.w, point.w) < 1e-4


def test_point_load_moves_with_phi0():
    p = TireParameters()
    phi = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    a = point_load_response(p, P0, 30.0, 0.0, -1000.0, 0.0, 0.0, phi, -p.y)
    b = point_load_response(p, P0, 30.0, 0.5, -1000.0, 0.0, 0.0, phi + 0.5, -p.y)
    assert_allclose(b.strain, a.strain, atol=1e-10 * np.abs(a.strain).max())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(pressure_Pa=-1.0), "pressure_Pa"),
        (dict(omega_rad_s=-2.0), "omega_rad_s"),
        (dict(omega_rad_s=np.nan), "omega_rad_s"),
        (dict(phi_load=np.array([0.0, 0.1, 0.3])), "uniformly spaced"),
        (dict(q_w=np.zeros(5)), "q_w"),
        (dict(q_v=np.full(GRID.size, np.inf)), "q_v"),
        (dict(z_m=np.nan), "z_m"),
        (dict(omega_rad_s=5000.0), "critical speed"),
        (dict(params="not params"), "params"),
    ],
)
def test_ring_response_rejects_bad_input(kwargs, match):
    p = TireParameters()
    args = dict(params=p, pressure_Pa=P0, omega_rad_s=30.0, phi_load=GRID, q_w=0 * GRID, q_v=0 * GRID,
                q_beta=0 * GRID, phi_eval=np.zeros(3), z_m=-p.y)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ring_response(**args)


@pytest.mark.parametrize("kwargs, match", [(dict(phi0=np.nan), "phi0"), (dict(Q_w=np.inf), "Q_w"),
                                           (dict(pressure_Pa=0.0), "pressure_Pa")])
def test_point_load_response_rejects_bad_input(kwargs, match):
    p = TireParameters()
    args = dict(params=p, pressure_Pa=P0, omega_rad_s=30.0, phi0=0.0, Q_w=-1.0, Q_v=0.0, Q_beta=0.0,
                phi_eval=np.zeros(3), z_m=-p.y)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        point_load_response(**args)


def test_the_critical_speed_is_where_the_first_mode_loses_its_stiffness():
    """Omega_c^2 = (k_v + k_w) / (2 rho b h) (the n = 1 rigid-body mode; higher modes stiffen with
    speed): D(Omega) admits speeds below it per row and refuses them above it."""
    p = TireParameters()
    om_c = np.sqrt((p.k_v + p.k_w) / (2 * p.rho * p.b * p.h))
    D = dynamic_stiffness_of_speed(p, np.array([[P0], [P0]]), np.arange(61))
    assert D.admits(np.array([[0.99 * om_c], [1.01 * om_c]])).tolist() == [True, False]
    D(np.array([[0.99 * om_c], [0.5 * om_c]]))
    with pytest.raises(ValueError, match="critical speed"):
        D(np.array([[0.99 * om_c], [1.01 * om_c]]))
