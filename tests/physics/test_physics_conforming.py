"""The conforming contact (docs/physics.md, Sec. 5.4) and the tread that stiffens as it wears (Sec. 6.6).

Complementarity and force balance, two independent solvers (the finite-difference ring with a
dense active-set contact; the modal ring with a dense active set, damped), the kinematic shear
against a direct integration, zero-torque free rolling, published trends of the contact length
and the pressure shape, the series law of k_x, and the compiled stick/slip pass.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import physics.conforming as conforming
from physics import PAPER_EXACT, TireParameters, footprint_profile, simulate_batch
from physics.bases import vertical_projection
from physics.block import solve_block
from physics.kernels import stick_slip
from physics.reference import conforming_contact_fd
from physics.ring import _dynamic_stiffness
from physics.shear import BristleField
from physics.simulate import _prepare
from physics.tread import radial_stiffness, shear_stiffness
from tests.physics.test_physics_kinematic import sequential_stick_slip

P = TireParameters()
V40, P210 = 40 / 3.6, 2.1e5


def block(params, **cond):
    """The block solution (physics.block.solve_block) of scalar operating points, grid 2048."""
    cond = {"speed_mps": V40, "slip_ratio": 0.0, "wear_m": 0.0, **cond}
    B, c, p = _prepare(params, cond.pop("load_N"), cond.pop("pressure_Pa"), cond.pop("speed_mps"),
                       cond.pop("slip_ratio"), cond.pop("wear_m"), 1024, cond)
    return solve_block(p, c, params.n_modes, 2048), p


@pytest.mark.parametrize("load, pressure, slip, wear", [
    (3800.0, 2.1e5, 0.0, 0.0), (2000.0, 3.0e5, 0.02, 0.006), (7000.0, 1.8e5, -0.06, 0.003), (5000.0, 2.4e5, 0.5, 0.0)])
def test_pressure_and_gap_are_complementary_and_balance_the_load(load, pressure, slip, wear):
    """q_z >= 0, g >= 0, q_z g = 0: the gap inside the contact is far below 1 % of the deflection
    (the contact solve's tolerance), the surface clears the road outside, sum q_z dx = F_z."""
    f = footprint_profile(P, load, pressure, V40, slip, wear)
    q, g, rho = f.pressure_N_m, f.gap_m, f.deflection_m
    dx = abs(f.x_m[1] - f.x_m[0])
    assert q.min() >= 0 and g.min() > -1e-6 * rho
    inside = q > 1e-9 * q.max()  # (a point just outside carries k_t times a rounding-sized overlap)
    assert np.abs(g[inside]).max() < 1e-6 * rho
    assert np.abs(q * g).max() < 1e-6 * rho * q.max()
    assert np.sum(q) * dx == pytest.approx(load, rel=1e-9)
    edge = np.flatnonzero(inside)[[0, -1]]
    assert np.all(g[: edge[0] - 5] > 1e-5 * rho) and np.all(g[edge[1] + 6:] > 1e-5 * rho)


def test_free_rolling_is_at_zero_wheel_torque():
    """Slip ratio 0: H F_x + sum x q_z dx = 0 with H = R0 - rho the hub height (Sec. 6.5); the pressure
    centre ahead of the axle (ring damping) makes F_x a small rolling resistance."""
    loads = np.array([3000.0, 5000.0])
    r = simulate_batch(P, loads, P210, V40, 0.0, 0.002)
    for i, load in enumerate(loads):
        f = footprint_profile(P, load, P210, V40, 0.0, 0.002)
        moment = np.sum(f.x_m * f.pressure_N_m) * abs(f.x_m[1] - f.x_m[0])
        H = P.outer_radius_new - 0.002 - f.deflection_m
        assert H * r.Fx_N[i] + moment == pytest.approx(0.0, abs=1e-6 * load * f.contact_half_length_m)
        assert -0.01 * load < r.Fx_N[i] < 0 and moment > 0
    assert np.all(np.abs(simulate_batch(P.replace(zeta=0.0), loads, P210, V40, 0.0, 0.002).Fx_N) < 1e-6 * loads)


@pytest.mark.parametrize("load, wear", [(3800.0, 0.0), (6000.0, 0.004)])
def test_against_the_finite_difference_ring_with_a_dense_active_set(load, wear):
    """Independent: the undamped FD ring (no modal sum) and a dense active-set contact solve, no
    tread shear; the same 1024-point grid. Pressure within 0.3 % of its peak, the same contact
    points, deflection within 1e-4 of itself, liner strain within 1.5 % of its peak (the FD
    strain's O(h^2) and the 60-mode truncation; physics.reference)."""
    p = TireParameters(zeta=0.0, tread_shear="slip_only")
    phi, q, rho, strain = conforming_contact_fd(p, load, P210, wear, n_points=1024)
    f = footprint_profile(p, load, P210, 10.0, 0.0, wear, load_grid=1024)
    q_model = np.interp(phi, -f.x_m / p.R, f.pressure_N_m)
    assert np.abs(q_model - q).max() < 3e-3 * q.max()
    assert abs(np.count_nonzero(q_model > 0) - np.count_nonzero(q > 0)) <= 1
    assert f.deflection_m == pytest.approx(rho, rel=1e-4)
    r = simulate_batch(p, load, P210, 10.0, 0.0, wear, load_grid=1024, n_angles=1024)
    assert np.abs(r.strain[0] - strain).max() < 1.5e-2 * np.abs(strain).max()


def test_damped_contact_against_a_dense_modal_solve():
    """The damped ring's contact (no shear: the slip-only brush at kappa = 0) against a dense
    active-set solve with the full modal compliance on the same grid (no coarse space, no Newton)."""
    p = TireParameters(zeta=0.08, tread_shear="slip_only")
    load, speed = 4200.0, 30.0
    sol, pd = block(p, load_N=load, pressure_Pa=P210, speed_mps=speed)
    key = sol["key"]
    phi = key[0] + key[1] * np.arange(key[2])
    n = np.arange(p.n_modes + 1)
    R0 = p.outer_radius_new
    D = _dynamic_stiffness(p, P210, speed / R0, n)
    Vp = vertical_projection(key, p.n_modes)
    A = ((np.exp(1j * np.outer(phi, n)) * (-1j * n / D)) @ (Vp[:, :n.size] + 1j * Vp[:, n.size:]).T).real
    k_t, sec, dx = radial_stiffness(pd, p.l), 1 / np.cos(phi), p.R * key[1]
    active = np.abs(phi) < 0.1
    for _ in range(50):
        idx = np.flatnonzero(active)
        S = np.zeros((idx.size + 1, idx.size + 1))
        S[:-1, :-1] = np.eye(idx.size) / k_t - A[np.ix_(idx, idx)]
        S[:-1, -1], S[-1, :-1] = -sec[idx], dx
        x = np.linalg.solve(S, np.concatenate([R0 - R0 * sec[idx], [load]]))
        q = np.zeros(phi.size)
        q[idx] = x[:-1]
        new = (R0 + A @ q - (R0 - x[-1]) * sec) > 0
        new[idx[x[:-1] < 0]] = False
        if np.array_equal(new, active):
            break
        active = new
    assert_allclose(sol["q_z"][0], q, rtol=0, atol=1e-6 * q.max())
    assert sol["deflection"][0, 0] == pytest.approx(x[-1], rel=1e-8)
    assert sol["x_le"][0, 0] > -sol["x_te"][0, 0]  # damping pushes the contact forward


def test_kinematic_shear_is_the_tip_kinematics_of_the_converged_belt():
    """Independent of the fixed point: integrate (tip speed - road speed) / road speed from the
    solved leading edge on a fine grid with the final ring's curvature (Sec. 6.1); where the tread
    sticks it equals the returned deflection tau / k_x."""
    from scipy.integrate import cumulative_trapezoid

    slip, wear = 0.02, 0.002
    sol, pd = block(P, load_N=3800.0, pressure_Pa=P210, slip_ratio=slip, wear_m=wear)
    C, x_le, R0, l = sol["C"][0], sol["x_le"][0, 0], sol["R0"][0, 0], sol["l"][0, 0]
    n = np.arange(C.size)
    fine = np.linspace(-x_le / P.R, -sol["x_te"][0, 0] / P.R, 40001)
    dkappa = (1j * (n - n**3) * C * np.exp(1j * np.outer(fine, n))).real.sum(axis=1) / P.R**2
    tip = R0 + P.R * (P.h / 2 + l) * dkappa
    e = cumulative_trapezoid(tip / (sol["rolling_radius"][0, 0] / (1 + slip)) - 1, fine * P.R, initial=0)
    x = -P.R * sol["phi"]
    inside = (x < x_le) & (x > sol["x_te"][0, 0])
    stick = inside & (sol["sliding"][0] == 0)
    assert stick.sum() > 60
    e_model = sol["tau"][0] / shear_stiffness(pd, l)
    assert_allclose(e_model[stick], np.interp(-x[stick] / P.R, fine, e), rtol=0, atol=1e-6 * np.abs(e).max())


def test_contact_length_and_deflection_against_the_load():
    """The contact grows with the load like the de Hoogh / Pacejka relation a = R0 (q_ra2 rho/R0 +
    q_ra1 sqrt(rho/R0)) at the solved deflection, but 20-35 % shorter: the paper's ring carries the
    inflation over its width b, so the road carries at least p0 b where the belt lies flat
    (2a <= F_z / (p0 b) + a bending share); docs/physics.md, Sec. 5.4. The vertical stiffness is a
    passenger tyre's (200-320 kN/m)."""
    loads = np.array([2000.0, 3000.0, 3800.0, 4600.0, 6000.0, 7000.0])
    r = simulate_batch(P, loads, P210, V40, 0.0, 0.0)
    a, rho = r.contact_half_length_m, r.deflection_m
    R0 = P.outer_radius_new
    de_hoogh = R0 * (P.q_ra2 * rho / R0 + P.q_ra1 * np.sqrt(rho / R0))
    assert np.all(np.diff(a) > 0) and np.all(np.diff(rho) > 0) and np.all(np.diff(a / loads) < 0)
    assert np.all((a / de_hoogh > 0.62) & (a / de_hoogh < 0.82))
    assert np.all((loads / rho > 2.0e5) & (loads / rho < 3.2e5))
    higher = simulate_batch(P, 3800.0, np.array([1.8e5, 2.4e5, 3.0e5]), V40, 0.0, 0.0)
    assert np.all(np.diff(higher.contact_half_length_m) < 0) and np.all(np.diff(higher.deflection_m) < 0)


def test_pressure_turns_from_convex_to_concave_with_the_load():
    """Measured centreline pressure of radial tyres on a ring model with tread springs (Kagami,
    Akasaka and Hasegawa, Nippon Gomu Kyokaishi 65 (1992) 241): the distribution changes from
    convex (maximum at the centre) to concave as the load grows."""
    def profile(load, pressure):
        f = footprint_profile(P.replace(zeta=0.0), load, pressure, V40, 0.0, 0.0)
        return f.x_m, f.pressure_N_m

    for load in (2000.0, 3800.0):
        x, q = profile(load, P210)
        assert abs(x[np.argmax(q)]) < 2e-3
    x, q = profile(7000.0, 1.8e5)
    centre = q[np.argmin(np.abs(x))]
    assert abs(x[np.argmax(q)]) > 0.01 and centre < q.max() - 0.01 * q.max()


def test_worn_tread_is_stiffer_conforms_less_and_rolls_smaller():
    """Wear: k_t = E_tread b_t / l rises, the contact shortens, R_e falls (by less than the wear)."""
    wear = np.array([0.0, 0.003, 0.006])
    r = simulate_batch(P, 3800.0, P210, V40, 0.0, wear)
    assert np.all(np.diff(r.contact_half_length_m) < 0)
    dR = np.diff(r.rolling_radius_m)
    assert np.all((dR < 0) & (dR > -0.003))


def test_symmetric_without_damping_and_speed_independent():
    """zeta = 0: symmetric trace at free rolling (no sliding), the same trace at every speed."""
    p = TireParameters(zeta=0.0, mu_s=5.0, mu_d=5.0)
    r = simulate_batch(p, 3800.0, P210, V40, 0.0, 0.002)
    e = r.strain[0]
    assert_allclose(e, np.roll(e[::-1], 1), rtol=0, atol=1e-8 * np.abs(e).max())
    s = simulate_batch(TireParameters(zeta=0.0), 3800.0, P210, np.array([1.0, 10.0, 40.0]), 0.03, 0.003)
    assert_allclose(s.strain[1:], np.broadcast_to(s.strain[0], (2, s.strain.shape[1])), rtol=0,
                    atol=1e-9 * np.abs(s.strain).max())


def test_a_contact_that_outgrows_its_grid_is_solved_again(monkeypatch):
    """A too small starting window: the contact reaches its ends and is solved on a wider grid, with
    the same result (the window sets the cost, not the answer)."""
    loads = np.array([2500.0, 6500.0])
    ref = simulate_batch(P, loads, 1.9e5, V40, 0.01, 0.0)
    monkeypatch.setattr(conforming, "_WINDOW_CHORD", 0.3)
    small = simulate_batch(P, loads, 1.9e5, V40, 0.01, 0.0)
    assert_allclose(small.strain, ref.strain, rtol=0, atol=1e-7 * np.abs(ref.strain).max())
    assert_allclose(small.contact_half_length_m, ref.contact_half_length_m, rtol=1e-6)


def test_slip_only_brush_on_the_conforming_contact():
    """tread_shear="slip_only" with the conforming contact: the brush of Eq. 23 from the solved
    leading edge; slip stiffness 2 k_x a^2 for small slip, full sliding at large slip."""
    p = TireParameters(tread_shear="slip_only", tread_stiffness="constant")
    r = simulate_batch(p, 3800.0, P210, V40, np.array([0.0, 1e-4, -1e-4, 0.5]), 0.0)
    a = r.contact_half_length_m[0]
    assert r.Fx_N[0] == 0.0 and r.Fx_N[2] < 0 < r.Fx_N[1]
    assert r.Fx_N[1] == pytest.approx(2 * p.k_x * a**2 * 1e-4, rel=0.05)
    assert r.Fx_N[3] == pytest.approx(0.8 * 3800.0, rel=2e-2)
    assert_allclose(r.rolling_radius_m, p.outer_radius_new)


def test_tread_stiffness_follows_the_depth_in_series_with_the_carcass():
    """k_x(l) = 1 / (l / (G_t b_t) + 1 / k_c): k_x at the new depth, 1.39 k_x at 6 mm of wear with the
    default 50/50 split; the constant law keeps k_x; the model's slip stiffness rises with wear."""
    pd = dict(P.__dict__)
    l = P.l - np.array([0.0, 0.003, 0.006])
    k = shear_stiffness(pd, l)
    assert k[0] == pytest.approx(P.k_x) and k[2] == pytest.approx(1.39 * P.k_x, rel=5e-3)
    assert np.all(np.diff(k) > 0)
    assert_allclose(shear_stiffness({**pd, "tread_stiffness": "constant"}, l), P.k_x)
    block_share = P.l / (P.G_t * P.b_t) * P.k_x
    assert block_share == pytest.approx(0.5, rel=0.01)
    r = simulate_batch(P, 3800.0, P210, V40, np.array([-1e-4, 1e-4, -1e-4, 1e-4]), np.array([0, 0, 0.006, 0.006]))
    stiffness = (r.Fx_N[[1, 3]] - r.Fx_N[[0, 2]]) / 2e-4
    assert 1.05 < stiffness[1] / stiffness[0] < 1.6  # k_x up 39 %, the stiffer tread's contact shorter
    with pytest.raises(ValueError, match="k_x must be below G_t b_t / l"):
        TireParameters(G_t=5e5)


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_stick_slip_equals_the_sequential_reference(seed):
    """physics.kernels.stick_slip = the point-by-point reference and physics.shear.BristleField
    (deflection, d e / d mu, sliding weights)."""
    rng = np.random.default_rng(seed)
    G = 90
    idx = np.arange(G)
    for _ in range(20):
        lo, hi = rng.integers(2, 15), G - rng.integers(2, 15)
        inside = (idx >= lo) & (idx <= hi)
        u = np.clip((2 * idx - lo - hi) / (hi - lo), -1, 1)
        q = np.where(inside, 1 - u**4, 0.0)
        bs = rng.uniform(0.5, 1.2) * q * 1e-3
        bd = rng.uniform(0.6, 1.0) * bs
        xi = np.maximum(idx - lo, 0) * 1e-3
        E = rng.uniform(-0.05, 0.05) * xi + rng.uniform(0, 6e-4) * np.sin(xi * rng.uniform(40, 120))
        P_ = rng.uniform(0.9, 1.1, G) * xi
        g, dedmu, slide = np.zeros(G), np.zeros(G), np.zeros(G)
        stick_slip(E, P_, bs, bd, lo, hi, g, dedmu, slide)
        assert_allclose(g, sequential_stick_slip(E[None], inside[None], bs[None], bd[None])[0], rtol=0, atol=1e-15)
        e_ref, dedmu_ref, slide_ref = BristleField(inside[None], bs[None], bd[None]).deflection(E[None], P_[None])
        assert_allclose(dedmu, dedmu_ref[0], rtol=0, atol=1e-15)
        assert_allclose(slide, slide_ref[0], rtol=0, atol=1e-15)


def test_paper_exact_leaves_the_new_mechanisms_off():
    assert (PAPER_EXACT.contact, PAPER_EXACT.footprint, PAPER_EXACT.tread_shear, PAPER_EXACT.tread_stiffness) == (
        "prescribed", "constant", "slip_only", "constant")


def test_rolling_radius_study_against_the_inextensible_tread_band():
    """physics.studies.rolling_radius_study (scripts/rolling_radius.py): R < R_e < R0 - rho/3 (the
    inextensible band's value, Pacejka 2012: only the neutral line is inextensible here), R_e falls
    with load, rises with pressure, falls by about half the wear; the slip stiffness rises with wear."""
    from physics.studies import rolling_radius_study

    t = rolling_radius_study(P)
    for rows in t.values():
        for r in rows:
            assert P.R * 1e3 < r["rolling_radius_mm"] < r["r0_minus_rho_over_3_mm"]
            assert -0.01 * r["load_N"] < r["Fx_free_N"] < 0
    re = {k: np.array([r["rolling_radius_mm"] for r in rows]) for k, rows in t.items()}
    assert np.all(np.diff(re["load"]) < 0) and np.all(np.diff(re["pressure"]) > 0)
    assert -0.7 < (re["wear"][-1] - re["wear"][0]) / 6.0 < -0.3
    c = [r["slip_stiffness_per_load"] for r in t["wear"]]
    assert c[-1] > 1.05 * c[0]


def test_tolerances_keep_the_trace_within_1e8_of_a_tighter_solve(monkeypatch):
    """CONTACT_TOL, SHEAR_TOL and the free-rolling stage's loosening keep the strain within 1e-8 and
    R_e within 1e-8 m of a solve ten times tighter in the contact and the shear, with a fully
    converged free-rolling stage (docs/physics.md, Sec. 6.4)."""
    import physics.coupled_contact as cc

    rng = np.random.default_rng(5)
    n = 24
    cond = (rng.uniform(2000, 7000, n), rng.uniform(1.8e5, 3.0e5, n), rng.uniform(3, 40, n),
            rng.uniform(-0.1, 0.1, n), rng.uniform(0, 0.006, n))
    base = simulate_batch(P, *cond)
    monkeypatch.setattr(cc, "CONTACT_TOL", cc.CONTACT_TOL / 10)
    monkeypatch.setattr(cc, "SHEAR_TOL", cc.SHEAR_TOL / 10)
    monkeypatch.setattr(cc, "MU_TOL", cc.MU_TOL / 10)
    monkeypatch.setattr(cc, "_FREE_LOOSE", 1.0)
    tight = simulate_batch(P, *cond)
    assert np.abs(base.strain - tight.strain).max() < 1e-8
    assert np.abs(base.rolling_radius_m - tight.rolling_radius_m).max() < 1e-8


def test_slip_only_brush_on_a_saddle_pressure_sticks_again_and_converges():
    """The paper's rule (adhesion from the leading edge, then sliding to the trailing edge) is Sec.
    6.3's stick/slip on a convex pressure; on the saddle pressure of a heavy load a bristle that
    slid at the centre dip sticks again where the bound outgrows it. With the paper's rule these
    operating points had no fixed point (the call raised; 10 % of the dataset's ranges)."""
    p = TireParameters(tread_shear="slip_only")
    heavy = dict(load_N=np.array([6717.6, 6789.1, 6834.6]), pressure_Pa=np.array([2.608e5, 1.916e5, 1.962e5]),
                 speed_mps=np.array([13.35, 14.60, 8.21]), slip_ratio=np.array([0.0721, 0.0416, 0.0538]),
                 wear_m=np.array([0.0053, 0.0042, 0.0031]))
    r = simulate_batch(p, n_angles=256, **heavy)
    assert np.all(np.isfinite(r.strain)) and np.all((0 < r.Fx_N) & (r.Fx_N < p.mu_d * heavy["load_N"]))
    sol, _ = block(p, load_N=3800.0, pressure_Pa=P210, slip_ratio=0.02)  # convex: one slide to the end
    inside = sol["q_z"][0] > 0
    sliding = sol["sliding"][0][inside] > 0
    onset = np.argmax(sliding)
    assert sliding.any() and np.all(sliding[onset + 1:])


def test_a_contact_pushed_forward_by_a_high_slip_ratio_is_solved_on_a_wider_cut():
    """8.3 kN at 244 kPa on a soft tyre with high friction: driving at slip ratio 0.177 pushes the
    leading edge past the coupled stages' grid, which is cut to the vertical start's contact. A
    wider window rebuilt the same cut, so the contact overflowed it until the window's cap, and
    simulate_batch refused the trace as "load_N too high for pressure_Pa" for a contact of normal
    length. Now the cut widens first: the traction rises towards mu_d F_z with the slip ratio."""
    soft = dict(mu_s=1.2658, mu_d=1.1815, zeta=0.0761, unitire_lambda=0.1461, unitire_skew=0.0942,
                k_w=8.184e5, k_v=2.262e5, E=6.829e8, k_x=1.1604e7, E_tread=4.505e6, G_t=1.327e6)
    load = 8255.62
    r = simulate_batch(P, load, 2.4412e5, 36.9, [0.1, 0.177, 0.25], P.l - 6.51e-3, n_angles=128, **soft)
    assert np.all(np.diff(r.Fx_N) > 0) and r.Fx_N[-1] < soft["mu_d"] * load
    assert np.all(r.sliding_fraction > 0.5) and np.all(np.diff(r.sliding_fraction) > 0)
    assert r.contact_half_length_m.max() < 0.3 * (P.R + 0.5 * P.h + P.l - 6.51e-3)  # far inside the 0.45 R0 cap
