"""scripts/wear_information.py: the per-trace wear information follows the longitudinal stress."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("wear_information", ROOT / "scripts" / "wear_information.py")
wi = importlib.util.module_from_spec(spec)
spec.loader.exec_module(wi)


def test_wear_is_unreadable_near_free_rolling_and_readable_under_slip():
    near_zero, _ = wi.wear_bound(0.0005)
    driving, _ = wi.wear_bound(0.03)
    braking, _ = wi.wear_bound(-0.05)
    assert near_zero > 5 * driving and near_zero > 5 * braking
    assert near_zero > 0.5  # mm: a free-rolling trace says little about the tread


def test_nuisances_and_noise_cost_information():
    full, _ = wi.wear_bound(0.01)
    clean, _ = wi.wear_bound(0.01, nuisances=False)
    quiet, _ = wi.wear_bound(0.01, noise_ue=0.5, gain_pct=0, offset_ue=0, drift_ue=0, jitter_deg=0, nuisances=False)
    assert full > clean > quiet > 0


def test_script_writes_figure_and_table(tmp_path):
    subprocess.run([sys.executable, str(ROOT / "scripts" / "wear_information.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    assert (tmp_path / "wear_information.png").stat().st_size > 10_000
    assert "default data" in (tmp_path / "wear_information.json").read_text()
