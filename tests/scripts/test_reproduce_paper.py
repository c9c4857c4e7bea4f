"""scripts/reproduce_paper.py end to end, and the study helpers."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from physics import TireParameters, simulate_batch
from physics.studies import PAPER_TRENDS, case_trends, trace_peaks, trend_direction
from tests.helpers.apps import in_process

ROOT = Path(__file__).resolve().parents[2]
CASE_KEYS = {"load_N", "pressure_kPa", "speed_kmh", "wear_mm", "slip_ratio", "tensile_peak_ue",
             "leading_compressive_peak_ue", "trailing_compressive_peak_ue", "contact_length_mm",
             "deflection_mm", "Fx_N", "rolling_radius_mm"}


def run_script(out, *overrides, cwd):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_paper.py"), f"out_dir={out}", *overrides],
                          cwd=cwd, capture_output=True, text=True)


def test_reproduce_paper_writes_figures_and_summary(tmp_path):
    out = tmp_path / "paper"
    r = run_script(out, "trend_slip_ratios=[-0.02]", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for name in ("fig11", "fig12", "fig13"):
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}_free_rolling.png").stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    for where, slip in ((summary, 0.02), (summary["free_rolling"], 0.0)):
        assert [len(where[k]) for k in ("fig11", "fig12", "fig13")] == [5, 3, 7]
        for case in where["fig11"] + where["fig12"] + where["fig13"]:
            assert CASE_KEYS <= set(case)
            assert case["speed_kmh"] == 40.0 and case["slip_ratio"] == slip
            assert case["tensile_peak_ue"] > 0 > case["leading_compressive_peak_ue"]
            assert case["trailing_compressive_peak_ue"] < 0
            assert 70 < case["contact_length_mm"] < 120 and 8 < case["deflection_mm"] < 22  # conforming contact
            assert 302.3 < case["rolling_radius_mm"] < 316.1  # between the belt and the outer radius
            # driving; free rolling at zero wheel torque: a rolling resistance below 1 % of F_z
            assert (case["Fx_N"] > 400) if slip > 0 else (-0.01 * case["load_N"] < case["Fx_N"] < 0)
        assert [c["load_N"] for c in where["fig11"]] == [3000, 3400, 3800, 4200, 4600]
        assert [c["pressure_kPa"] for c in where["fig12"]] == [190, 210, 230]
        assert [c["wear_mm"] for c in where["fig13"]] == [0, 1, 2, 3, 4, 5, 6]
    trends = summary["trends"]
    assert set(trends) == set(PAPER_TRENDS)
    for name, features in PAPER_TRENDS.items():
        for feature, stated in features.items():
            t = trends[name][feature]
            assert t["paper"] == stated and set(t["model"]) == {"-0.02", "+0", "+0.02"}
    # Sec. 4.2: the compressive peaks grow with load and fall with pressure at every slip sign.
    assert trends["fig11"]["leading_compressive"]["holds_at_slip_ratio"] == [-0.02, 0.0, 0.02]
    assert trends["fig12"]["trailing_compressive"]["holds_at_slip_ratio"] == [-0.02, 0.0, 0.02]
    # With the conforming contact the belt lies flat on the road: the tensile peak approaches the
    # full-flattening bound y / R the longer the contact, so it grows with load and falls with
    # pressure, against the paper's statement (docs/physics.md, Sec. 10).
    assert trends["fig11"]["tensile"]["model"]["+0.02"] == "increases"
    assert trends["fig12"]["tensile"]["model"]["+0.02"] == "decreases"


def test_reproduce_paper_selects_the_paper_exact_tyre(tmp_path):
    r = run_script(tmp_path / "exact", "tire=paper_exact", "trend_slip_ratios=[]", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "exact" / "summary.json").read_text())
    # The paper's brush: Omega = V / R0 and no free-rolling shear.
    assert [c["rolling_radius_mm"] for c in summary["fig11"]] == pytest.approx([316.06] * 5)
    assert summary["trends"]["fig11"]["tensile"]["holds_at_slip_ratio"] == []


def test_reproduce_paper_rejects_bad_tyre_override(tmp_path, capsys, monkeypatch):
    r = in_process("reproduce_paper.py", f"out_dir={tmp_path}", "tire.zeta=-1", capsys=capsys,
                   monkeypatch=monkeypatch, cwd=tmp_path)
    assert r.returncode != 0 and "tire.zeta" in r.stderr
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize("override, key", [("trend_slip_ratios=[0.02,1.0]", "trend_slip_ratios[1]"),
                                           ("slip_ratio=-1", "slip_ratio")])
def test_reproduce_paper_refuses_a_slip_ratio_the_physics_refuses_before_any_figure(
        tmp_path, capsys, monkeypatch, override, key):
    """The physics takes slip ratios in (-1, 1): +-1 is refused by the config check, not after the figures."""
    r = in_process("reproduce_paper.py", f"out_dir={tmp_path / 'out'}", override, capsys=capsys,
                   monkeypatch=monkeypatch, cwd=tmp_path)
    assert r.returncode == 2 and f"{key} must lie in (-1, 1)" in r.stderr
    assert not list((tmp_path / "out").glob("*.png")) and not (tmp_path / "out" / "summary.json").exists()


def test_the_printed_condition_follows_the_slip_sign():
    from learn.apps.reproduce_paper import condition

    assert [condition(s) for s in (0.02, -0.02, 0.0)] == ["driving", "braking", "free rolling"]


def test_trace_peaks_finds_known_extrema():
    phi = np.linspace(-np.pi, np.pi, 2001)
    e = np.exp(-(phi / 0.1) ** 2) - 0.3 * np.exp(-((phi + 0.3) / 0.05) ** 2) - 0.2 * np.exp(-((phi - 0.3) / 0.05) ** 2)
    pk = trace_peaks(phi, e[None, :])
    assert pk["tensile"][0] == pytest.approx(1.0, abs=1e-3)
    assert pk["leading_compressive_phi"][0] == pytest.approx(-0.3, abs=0.01)
    assert pk["trailing_compressive_phi"][0] == pytest.approx(0.3, abs=0.01)


def test_trend_direction():
    assert trend_direction([1, 2, 3]) == "increases"
    assert trend_direction([3, 2, 1]) == "decreases"
    assert trend_direction([1, 3, 2]) == "mixed"


def test_trailing_minus_leading_is_the_signed_strain_difference():
    """Sec. 5: the trailing compressive strain shrinks with wear more than the leading one, so
    eps_trail - eps_lead (both negative) grows."""
    cases = [{"tensile_peak_ue": 1.0, "leading_compressive_peak_ue": -2000.0, "trailing_compressive_peak_ue": tr}
             for tr in (-1800.0, -1790.0, -1780.0)]
    assert case_trends(cases)["trailing_minus_leading"] == "increases"
    assert case_trends(cases)["trailing_compressive"] == "decreases"


def test_compressive_peaks_grow_with_load():
    r = simulate_batch(TireParameters(), np.arange(3000.0, 4601.0, 400.0), 2.1e5, 40 / 3.6, 0.02, 0.0)
    pk = trace_peaks(r.phi, r.strain)
    cases = [{"tensile_peak_ue": t, "leading_compressive_peak_ue": lo, "trailing_compressive_peak_ue": tr}
             for t, lo, tr in zip(pk["tensile"], pk["leading_compressive"], pk["trailing_compressive"])]
    t = case_trends(cases)
    assert t["leading_compressive"] == t["trailing_compressive"] == "increases"
