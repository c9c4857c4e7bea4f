"""Eq. 60: zeroth-order frequencies and the identification of k_w, k_v from them."""

import math

import pytest

from physics import TireParameters, identify_foundation_stiffness, zeroth_order_frequencies


@pytest.mark.parametrize("k_w, k_v, p0", [(9.5e5, 2.1e5, 2.1e5), (4.0e5, 6.0e5, 1.8e5), (2.0e6, 1.0e5, 2.6e5)])
def test_round_trip(k_w, k_v, p0):
    truth = TireParameters(k_w=k_w, k_v=k_v)
    w01, w02 = zeroth_order_frequencies(truth, p0)
    start = TireParameters(k_w=1.0, k_v=1.0)  # what is being identified is unknown
    found = identify_foundation_stiffness(start, p0, w01, w02)
    assert found.k_w == pytest.approx(k_w, rel=1e-12)
    assert found.k_v == pytest.approx(k_v, rel=1e-12)


def test_frequencies_follow_eq60_by_hand():
    p = TireParameters()
    rhoA = p.rho * p.b * p.h
    w01, w02 = zeroth_order_frequencies(p, 2.1e5)
    assert w01 == pytest.approx(math.sqrt((p.E * p.b * p.h / p.R**2 + 2.1e5 * p.b / p.R + p.k_w) / rhoA))
    assert w02 == pytest.approx(math.sqrt(p.k_v * (p.I_r + 2 * math.pi * rhoA * p.R**3) / (p.I_r * rhoA)))
    # Pressure stiffens the breathing mode only.
    hi = zeroth_order_frequencies(p, 3.0e5)
    assert hi[0] > w01 and hi[1] == pytest.approx(w02)


@pytest.mark.parametrize("args, match", [((2.1e5, 10.0, 300.0), "omega01"), ((2.1e5, 2000.0, -1.0), "omega02"),
                                         ((-1.0, 2000.0, 300.0), "pressure_Pa")])
def test_identification_errors(args, match):
    with pytest.raises(ValueError, match=match):
        identify_foundation_stiffness(TireParameters(), *args)
