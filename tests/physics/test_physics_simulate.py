"""simulate_batch / simulate: shape of the trace, contact solve, wear, vectorisation, errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from physics import PAPER_EXACT, OperatingCondition, TireParameters, simulate, simulate_batch, simulate_batch_at_force

V40 = 40 / 3.6
P210 = 2.1e5
PRESCRIBED = TireParameters(contact="prescribed")


def peaks(phi, strain):
    """Tensile peak, leading (phi < 0) and trailing (phi > 0) compressive peaks [-]."""
    return strain.max(), strain[phi < 0].min(), strain[phi > 0].min()


def test_one_tensile_two_compressive_shape_with_tension_at_centre():
    r = simulate(TireParameters(), OperatingCondition(3800.0, P210, V40, 0.01, 0.0))
    phi, e = r.phi, r.strain
    a_phi = r.contact_half_length_m / TireParameters().R
    centre = np.argmin(np.abs(phi))
    assert e[centre] > 0  # tension at the liner at the contact centre
    assert abs(phi[np.argmax(e)]) < 0.5 * a_phi
    lead, trail = np.argmin(np.where(phi < 0, e, np.inf)), np.argmin(np.where(phi > 0, e, np.inf))
    assert e[lead] < 0 and e[trail] < 0
    assert 0.7 * a_phi < -phi[lead] < 2.0 * a_phi and 0.7 * a_phi < phi[trail] < 2.0 * a_phi
    # Far from the contact the ring is barely strained.
    far = np.abs(phi) > 1.5
    assert np.abs(e[far]).max() < 0.1 * e.max()
    # Exactly one tensile lobe: the strain crosses zero once on each side around the peak.
    inside = e[np.abs(phi) < 3 * a_phi] > 0
    assert np.count_nonzero(np.diff(inside.astype(int)) != 0) == 2


def test_symmetric_when_damping_skew_and_slip_vanish():
    p = TireParameters(zeta=0.0, unitire_skew=0.0)
    r = simulate(p, OperatingCondition(3800.0, P210, V40, 0.0, 0.002))
    e = r.strain
    mirrored = np.roll(e[::-1], 1)  # phi_k -> -phi_k on the grid starting at -pi
    assert_allclose(e, mirrored, atol=1e-9 * np.abs(e).max())


@pytest.mark.parametrize("contact", ["prescribed", "conforming"])
def test_damping_makes_trace_asymmetric(contact):
    """Zero damping: a symmetric trace. Damping (Sec. 4.2 of the paper): the leading compressive peak
    grows and the trailing one shrinks, the more the larger zeta; with the pressure prescribed the
    tensile lobe lags towards the trailing edge, while the conforming contact's pressure shifts
    forward (rolling resistance) and the lobe with it (docs/physics.md, Sec. 5.4)."""
    def trace(zeta):
        r = simulate(TireParameters(zeta=zeta, unitire_skew=0.0, contact=contact),
                     OperatingCondition(3800.0, P210, V40, 0.0))
        near = np.abs(r.phi) < 1.0
        t = np.clip(r.strain[near], 0, None)
        return np.sum(r.phi[near] * t) / np.sum(t), peaks(r.phi, r.strain)

    (c0, p0), (c1, p1), (c2, p2) = trace(0.0), trace(0.04), trace(0.08)
    # Symmetric to the shear fixed point's convergence (its tolerance is 1e-5 of the bristle
    # deflection; the peaks agree to about 1e-9, the last digits vary with the CPU), five orders
    # of magnitude below what zeta = 0.04 does to them (2e-2).
    assert abs(c0) < 1e-9 and p0[1] == pytest.approx(p0[2], rel=1e-7)
    assert p2[1] < p1[1] < p0[1] and p2[2] > p1[2] > p0[2]  # |lead| grows, |trail| shrinks
    if contact == "prescribed":
        assert 0 < c1 < c2
    else:
        assert c2 < c1 < 0


def test_undamped_trace_independent_of_speed():
    p = TireParameters(zeta=0.0)
    a = simulate_batch(p, 3800.0, P210, np.array([1.0, 10.0, 40.0]), 0.02, 0.003)
    assert_allclose(a.strain[1:], np.broadcast_to(a.strain[0], (2, a.strain.shape[1])),
                    atol=1e-12 * np.abs(a.strain).max())


def test_prescribed_contact_length_and_deflection_in_passenger_tyre_range():
    """The de Hoogh contact, 205/55R16 at 3-4.6 kN, 2.1 bar: 2a ~ 110-160 mm, deflection ~ 10-20 mm;
    both grow with load (the conforming contact's lengths: test_physics_conforming.py)."""
    loads = np.arange(3000.0, 4601.0, 400.0)
    r = simulate_batch(PRESCRIBED, loads, P210, V40, 0.01, 0.0)
    length_mm, defl_mm = 2e3 * r.contact_half_length_m, 1e3 * r.deflection_m
    assert np.all((length_mm > 100) & (length_mm < 170))
    assert np.all((defl_mm > 8) & (defl_mm < 22))
    assert np.all(np.diff(length_mm) > 0) and np.all(np.diff(defl_mm) > 0)
    higher_p = simulate_batch(PRESCRIBED, 3800.0, np.array([1.9e5, 2.3e5]), V40, 0.01, 0.0)
    assert higher_p.deflection_m[1] < higher_p.deflection_m[0]


def test_contact_fixed_point_is_consistent():
    """The solved a satisfies a = R0 (q_ra2 rho/R0 + q_ra1 sqrt(rho/R0)) with rho the deflection."""
    p = PRESCRIBED.replace(zeta=0.0)
    r = simulate(p, OperatingCondition(4000.0, P210, 0.0, 0.0, 0.0))
    R0 = p.outer_radius_new
    rho = r.deflection_m
    a = R0 * (p.q_ra2 * rho / R0 + p.q_ra1 * np.sqrt(rho / R0))
    assert r.contact_half_length_m == pytest.approx(a, rel=2e-3)


def test_prescribed_contact_half_length_is_used():
    r = simulate_batch(PRESCRIBED, 3800.0, P210, V40, 0.0, 0.0, contact_half_length_m=np.array([0.05, 0.07]))
    assert_allclose(r.contact_half_length_m, [0.05, 0.07])
    assert not np.allclose(r.strain[0], r.strain[1])
    with pytest.raises(ValueError, match="conforming"):  # the conforming contact finds its own length
        simulate_batch(TireParameters(), 3800.0, P210, V40, 0.0, 0.0, contact_half_length_m=0.05)


def test_paper_brush_wear_has_no_effect_without_longitudinal_stress_but_does_with_slip():
    """The paper's brush: wear acts through q_beta = l tau (Eq. 57) alone, so at zero slip with a
    prescribed contact it changes the trace only through Omega = V / R0 (about 1 microstrain)."""
    a = simulate_batch(PAPER_EXACT, 3800.0, P210, V40, 0.0, np.array([0.0, 0.006]), contact_half_length_m=0.06)
    assert_allclose(a.strain[0], a.strain[1], atol=1e-3 * np.abs(a.strain).max())
    b = simulate_batch(PAPER_EXACT, 3800.0, P210, V40, 0.02, np.array([0.0, 0.006]), contact_half_length_m=0.06)
    assert np.abs(b.strain[0] - b.strain[1]).max() > 0.01 * np.abs(b.strain).max()


def test_kinematic_shear_makes_wear_visible_at_free_rolling():
    """The bristle lever l enters the tip speed (docs/physics.md, Sec. 6): with the contact length
    prescribed, 6 mm of wear changes the free-rolling trace by tens of microstrain, not 1."""
    r = simulate_batch(PRESCRIBED, 3800.0, P210, V40, 0.0, np.array([0.0, 0.006]), contact_half_length_m=0.06)
    assert np.abs(r.strain[0] - r.strain[1]).max() > 30e-6
    # free rolling at zero wheel torque: F_x = -F_z Delta / H with Delta = skew a (Sec. 6.5)
    H = PRESCRIBED.outer_radius_new - np.array([0.0, 0.006]) - r.deflection_m
    assert_allclose(r.Fx_N, -3800.0 * PRESCRIBED.unitire_skew * 0.06 / H, rtol=2e-3)


def test_paper_brush_wear_trend_under_driving_matches_paper():
    """Sec. 5 (Fig. 13) with the paper's model: tensile and both compressive peaks shrink as the
    tread wears (driving at kappa = 0.02)."""
    r = simulate_batch(PAPER_EXACT, 3800.0, P210, V40, 0.02, np.arange(7) * 1e-3)
    pk = np.array([peaks(r.phi, e) for e in r.strain])
    assert np.all(np.diff(pk[:, 0]) < 0)  # tensile peak decreases
    assert np.all(np.diff(np.abs(pk[:, 1])) < 0)  # leading compressive magnitude decreases
    assert np.all(np.diff(np.abs(pk[:, 2])) < 0)  # trailing compressive magnitude decreases


def test_wear_trend_under_driving_default_model():
    """Fig. 13 with the default model at kappa = 0.02 (docs/physics.md, Sec. 10): the trailing
    compressive peak shrinks with wear and the trailing-minus-leading strain grows (Nishiyama, as
    the paper); the tensile and the leading compressive peak grow: the worn tread, stiffer in
    compression, conforms less and the belt lies flatter on a shorter contact (Sec. 5.4)."""
    r = simulate_batch(TireParameters(), 3800.0, P210, V40, 0.02, np.arange(7) * 1e-3)
    pk = np.array([peaks(r.phi, e) for e in r.strain])
    assert np.all(np.diff(np.abs(pk[:, 2])) < 0)
    assert np.all(np.diff(pk[:, 2] - pk[:, 1]) > 0)
    assert np.all(np.diff(pk[:, 0]) > 0) and np.all(np.diff(np.abs(pk[:, 1])) > 0)
    assert np.all(np.diff(r.contact_half_length_m) < 0)


def test_paper_brush_longitudinal_force_sign_and_slip_stiffness():
    r = simulate_batch(PAPER_EXACT, 3800.0, P210, V40, np.array([-0.002, 0.002, 0.5]), 0.0)
    a = r.contact_half_length_m[1]
    assert r.Fx_N[0] < 0 < r.Fx_N[1]
    assert r.Fx_N[1] == pytest.approx(2 * TireParameters().k_x * a**2 * 0.002, rel=2e-2)
    assert r.Fx_N[2] == pytest.approx(0.8 * 3800.0, rel=2e-2)
    assert r.sliding_fraction[2] > 0.95
    assert_allclose(r.rolling_radius_m, TireParameters().outer_radius_new)  # Omega = V / R0


@pytest.mark.parametrize("contact", ["prescribed", "conforming"])
def test_kinematic_longitudinal_force_sign_slip_stiffness_and_full_sliding(contact):
    """Slip relative to R_e: at free rolling only the rolling resistance (F_x < 0, below 2 % of F_z),
    the sign of kappa, a slip stiffness near the brush value 2 k_x a^2 of the solved contact
    (docs/physics.md, Sec. 6.5) and full sliding."""
    p = TireParameters(contact=contact)
    r = simulate_batch(p, 3800.0, P210, V40, np.array([-1e-4, 0.0, 1e-4, 0.5, 0.002]), 0.0)
    assert r.Fx_N[0] < r.Fx_N[1] < r.Fx_N[2] and -0.02 * 3800.0 < r.Fx_N[1] < 0 < r.Fx_N[4]
    stiffness = (r.Fx_N[2] - r.Fx_N[0]) / 2e-4
    assert stiffness == pytest.approx(2 * p.k_x * r.contact_half_length_m[1] ** 2, rel=0.15)
    assert r.Fx_N[3] == pytest.approx(0.8 * 3800.0, rel=2e-2)
    assert r.sliding_fraction[3] > 0.9


def test_batch_equals_single_and_per_trace_parameters_broadcast():
    p = TireParameters()
    loads = np.array([3000.0, 4200.0, 5000.0])
    mu = np.array([0.6, 0.9, 1.1])
    batch = simulate_batch(p, loads, P210, V40, 0.05, 0.002, mu_s=mu, mu_d=0.8 * mu, zeta=0.03)
    for i in range(3):
        single = simulate(p.replace(mu_s=mu[i], mu_d=0.8 * mu[i], zeta=0.03),
                          dict(load_N=loads[i], pressure_Pa=P210, speed_mps=V40, slip_ratio=0.05, wear_m=0.002))
        # Equal up to the contact fixed point's tolerance (1e-8 m on a).
        assert_allclose(batch.strain[i], single.strain, rtol=0, atol=1e-6 * np.abs(single.strain).max())
        assert batch.Fx_N[i] == pytest.approx(single.Fx_N, rel=1e-6)


def test_load_grid_converged():
    p = TireParameters()
    a = simulate_batch(p, 3800.0, P210, V40, 0.03, 0.003)
    b = simulate_batch(p, 3800.0, P210, V40, 0.03, 0.003, load_grid=8192)
    assert np.abs(a.strain - b.strain).max() < 5e-3 * np.abs(b.strain).max()


def test_modes_converge_for_paper_case():
    a = simulate_batch(PRESCRIBED, 3800.0, P210, V40, 0.01, 0.0, contact_half_length_m=0.062)
    b = simulate_batch(PRESCRIBED.replace(n_modes=120), 3800.0, P210, V40, 0.01, 0.0, contact_half_length_m=0.062)
    pa, pb = np.array(peaks(a.phi, a.strain[0])), np.array(peaks(b.phi, b.strain[0]))
    assert_allclose(pa, pb, rtol=0.03)
    a = simulate_batch(TireParameters(), 3800.0, P210, V40, 0.01, 0.0)
    b = simulate_batch(TireParameters(n_modes=120), 3800.0, P210, V40, 0.01, 0.0)
    pa, pb = np.array(peaks(a.phi, a.strain[0])), np.array(peaks(b.phi, b.strain[0]))
    assert_allclose(pa, pb, rtol=0.03)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(load_N=-100.0), "load_N"),
        (dict(load_N=0.0), "load_N"),
        (dict(load_N=np.nan), "load_N"),
        (dict(pressure_Pa=0.0), "pressure_Pa"),
        (dict(speed_mps=-1.0), "speed_mps"),
        (dict(speed_mps=np.inf), "speed_mps"),
        (dict(slip_ratio=1.0), "slip_ratio"),
        (dict(slip_ratio=-1.2), "slip_ratio"),
        (dict(wear_m=-0.001), "wear_m"),
        (dict(wear_m=0.01076), "wear_m"),
        (dict(wear_m=np.array([0.0, 0.02])), "wear_m"),
        (dict(load_N=np.ones(3), wear_m=np.zeros(4)), "broadcast"),
        (dict(n_angles=64), "n_angles"),
        (dict(mu_s=np.array([1.0, -1.0])), "mu_s"),
        (dict(zeta=2.0), "zeta"),
        (dict(unitire_skew=0.29), "unitire_skew"),
        (dict(bogus=1.0), "bogus"),
        (dict(contact_half_length_m=0.5), "contact_half_length_m"),
        (dict(load_N=60000.0), "load_N"),
        (dict(unitire_n=0.8), "unitire_n"),
        (dict(footprint_centre_ratio=3.0), "footprint_centre_ratio"),
        (dict(speed_mps=np.array([10.0, 200.0])), r"speed_mps must lie in \[0, 15\d\.\d\) m/s \(the ring's critical"),
        (dict(load_N=True), "load_N must be a number, got a boolean"),
        (dict(load_N="3800"), "load_N must be a real number"),
        (dict(load_N=3800.0 + 1j), "load_N must be a real number"),  # not cut to its real part
        (dict(speed_mps=np.array([10.0 + 0j])), "speed_mps must be a real number"),
        (dict(wear_m=None), "wear_m must be a real number"),
        (dict(load_N=np.array([])), r"at least one trace.*\['load_N'\]"),
        (dict(threads=0), r"threads must be an integer >= 1 or None"),
        (dict(threads=2.0), "threads"),
        (dict(threads=True), "threads"),
        (dict(load_N=np.array([3000.0, 60000.0])), r"load_N too high for pressure_Pa.*=60000, pressure_Pa=210000"),
    ],
)
def test_simulate_batch_rejects_bad_input(kwargs, match):
    args = dict(load_N=3800.0, pressure_Pa=P210, speed_mps=V40, slip_ratio=0.0, wear_m=0.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate_batch(TireParameters(), **args)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("R", -0.3, "R"), ("h", 0.0, "h"), ("E", np.nan, "E"), ("k_w", -1.0, "k_w"),
        ("zeta", -0.1, "zeta"), ("mu_d", 1.5, "mu_d"), ("n_modes", 1, "n_modes"),
        ("n_modes", 60.0, "n_modes"), ("unitire_lambda", -1.0, "unitire_lambda"),
        ("unitire_skew", 0.28, "unitire_skew"), ("y", 0.05, "y"), ("h", 0.1, "h"),
        ("footprint", "round", "footprint"), ("tread_shear", "viscous", "tread_shear"),
        ("unitire_n", 0.7, "unitire_n"), ("unitire_skew", 0.21, "unitire_skew"),
        ("footprint_centre_ratio", 0.2, "footprint_centre_ratio"),
        ("zeta", True, "zeta must be a finite number"), ("n_modes", True, "n_modes"),
    ],
)
def test_tire_parameters_validation(field, value, match):
    with pytest.raises(ValueError, match=match):
        TireParameters(**{field: value})


def test_tire_parameters_take_numpy_scalars_as_plain_numbers():
    p = TireParameters(zeta=np.float32(0.05), n_modes=np.int64(40), k_x=np.float64(9e6))
    assert type(p.zeta) is float and type(p.n_modes) is int and p == TireParameters(
        zeta=float(np.float32(0.05)), n_modes=40, k_x=9e6)
    from physics import tire_from_config

    with pytest.raises(ValueError, match="tire must be a mapping"):
        tire_from_config(None)


def test_simulate_rejects_bad_condition():
    with pytest.raises(ValueError, match="condition"):
        simulate(TireParameters(), {"load_N": 3800.0})
    with pytest.raises(ValueError, match="one operating point"):  # not the first of many, silently
        simulate(TireParameters(), OperatingCondition([3800.0, 3000.0], P210, V40, 0.0, 0.0))


def test_below_the_critical_speed_the_ring_rolls():
    """Eq. 47's k_1 = k_v + k_w - 2 rho A Omega^2: the speed bound is the first in-plane mode's."""
    P = TireParameters()
    v_crit = np.sqrt((P.k_v + P.k_w) / (2 * P.rho * P.b * P.h)) * P.R
    r = simulate_batch(P, 3800.0, P210, 0.98 * v_crit, 0.0, 0.0, n_angles=256)
    assert np.all(np.isfinite(r.strain)) and P.R < r.rolling_radius_m[0] < P.R + P.h / 2 + P.l


def test_a_prescribed_contact_spans_enough_load_grid_steps():
    """A contact of a few grid steps integrates to the wrong load (2.6 % off at 4 steps, 33 % at one):
    refused below 8 steps, with the load_grid that would allow it."""
    step = 2 * np.pi / 2048 * PAPER_EXACT.R
    with pytest.raises(ValueError, match="contact_half_length_m must be >= 8 load-grid steps"):
        simulate_batch(PAPER_EXACT, 3800.0, P210, V40, 0.0, 0.0, contact_half_length_m=4 * step)
    simulate_batch(PAPER_EXACT, 3800.0, P210, V40, 0.0, 0.0, contact_half_length_m=4 * step, load_grid=4096)


def test_a_trace_does_not_depend_on_the_other_traces_of_the_call():
    """Each trace's start grid, vertical Newton steps, D(Omega) refreshes and stick/slip retries are
    its own: a trace solved alone equals the same trace among others (default model, given slip
    and demanded F_x). The pair is a large slip on a nearly worn tread next to a loaded car's wheel:
    with the block's common start window the first trace's fixed point wandered and the call
    raised, while each converged alone."""
    P = TireParameters()
    rng = np.random.default_rng(11)
    n = 120
    c = dict(load_N=rng.uniform(1500, 7000, n), pressure_Pa=rng.uniform(1.7e5, 3.2e5, n),
             speed_mps=rng.uniform(1, 45, n), wear_m=rng.uniform(0, 0.006, n))
    slip = rng.uniform(-0.15, 0.15, n)
    force = 0.5 * P.mu_d * c["load_N"] * np.sign(slip)
    pick = [0, 7, 42, 99]
    for solve, extra in ((simulate_batch, {"slip_ratio": slip}), (simulate_batch_at_force, {"Fx_N": force})):
        kw = {**c, **extra}
        many = solve(P, n_angles=256, **kw)
        for i in pick:
            one = solve(P, n_angles=256, **{k: v[i] for k, v in kw.items()})
            assert np.max(np.abs(one.strain[0] - many.strain[i])) < 1e-10
            assert abs(one.Fx_N[0] - many.Fx_N[i]) < 1e-4
            assert abs(one.rolling_radius_m[0] - many.rolling_radius_m[i]) < 1e-9
    pair = dict(load_N=[4964.21, 7514.85], pressure_Pa=[175810.0, 345266.0], speed_mps=[11.4759, 16.5413],
                slip_ratio=[0.216199, 0.283795], wear_m=[0.00945337, 0.00337219])
    both = simulate_batch(P, n_angles=256, **pair)
    for i in range(2):
        one = simulate_batch(P, n_angles=256, **{k: v[i] for k, v in pair.items()})
        assert np.max(np.abs(one.strain[0] - both.strain[i])) < 1e-10


def test_a_per_trace_ring_radius_with_the_conforming_contact():
    """R per trace: the conforming contact's grid is one ring's, so each ring radius gets its own
    blocks; every trace equals the call with that tyre (and footprint_profile takes an R too)."""
    P = TireParameters()
    R = np.array([0.3023, 0.31, 0.3023, 0.295])
    load = np.array([3800.0, 3800.0, 5000.0, 2500.0])
    mixed = simulate_batch(P, load, P210, V40, 0.02, 0.001, n_angles=256, R=R)
    for i in range(R.size):
        alone = simulate_batch(P.replace(R=R[i]), load[i], P210, V40, 0.02, 0.001, n_angles=256)
        assert np.max(np.abs(mixed.strain[i] - alone.strain[0])) < 1e-12
        assert mixed.Fx_N[i] == pytest.approx(alone.Fx_N[0], abs=1e-6)
    assert len({round(f, 3) for f in mixed.Fx_N[:2]}) == 2  # the ring radius acts
    profile = physics_footprint(P, R=0.31)
    assert profile.contact_half_length_m == pytest.approx(
        physics_footprint(P.replace(R=0.31)).contact_half_length_m, rel=1e-12)


def physics_footprint(params, **per_trace):
    from physics import footprint_profile

    return footprint_profile(params, 3800.0, P210, V40, 0.0, 0.0, **per_trace)


def test_a_tyre_at_the_legal_wear_limit_braking_hard_converges():
    """1.6 mm of tread left: the tread layer is 6.7 times stiffer than new and the fixed point of
    this braking wheel two-cycles on the solver's path (physics.fixedpoint.DAMPING_STEPS = () raises);
    half steps, after 30 steps that no longer contract, converge it at full static friction."""
    P = TireParameters()
    r = simulate_batch(P, 6759.47, 1.873066e5, 25.26095, -0.09562, P.l - 1.6e-3, n_angles=128)
    assert r.static_friction_used[0] == P.mu_s and -P.mu_d * 6759.47 < r.Fx_N[0] < 0


def test_a_tread_worn_below_the_legal_limit_converges_at_full_static_friction():
    """1.5 and 1.0 mm of tread left (the tread layer 7-11 times stiffer than new), heavy loads:
    half steps still two-cycle here; quarter steps converge them at full static friction (with
    half steps only, the first lowered mu_s to 0.98 and the second raised RuntimeError)."""
    P = TireParameters()
    for load, pressure, speed, kappa, left in ((5812.4, 1.94038e5, 37.2196, -0.049943, 1.5e-3),
                                               (5917.55, 2.42518e5, 17.9271, -0.145478, 1.0e-3)):
        r = simulate_batch(P, load, pressure, speed, kappa, P.l - left, n_angles=128)
        assert r.static_friction_used[0] == P.mu_s and -P.mu_d * load < r.Fx_N[0] < 0
        assert np.isfinite(r.strain).all()


def test_a_tread_worn_to_half_a_millimetre_converges_on_the_branch_of_small_slip():
    """0.5 mm of tread left (the layer 21 times stiffer than new), 5.7 kN: the first pass converges at
    slip ratio 0.002, while at 0.005 and 0.01 one contact Newton step per ring solution overshoots and
    the trace cycles (RuntimeError before the retries took more). The retried traces converge at full
    static friction on the same branch: F_x grows linearly with the slip ratio there (almost no
    sliding), with one slip stiffness across the first-pass and the retried traces."""
    P = TireParameters()
    kappa = np.array([0.002, 0.005, 0.01])
    Fx = []
    for k in kappa:  # one trace per call: each is solved (and retried) on its own
        r = simulate_batch(P, 5720.0, 2.2e5, 7.6, k, P.l - 0.5e-3, n_angles=128)
        assert r.static_friction_used[0] == P.mu_s and r.sliding_fraction[0] < 0.01
        Fx.append(r.Fx_N[0])
    slopes = np.diff(Fx) / np.diff(kappa)  # [N per unit slip]
    assert slopes.min() > 0 and abs(slopes[1] / slopes[0] - 1) < 0.02, slopes


def test_a_bald_tread_that_does_not_converge_raises_runtime_error_not_a_bad_input_error():
    """0.05 mm of tread left, 6.4 kN, 31 m/s: a valid input whose fixed point does not converge. Its
    free-rolling iterate diverged past the ring's critical speed and the D refresh raised ValueError
    ("omega_rad_s is above the ring's critical speed"), the error of a bad input; now the iterate
    keeps its D and the trace fails as a non-convergence."""
    P = TireParameters()
    with pytest.raises(RuntimeError, match=r"\(free rolling\).*did not converge"):
        simulate_batch(P, 6433.21, 2.027636e5, 30.98576, -0.0118211, P.l - 0.05e-3, n_angles=128)


def test_blocks_solved_side_by_side_on_threads_give_the_same_bits():
    """``threads`` only sets how many of a call's blocks are solved at once: the traces, forces and
    diagnostics are bit-identical to one thread (given slip and demanded F_x), a failing block
    raises its own error, and by default a caller that limits BLAS to one thread gets one. Per-trace
    ring radii make one block per radius, so a few traces give several blocks."""
    from threadpoolctl import threadpool_limits

    from physics.threads import block_threads

    P = TireParameters()
    rng = np.random.default_rng(5)
    n = 30
    c = dict(load_N=rng.uniform(2000, 6500, n), pressure_Pa=rng.uniform(1.8e5, 2.6e5, n),
             speed_mps=rng.uniform(3, 40, n), wear_m=rng.uniform(0, 0.006, n), R=rng.choice([0.295, 0.3023, 0.31], n))
    slip = rng.uniform(-0.1, 0.1, n)
    for solve, extra in ((simulate_batch, {"slip_ratio": slip}), (simulate_batch_at_force, {"Fx_N": 2000 * slip})):
        one, three = (solve(P, n_angles=256, threads=t, **c, **extra) for t in (1, 3))
        for field in ("strain", "Fx_N", "rolling_radius_m", "contact_half_length_m", "static_friction_used"):
            assert np.array_equal(getattr(one, field), getattr(three, field)), field
    bald = dict(load_N=[3800.0, 6433.21], pressure_Pa=[P210, 2.027636e5], speed_mps=[V40, 30.98576],
                slip_ratio=[0.0, -0.0118211], wear_m=[0.0, P.l - 0.05e-3], R=[0.31, 0.3023])
    with pytest.raises(RuntimeError, match=r"\(free rolling\).*did not converge"):
        simulate_batch(P, n_angles=128, threads=2, **bald)
    with threadpool_limits(limits=1, user_api="blas"):
        assert block_threads(None) == 1
    with threadpool_limits(limits=2, user_api="blas"):
        assert block_threads(None) == 2


def test_calls_from_several_user_threads_at_once_share_one_blas_limit():
    """Calls that overlap in time share one BLAS limit: a call that begins while another holds it
    keeps it in force when it ends, and threads=None reads the caller's count meanwhile (not the
    limit's one). Four real calls at once from four user threads agree with their serial solves
    (to rounding: a limit set from a thread other than the main one does not reach OpenBLAS, whose
    products then split over its threads) and leave the count as it was."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import threadpool_limits

    from physics.threads import _blas_threads, blas_on_one_thread, block_threads

    with threadpool_limits(limits=2, user_api="blas"):
        seen = {}

        def overlapping():
            with blas_on_one_thread():
                seen["none"] = block_threads(None)

        with blas_on_one_thread():
            helper = threading.Thread(target=overlapping)
            helper.start()
            helper.join(10)
            seen["after_helper"] = _blas_threads()
        assert seen == {"none": 2, "after_helper": 1} and _blas_threads() == 2

        P = TireParameters()
        rng = np.random.default_rng(8)
        calls = [dict(load_N=rng.uniform(2000, 6500, 60), pressure_Pa=2.2e5, speed_mps=rng.uniform(3, 40, 60),
                      slip_ratio=rng.uniform(-0.08, 0.08, 60), wear_m=0.002, R=rng.choice([0.295, 0.3023, 0.31], 60))
                 for _ in range(4)]
        alone = [simulate_batch(P, n_angles=128, **c) for c in calls]
        with ThreadPoolExecutor(4) as pool:
            together = list(pool.map(lambda c: simulate_batch(P, n_angles=128, **c), calls))
        assert block_threads(None) == 2
    for a, b in zip(alone, together):
        assert np.max(np.abs(a.strain - b.strain)) < 1e-12 and np.max(np.abs(a.Fx_N - b.Fx_N)) < 1e-6


def test_side_by_side_jobs_fail_in_job_order_and_drop_the_jobs_not_started():
    """The first failing job in job order raises, as on one thread, even when a later one fails
    first; after a failure the jobs not yet started are dropped at once (waiting for the earlier
    jobs first, the free thread went on through jobs 2-5 while job 0 ran)."""
    import time

    from physics.threads import solve_side_by_side

    started = []

    def solve(job):
        started.append(job)
        if job == 1:
            raise ValueError("job 1")
        time.sleep(1.0 if job == 0 else 0.2)

    with pytest.raises(ValueError, match="job 1"):
        solve_side_by_side(solve, list(range(8)), threads=2)
    assert max(started) <= 3, started

    def solve_two(job):
        if job == 0:
            time.sleep(0.2)
            raise KeyError("job 0")
        if job == 1:
            raise ValueError("job 1")

    with pytest.raises(KeyError, match="job 0"):
        solve_side_by_side(solve_two, list(range(4)), threads=2)


def test_a_call_from_an_atexit_hook_runs_its_blocks_without_threads():
    """During interpreter shutdown no thread can start; a call from an atexit hook still solves."""
    import subprocess
    import sys

    code = ("import atexit, numpy as np\n"
            "from physics import TireParameters, simulate_batch\n"
            "def last():\n"
            "    r = simulate_batch(TireParameters(), 3800.0, 2.1e5, 11.0, 0.01, 0.0, n_angles=128, threads=2,\n"
            "                       R=np.array([0.295, 0.31]))\n"
            "    print('solved', r.strain.shape)\n"
            "atexit.register(last)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "solved (2, 128)" in out.stdout, out.stderr[-2000:]


def test_a_spurious_rolling_state_of_an_overloaded_worn_tyre_is_a_failed_solve():
    """1.0 and 1.75 mm of tread left (of 10.76) at 10-12 kN on 110-130 kPa: valid inputs with no steady
    rolling state found. One free-rolling fixed point settled at R_e = 0.4 mm, the other's mu = 1 / R_e
    diverged (R_e < 0) while its shear residual sat at the rounding floor, which kept it; either then
    put Omega = V / R_e past the critical speed, and simulate_batch raised ValueError about
    omega_rad_s, which is not an input. Now both fail as non-convergences (which stage gives up can
    change with the machine's rounding on such a path)."""
    P = TireParameters()
    for load, pressure, speed, kappa, wear in ((10324.7, 1.277317e5, 46.04, -0.02276, 9.744e-3),
                                               (11611.0, 1.09773e5, 57.7, 0.038, 9.01e-3)):
        with pytest.raises(RuntimeError, match=rf"^ring-brush fixed point .*load_N={load:g}"):
            simulate_batch(P, load, pressure, speed, kappa, wear, n_angles=128)


def test_a_rolling_radius_off_the_tyre_or_past_the_critical_speed_is_refused_by_check_rolling():
    """check_rolling passes R_e = 0.97 R0 below the critical speed, and names the first trace of
    the others: R_e < 0, R_e = 0.4 mm, R_e = 2 R0 and a wheel at 1.01 times the critical speed."""
    from types import SimpleNamespace

    from physics.fixedpoint import check_rolling
    from physics.ring import dynamic_stiffness_of_speed

    P = TireParameters()
    p = {f: getattr(P, f) for f in ("rho", "b", "h", "E", "R", "k_v", "k_w", "zeta")}
    R0, V = P.R + 0.5 * P.h + P.l, 20.0
    omega_crit = np.sqrt((P.k_v + P.k_w) / (2 * P.rho * P.b * P.h))  # n = 1 of Eq. 47
    n = np.arange(P.n_modes + 1)
    rows = lambda k: SimpleNamespace(R0=np.full(k, R0), D_of=dynamic_stiffness_of_speed(p, 2.2e5, n),
                                     Fz=np.arange(1.0, k + 1) * 1000, V=np.full(k, V), kappa=np.zeros(k))
    good = 1 / (0.97 * R0)
    check_rolling(rows(1), np.array([good]), np.array([V * good]), "free rolling")
    for mu, omega in ((-1 / R0, V * good), (1 / 4e-4, V * good), (1 / (2 * R0), V * good),
                      (good, 1.01 * omega_crit)):
        with pytest.raises(RuntimeError, match=r"^ring-brush fixed point \(free rolling\): 1 trace\(s\) reached "
                                               r"no steady rolling .*load_N=2000,"):
            check_rolling(rows(2), np.array([good, mu]), np.array([V * good, omega]), "free rolling")
