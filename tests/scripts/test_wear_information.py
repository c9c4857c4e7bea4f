"""scripts/wear_information.py: the per-trace wear information and its grid convergence."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

from physics import PAPER_EXACT

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("wear_information", ROOT / "scripts" / "wear_information.py")
wi = importlib.util.module_from_spec(spec)
spec.loader.exec_module(wi)


def test_paper_brush_cannot_read_wear_near_free_rolling():
    """Slip-only brush: wear acts through l * tau alone, which vanishes at free rolling."""
    near_zero, _ = wi.wear_bound(0.0005, params=PAPER_EXACT, load_grid=8192)
    driving, _ = wi.wear_bound(0.03, params=PAPER_EXACT, load_grid=8192)
    assert near_zero > 5 * driving and near_zero > 0.5


def test_kinematic_shear_makes_free_rolling_traces_readable():
    """The bristle lever shapes the free-rolling shear: the bound at free rolling is a fraction
    of the paper brush's, and of the order of the one under slip."""
    free, _ = wi.wear_bound(0.0)
    paper_free, _ = wi.wear_bound(0.0005, params=PAPER_EXACT, load_grid=8192)
    braking, _ = wi.wear_bound(-0.05)
    assert free < 0.6 and free < paper_free / 3
    assert braking < free


def test_bound_is_grid_converged_across_the_stick_slip_transition():
    """At kappa = -0.05 the finite differences cross the adhesion/sliding transition; the
    kinematic brush puts it between grid points, so a 16x finer load grid changes the bound by a
    few percent, on the simulation's default grid too; the paper's brush (transition on grid
    points) is not converged: its bound moves by more than twice that tolerance."""
    fine, _ = wi.wear_bound(-0.05, load_grid=32768)
    for grid in (2048, wi.LOAD_GRID):
        coarse, _ = wi.wear_bound(-0.05, load_grid=grid)
        assert abs(coarse - fine) < 0.05 * fine
    paper = [wi.wear_bound(-0.05, params=PAPER_EXACT, load_grid=g)[0] for g in (2048, 32768)]
    assert abs(paper[0] - paper[1]) > 0.1 * paper[1]


def test_nuisances_and_noise_cost_information():
    full, _ = wi.wear_bound(0.01)
    clean, _ = wi.wear_bound(0.01, nuisances=False)
    quiet, _ = wi.wear_bound(0.01, noise_ue=0.5, gain_pct=0, offset_ue=0, drift_ue=0, jitter_deg=0, nuisances=False)
    assert full > clean > quiet > 0


def test_script_writes_figure_and_table(tmp_path):
    subprocess.run([sys.executable, str(ROOT / "scripts" / "wear_information.py"), "--out", str(tmp_path),
                    "--grid-check", "8192"], check=True, capture_output=True)
    assert (tmp_path / "wear_information.png").stat().st_size > 10_000
    table = json.loads((tmp_path / "wear_information.json").read_text())
    assert "default data" in table["wear_std_mm"] and 0.0 in table["slip_ratio"]
    # Near kappa = +0.003 the conforming contact's bound still moves with the grid (docs/physics.md, Sec. 11).
    assert table["grid_check"]["max_rel_diff"] < 0.25


def test_the_bound_follows_the_sensor_trigger():
    """The default data reference every trace at its passage: the jitter is taken out (the bound does not
    depend on it); at the contact centre it is a nuisance, and without it the pulse's absolute angle
    (the passage's offset from the centre, which the footprint sets) carries wear information."""
    assert wi.SENSOR["trigger"] == "passage"
    passage = [wi.wear_bound(0.01, jitter_deg=j)[0] for j in (0.0, 0.2, 2.0)]
    contact = [wi.wear_bound(0.01, jitter_deg=j, trigger="contact")[0] for j in (0.0, 0.2, 2.0)]
    assert passage[0] == passage[1] == passage[2]
    assert contact[0] < contact[1] < contact[2]
    assert contact[0] < passage[0] < contact[2]
