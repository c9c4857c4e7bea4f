"""scripts/reproduce_paper.py end to end, and the study helpers."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from physics import TireParameters, simulate_batch
from physics.studies import case_trends, trace_peaks, trend_direction

ROOT = Path(__file__).resolve().parents[2]
CASE_KEYS = {"load_N", "pressure_kPa", "speed_kmh", "wear_mm", "slip_ratio", "tensile_peak_ue",
             "leading_compressive_peak_ue", "trailing_compressive_peak_ue", "contact_length_mm",
             "deflection_mm"}


def test_reproduce_paper_writes_figures_and_summary(tmp_path):
    out = tmp_path / "paper"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_paper.py"), f"out_dir={out}",
                    "trend_slip_ratios=[-0.02,0.02]"], check=True, cwd=tmp_path, capture_output=True)
    for name in ("fig11.png", "fig12.png", "fig13.png"):
        assert (out / name).stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    assert [len(summary[k]) for k in ("fig11", "fig12", "fig13")] == [5, 3, 7]
    for case in summary["fig11"] + summary["fig12"] + summary["fig13"]:
        assert CASE_KEYS <= set(case)
        assert case["speed_kmh"] == 40.0
        assert case["tensile_peak_ue"] > 0 > case["leading_compressive_peak_ue"]
        assert case["trailing_compressive_peak_ue"] < 0
        assert 100 < case["contact_length_mm"] < 170 and 8 < case["deflection_mm"] < 22
    assert [c["load_N"] for c in summary["fig11"]] == [3000, 3400, 3800, 4200, 4600]
    assert [c["pressure_kPa"] for c in summary["fig12"]] == [190, 210, 230]
    assert [c["wear_mm"] for c in summary["fig13"]] == [0, 1, 2, 3, 4, 5, 6]
    # The compressive peaks grow with load at every slip sign (Sec. 4.2, both holds).
    assert summary["trends"]["fig11"]["leading_compressive"]["holds_at_slip_ratio"] == [-0.02, 0.02]


def test_reproduce_paper_rejects_bad_tyre_override(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_paper.py"), f"out_dir={tmp_path}",
                        "+tire.zeta=-1"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0 and "zeta" in r.stderr
    assert not (tmp_path / "summary.json").exists()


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


def test_compressive_peaks_grow_with_load():
    r = simulate_batch(TireParameters(), np.arange(3000.0, 4601.0, 400.0), 2.1e5, 40 / 3.6, 0.02, 0.0)
    pk = trace_peaks(r.phi, r.strain)
    cases = [{"tensile_peak_ue": t, "leading_compressive_peak_ue": lo, "trailing_compressive_peak_ue": tr}
             for t, lo, tr in zip(pk["tensile"], pk["leading_compressive"], pk["trailing_compressive"])]
    t = case_trends(cases)
    assert t["leading_compressive"] == t["trailing_compressive"] == "increases"
