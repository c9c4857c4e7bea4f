"""Human-readable summary of a generated dataset: example figure and ``datacard.md``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import atomic_write
from .storage import shard_paths

__all__ = ["example_figure", "write_datacard", "preload", "FIGURE"]

FIGURE = "figures/examples_by_wear.png"
_REFERENCE = {"load_N": 3800.0, "pressure_kPa": 230.0, "speed_kmh": 60.0, "slip_ratio": -0.03}


def _examples(labels):
    """Per wear level, the trace nearest a reference braking point (the paper's 3800 N)."""
    cols = list(_REFERENCE)
    x = labels[cols].to_numpy(dtype=float)
    span = np.ptp(x, axis=0)
    span[span == 0] = 1.0
    ref = np.clip(np.array(list(_REFERENCE.values())), x.min(axis=0), x.max(axis=0))
    dist = (((x - ref) / span) ** 2).sum(axis=1)
    pick = labels.assign(_d=dist).sort_values("_d").groupby("wear_mm", sort=True).head(1)
    return pick.sort_values("wear_mm")


def _card_view(labels, job):
    """(labels, wear levels) as the card shows them: a layout with continuous wear (the life
    layout's ``card_view``) bins it."""
    view = getattr(job, "card_view", None)
    return view(labels) if view is not None else (labels, list(job.wear_levels_mm))


def preload() -> None:
    """Import the plotting stack of :func:`example_figure` (matplotlib, Agg) ahead of it, if present.

    A generation run calls it in a thread once fewer shards remain than it has workers, so the
    import (about 0.5 s of CPU) runs on a core that would idle, not after the shards."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot  # noqa: F401
    except ImportError:  # the data card's figure then fails with the usual message
        pass


def example_figure(out_dir: Path, labels, job) -> Path:
    """Plot one measured trace per wear level near a common operating point; return the path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    labels, levels = _card_view(labels, job)
    pick = _examples(labels)
    phi_deg = np.degrees(-np.pi + 2 * np.pi * np.arange(job.n_angles) / job.n_angles)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    for _, row in pick.iterrows():
        strain = np.load(shard_paths(out_dir, int(row["shard"]))["strain"], mmap_mode="r")
        trace = np.asarray(strain[int(row["row"])], dtype=float) * 1e6
        color = cmap(levels.index(row["wear_mm"]) / max(len(levels) - 1, 1))
        for ax in axes:
            ax.plot(phi_deg, trace, color=color, lw=0.9, label=f"{row['wear_mm']:g} mm")
    axes[0].set_title("full revolution")
    axes[1].set_xlim(-40, 40)
    axes[1].set_title("contact zone")
    for ax in axes:
        ax.set_xlabel("angle from contact centre phi [deg]")
        ax.set_ylabel("liner strain [microstrain]")
        ax.grid(alpha=0.3)
    axes[1].legend(title="wear", fontsize=7, ncol=2)
    ref = ", ".join(f"{k}~{v:g}" for k, v in _REFERENCE.items())
    fig.suptitle(f"measured traces per wear level, nearest to {ref}", fontsize=9)
    path = Path(out_dir) / FIGURE
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def write_datacard(out_dir: Path, labels, job, figure: Path, summary: dict) -> Path:
    """Write ``datacard.md`` (ranges, counts per wear level, sensor, figure); return its path."""
    card_labels = _card_view(labels, job)[0]
    bookkeeping = ["shard", "row", "trace_id", "wear_level", "tyre_id", "drive_id", "revolution", "road_section",
                   "life_phase", "drive_index"]
    numeric = labels.drop(columns=[c for c in bookkeeping if c in labels]).select_dtypes("number")
    lines = [
        f"# Data card: {Path(out_dir).resolve().name}",
        "",
        "Simulated inner-liner strain traces of a 205/55R16 intelligent tyre from the wear-aware "
        "flexible ring model (Wang et al., Sensors 2025, 25, 2490). Format and sampling plan: "
        "`docs/dataset.md`; read it with `learn.data.open_dataset(path)`.",
        "",
        *job.describe(labels),
    ]
    if summary.get("traces_per_s"):
        lines.append(f"- generation throughput of the last run: {summary['traces_per_s']:.0f} traces/s")
    lines += ["", "## Counts per wear level", "", "| wear [mm] | tread depth [mm] | traces |",
              "|---:|---:|---:|"]
    counts = card_labels.groupby(["wear_mm", "tread_depth_mm"]).size()
    lines += [f"| {w:g} | {d:g} | {c} |" for (w, d), c in counts.items()]
    regimes = labels["regime"].value_counts().reindex(labels["regime"].cat.categories)
    lines += ["", "## Slip regimes", "", "| regime | traces |", "|---|---:|"]
    lines += [f"| {r} | {c} |" for r, c in regimes.items()]
    lines += ["", "## Ranges of the label columns", "", "| column | min | max | mean |",
              "|---|---:|---:|---:|"]
    for col in numeric.columns:
        v = numeric[col]
        lines.append(f"| {col} | {v.min():.6g} | {v.max():.6g} | {v.mean():.6g} |")
    s = job.sensor
    lines += ["", "## Sensor model", "",
              f"- white noise {s.noise_ue_rms:g} ue RMS, gain error {s.gain_error_pct_rms:g} % RMS, "
              f"offset {s.offset_ue_rms:g} ue RMS, drift {s.drift_ue_rms:g} ue RMS per revolution, "
              f"trigger jitter {s.trigger_jitter_deg_rms:g} deg RMS",
              f"- trigger: {s.trigger} (phi = 0 at {s.reference})",
              f"- time-domain sampling: {f'{s.sample_rate_Hz:g} Hz' if s.sample_rate_Hz else 'off'}",
              "", "## Example traces", "",
              f"![one trace per wear level]({Path(figure).relative_to(out_dir).as_posix()})", ""]
    path = Path(out_dir) / "datacard.md"
    with atomic_write(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path
