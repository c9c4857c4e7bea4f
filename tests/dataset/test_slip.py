"""Slip inversion: the found slip ratio reproduces the demanded F_x (learn/dataset/slip.py)."""

import numpy as np
import pytest

from learn.dataset.slip import FORCE_SHARE, KAPPA_NODES, SlipTable, solve, solve_demands, tabulate
from physics import PAPER_205_55R16, simulate_batch, simulate_batch_at_force

TIRE = PAPER_205_55R16
GROUPS = {"pressure_Pa": np.array([210e3, 250e3, 280e3]), "speed_mps": np.array([8.0, 20.0, 33.0]),
          "wear_m": np.array([0.0, 3e-3, 6e-3]), "mu_d": np.array([0.7, 0.8, 0.9]),
          "k_x": TIRE.k_x * np.array([0.9, 1.0, 1.1])}


def _traces(n=600, seed=0):
    rng = np.random.default_rng(seed)
    group = rng.integers(0, 3, n)
    load = rng.uniform(3000, 5000, n)
    mu = rng.uniform(0.5, 1.1, n)
    target = rng.uniform(-0.6, 0.6, n) * mu * GROUPS["mu_d"][group] * load  # most within reach
    return group, load, mu, target


def _physics(group, load, mu, kappa, n_angles=256):
    return simulate_batch(TIRE, load, GROUPS["pressure_Pa"][group], GROUPS["speed_mps"][group], kappa,
                          GROUPS["wear_m"][group], n_angles=n_angles, mu_s=mu,
                          mu_d=mu * GROUPS["mu_d"][group], k_x=GROUPS["k_x"][group])


@pytest.fixture(scope="module")
def table():
    return tabulate(TIRE, GROUPS, np.full(3, 2900.0), np.full(3, 5100.0))


def test_inverted_slip_reproduces_the_demand_checked_by_a_direct_simulation(table):
    group, load, mu, target = _traces()
    calls = []

    def evaluate(rows, kappa):
        calls.append(len(rows))
        return _physics(group[rows], load[rows], mu[rows], kappa).Fx_N

    out = solve(table, group, load, mu, target, evaluate, tolerance_N=0.5)
    ok = ~out["saturated"]
    assert ok.mean() > 0.95
    direct = _physics(group, load, mu, out["slip_ratio"], n_angles=1024).Fx_N  # independent call
    assert np.max(np.abs(direct - target)[ok]) <= 0.5
    np.testing.assert_allclose(out["Fx_N"], direct, rtol=0, atol=1e-6)
    assert calls[0] == len(target) and sum(calls) < 2.2 * len(target)  # Newton: few re-simulations
    assert np.all(np.sign(out["slip_ratio"][ok & (np.abs(target) > 50)]) == np.sign(target[ok & (np.abs(target) > 50)]))


def test_demands_within_reach_take_one_force_solve_and_the_others_the_table():
    group, load, mu, target = _traces(n=240, seed=3)
    mu_d = mu * GROUPS["mu_d"][group]
    hard = np.arange(240) % 6 == 0  # hard braking and traction: 0.85-1.2 of full sliding
    sign = np.where(np.arange(hard.sum()) % 2, 1, -1)
    target[hard] = sign * np.linspace(0.85, 1.2, hard.sum()) * mu_d[hard] * load[hard]
    forced, evaluated, tables = [], [], []

    def evaluate(rows, kappa):
        evaluated.append(rows)
        return _physics(group[rows], load[rows], mu[rows], kappa).Fx_N

    def at_force(rows, fx):
        forced.append(rows)
        g = group[rows]
        r = simulate_batch_at_force(TIRE, load[rows], GROUPS["pressure_Pa"][g], GROUPS["speed_mps"][g], fx,
                                    GROUPS["wear_m"][g], n_angles=256, mu_s=mu[rows], mu_d=mu_d[rows],
                                    k_x=GROUPS["k_x"][g])
        return r.slip_ratio, r.Fx_N

    def table_of(groups):
        tables.append(groups)
        return tabulate(TIRE, {k: v[groups] for k, v in GROUPS.items()}, np.full(groups.size, 2900.0),
                        np.full(groups.size, 5100.0))

    out = solve_demands(group, load, mu, mu_d, target, evaluate, at_force, table_of, tolerance_N=0.5)
    easy = np.abs(target) < FORCE_SHARE * mu_d * load
    assert easy.sum() == 200 and len(forced) == 1
    np.testing.assert_array_equal(forced[0], np.flatnonzero(easy))
    assert not np.isin(np.concatenate(evaluated), np.flatnonzero(easy)).any()  # every force solve was kept
    np.testing.assert_array_equal(tables[0], np.unique(group[~easy]))
    np.testing.assert_array_equal(out["evaluations"][easy], 1)
    ok = ~out["saturated"]
    assert ok[easy].all() and out["saturated"][~easy].any()  # some demands beyond the peak
    direct = _physics(group, load, mu, out["slip_ratio"], n_angles=1024).Fx_N  # independent call
    assert np.max(np.abs(direct - target)[ok]) <= 0.5
    np.testing.assert_allclose(out["Fx_N"], direct, rtol=0, atol=0.05)


def test_table_alone_is_close(table):
    group, load, mu, target = _traces(seed=1)
    inv = table.invert(group, load, mu, target)
    err = _physics(group, load, mu, inv["kappa"]).Fx_N - target
    # the starting guess, before Newton (4.2 N with the conforming contact)
    assert np.median(np.abs(err[~inv["saturated"]])) < 5.0


def test_demand_beyond_friction_saturates_at_the_curve_extreme(table):
    group, load = np.array([0, 1, 2, 1]), np.full(4, 4000.0)
    mu = np.array([0.6, 0.9, 1.0, 0.9])
    target = np.array([1.2, -1.1, 1.05, 0.1]) * mu * load  # beyond mu F_z (three), reachable (one)
    evaluate = lambda rows, k: _physics(group[rows], load[rows], mu[rows], k).Fx_N  # noqa: E731
    out = solve(table, group, load, mu, target, evaluate)
    np.testing.assert_array_equal(out["saturated"], [True, True, True, False])
    sat = out["saturated"]
    assert np.all(np.abs(out["Fx_N"][sat]) < np.abs(target[sat]))
    assert np.all(np.sign(out["Fx_N"][sat]) == np.sign(target[sat]))
    peak = np.abs(out["slip_ratio"][sat]) / mu[sat]
    assert np.all(peak > 0.1) and np.all(peak <= KAPPA_NODES[-1] + 1e-12)
    assert abs(out["Fx_N"][3] - target[3]) <= 1.0


def test_any_monotone_curve_with_offset_at_zero_slip():
    """A synthetic F_x(kappa) with F_x(0) != 0 and small downward steps, as a discretised brush has."""
    def fx(load, mu, kappa):
        x = kappa / mu
        smooth = mu * load * 0.8 * np.tanh(18.0 * x / 0.8) + 0.01 * load  # 1 % offset at kappa = 0
        return smooth + 2.0 * np.mod(x * 2500.0, 1.0)                  # drops of 2 N (sliding onset)

    loads = np.array([[3000.0, 4000.0, 5000.0]])
    f = fx(loads[0][:, None], 1.0, KAPPA_NODES[None, :])[None] / loads[:, :, None]
    table = SlipTable(loads, f)
    rng = np.random.default_rng(3)
    n = 400
    group, load, mu = np.zeros(n, dtype=int), rng.uniform(3000, 5000, n), rng.uniform(0.4, 1.2, n)
    target = rng.uniform(-0.7, 0.7, n) * mu * load
    target[:5] = 0.0  # zero demand needs a negative slip here
    out = solve(table, group, load, mu, target, lambda rows, k: fx(load[rows], mu[rows], k), tolerance_N=0.3)
    assert not out["saturated"].any()
    assert np.max(np.abs(fx(load, mu, out["slip_ratio"]) - target)) <= 0.3
    assert np.all(out["slip_ratio"][:5] < 0)


@pytest.mark.parametrize("failure", ["raises", "misses"])
def test_a_force_solve_that_fails_or_misses_falls_back_to_the_table(failure):
    """A force solve that raises (no fixed point) or misses the tolerance leaves its traces to the
    general path, which still meets every demand; only the drives of those traces get tables."""
    def fx(load, mu, kappa):
        return mu * load * 0.8 * np.tanh(18.0 * (kappa / mu) / 0.8)

    loads = np.array([[3000.0, 4000.0, 5000.0]] * 2)
    f = fx(loads[:, :, None], 1.0, KAPPA_NODES[None, None, :]) / loads[:, :, None]
    rng = np.random.default_rng(4)
    n = 60
    group, load, mu = np.arange(n) % 2, rng.uniform(3000, 5000, n), rng.uniform(0.5, 1.1, n)
    target = rng.uniform(-0.5, 0.5, n) * mu * load
    tables = []

    def at_force(rows, demand):
        if failure == "raises":
            raise RuntimeError("ring-brush fixed point: 1 trace(s) did not converge")
        kappa = 0.8 * mu[rows] * np.arctanh(demand / (0.8 * mu[rows] * load[rows])) / 18.0
        kappa[group[rows] == 1] *= 1.5  # drive 1's solve lands elsewhere
        return kappa, fx(load[rows], mu[rows], kappa)

    def table_of(groups):
        tables.append(groups)
        return SlipTable(loads[groups], f[groups])

    out = solve_demands(group, load, mu, mu * 0.9, target, lambda rows, k: fx(load[rows], mu[rows], k), at_force,
                        table_of, tolerance_N=0.3)
    assert np.max(np.abs(fx(load, mu, out["slip_ratio"]) - target)) <= 0.3 and not out["saturated"].any()
    assert len(tables) == 1
    if failure == "raises":  # every trace: the failed call, then at least one general-path simulation
        np.testing.assert_array_equal(tables[0], [0, 1])
        assert np.all(out["evaluations"] >= 2)
    else:  # drive 0's solves were kept; drive 1's that missed by more than 0.3 N were redone
        np.testing.assert_array_equal(tables[0], [1])
        assert np.all(out["evaluations"][group == 0] == 1)
        kappa = 0.8 * mu * np.arctanh(target / (0.8 * mu * load)) / 18.0 * 1.5
        missed = (group == 1) & (np.abs(fx(load, mu, kappa) - target) > 0.3)
        assert missed.sum() > 20 and np.all(out["evaluations"][missed] >= 2)
