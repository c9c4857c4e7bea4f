"""``treadwear-paper``: recompute the paper's Figs. 11-13 and check its stated trends.

    treadwear-paper out_dir=runs/paper [tire=paper_exact] [slip_ratio=0.02]
    python scripts/reproduce_paper.py out_dir=runs/paper         # the same

Wang et al., Sensors 2025, 25, 2490 (doi:10.3390/s25082490). Writes to ``out_dir``:
fig11.png, fig12.png, fig13.png at the condition ``slip_ratio`` (> 0 driving), the same figures at free
rolling (fig11_free_rolling.png, ...), and summary.json:
{"fig11": [case, ...], "fig12": [...], "fig13": [...] (at slip_ratio),
 "free_rolling": {"fig11": [...], "fig12": [...], "fig13": [...]}, "trends": {...}}
(cases and trends from ``physics.studies``; every case carries ``Fx_N`` and ``rolling_radius_mm``).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from physics import tire_from_config
from physics.studies import PAPER_TRENDS, STUDY_VARIABLE, case_trends, run_study

from ..cli import hydra_app
from ..config import ConfigError, integer, number

COMMAND = "treadwear-paper"

TITLES = {
    "fig11": "Fig. 11: load 3000-4600 N, 210 kPa",
    "fig12": "Fig. 12: pressure 190-230 kPa, 3400 N",
    "fig13": "Fig. 13: wear 0-6 mm, 210 kPa, 3800 N",
}
UNITS = {"load_N": "N", "pressure_kPa": "kPa", "wear_mm": "mm"}


def study_inputs(cfg: DictConfig, name: str, slip_ratio: float) -> dict:
    s = cfg[name]
    return dict(load_N=s.load_N, pressure_kPa=s.pressure_kPa, wear_mm=s.wear_mm,
                speed_kmh=cfg.speed_kmh, slip_ratio=slip_ratio, n_angles=cfg.n_angles)


def plot_study(path: Path, name: str, result, cases, variable: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_full, ax_zoom) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [1, 1.3]})
    deg = np.degrees(result.phi)
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(cases)))
    for e, case, col in zip(result.strain, cases, colors):
        label = f"{case[variable]:g} {UNITS[variable]}"
        ax_full.plot(deg, 1e6 * e, color=col, label=label)
        ax_zoom.plot(deg, 1e6 * e, color=col, label=label)
    for ax in (ax_full, ax_zoom):
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("angle from contact centre [deg] (leading edge < 0)")
        ax.grid(alpha=0.3)
    ax_full.set_ylabel("liner circumferential strain [µε]")
    ax_zoom.set_xlim(-35, 35)
    ax_zoom.legend(fontsize=8)
    slip = cases[0]["slip_ratio"]
    condition = "free rolling" if slip == 0 else f"slip ratio {slip:+g}"
    fig.suptitle(f"{TITLES[name]}, {cases[0]['speed_kmh']:g} km/h, {condition}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_json_atomic(path: Path, obj) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(obj, f, indent=2)
    os.replace(tmp, path)


def check_config(cfg: DictConfig):
    """Every value of conf/reproduce_paper.yaml checked before any work (:class:`ConfigError`
    naming the key); returns the tyre's :class:`physics.TireParameters`."""
    plain = OmegaConf.to_container(cfg, resolve=True)
    number(plain["speed_kmh"], "speed_kmh", 0, 400, low_open=True)
    number(plain["slip_ratio"], "slip_ratio", -1, 1, low_open=True, high_open=True)  # the physics' range
    integer(plain["n_angles"], "n_angles", 64, 1 << 16)
    for i, s in enumerate(plain["trend_slip_ratios"]):
        number(s, f"trend_slip_ratios[{i}]", -1, 1, low_open=True, high_open=True)
    for name in ("fig11", "fig12", "fig13"):
        for key, low in (("load_N", 0.0), ("pressure_kPa", 0.0), ("wear_mm", 0.0)):
            values = plain[name][key]
            for v in values if isinstance(values, list) else [values]:
                number(v, f"{name}.{key}", low, low_open=key != "wear_mm")
    try:  # the physics raises ValueError naming the input and its valid range
        params = tire_from_config(plain["tire"])
    except ValueError as exc:
        raise ConfigError(f"tire: {exc}") from exc
    for name in ("fig11", "fig12", "fig13"):  # each study once: its inputs (wear within the tread ...)
        try:
            run_study(params, **study_inputs(cfg, name, cfg.slip_ratio))
        except ValueError as exc:
            raise ConfigError(f"{name}: {exc}") from exc
    return params


def reproduce(cfg: DictConfig) -> dict:
    """Run the three studies; write the figures and summary.json; return the summary."""
    params = check_config(cfg)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict = {"free_rolling": {}}
    for slip, where, suffix in ((cfg.slip_ratio, summary, ""), (0.0, summary["free_rolling"], "_free_rolling")):
        for name in ("fig11", "fig12", "fig13"):
            result, cases = run_study(params, **study_inputs(cfg, name, slip))
            where[name] = cases
            tmp = out / f".{name}{suffix}.tmp.png"
            plot_study(tmp, name, result, cases, STUDY_VARIABLE[name])
            os.replace(tmp, out / f"{name}{suffix}.png")
    trend_slips = sorted({float(s) for s in cfg.trend_slip_ratios} | {0.0, float(cfg.slip_ratio)})
    trends = {}
    for name in ("fig11", "fig12", "fig13"):
        by_slip = {}
        for slip in trend_slips:
            _, cases = run_study(params, **study_inputs(cfg, name, slip))
            by_slip[f"{slip:+g}"] = case_trends(cases)
        trends[name] = {
            feature: {
                "paper": stated,
                "model": {s: t[feature] for s, t in by_slip.items()},
                "holds_at_slip_ratio": [float(s) for s, t in by_slip.items() if t[feature] == stated],
            }
            for feature, stated in PAPER_TRENDS[name].items()
        }
    summary["trends"] = trends
    write_json_atomic(out / "summary.json", summary)
    return summary


def condition(slip_ratio: float) -> str:
    """The rolling condition of a slip ratio [-]: driving (> 0), braking (< 0) or free rolling."""
    return "driving" if slip_ratio > 0 else "braking" if slip_ratio < 0 else "free rolling"


def print_summary(summary: dict, out_dir: str) -> None:
    for name in ("fig11", "fig12", "fig13"):
        var = STUDY_VARIABLE[name]
        for cases in (summary[name], summary["free_rolling"][name]):
            print(f"\n{TITLES[name]}, {condition(cases[0]['slip_ratio'])} (slip ratio {cases[0]['slip_ratio']:+g})")
            print(f"  {var:>13} tensile[ue] leading[ue] trailing[ue] contact[mm] deflection[mm]   Fx[N]  R_e[mm]")
            for c in cases:
                print(f"  {c[var]:13g} {c['tensile_peak_ue']:11.0f} {c['leading_compressive_peak_ue']:11.0f} "
                      f"{c['trailing_compressive_peak_ue']:12.0f} {c['contact_length_mm']:11.1f} "
                      f"{c['deflection_mm']:14.2f} {c['Fx_N']:7.0f} {c['rolling_radius_mm']:8.2f}")
        for feature, t in summary["trends"][name].items():
            ok = t["holds_at_slip_ratio"]
            print(f"  paper: {feature} {t['paper']}; model holds at slip ratio {ok if ok else 'none'}")
    print(f"\nFigures and summary.json in {out_dir}")


@hydra_app("reproduce_paper", command=COMMAND, requires=("matplotlib",))
def main(cfg: DictConfig) -> None:
    summary = reproduce(cfg)
    print_summary(summary, cfg.out_dir)


if __name__ == "__main__":
    main()
