"""Drive-level evaluation: one tread-depth estimate per drive, on tyres at held-out wear levels.

:func:`evaluate_drives` takes a drive dataset (``scripts/generate.py --config-name
generate_drives``) and a trained per-trace CNN with a Gaussian-NLL head, and

1. predicts every revolution (mean and standard deviation);
2. fits the fusion's calibration (:class:`learn.models.drive.DriveFusion`) on drives of tyres
   at *training* wear levels, split by tyre into calibration and drive-model training halves;
3. trains the learned pooling (:class:`learn.models.drive.DriveSetNet`) on random sub-drives of
   the other training-level tyres;
4. evaluates both on tyres at the held-out levels (interpolation, extrapolation), for the drive
   prefixes of 60, 300, 600 and 1800 s: RMSE per drive [mm], 90 % interval coverage, and the
   drive-level Cramér-Rao bound (:mod:`learn.dataset.information`; median over ``bound_drives``
   drives of the set at the default duration) with the efficiency RMSE / bound.

No drive of a held-out wear level reaches calibration, training or model selection.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from ..dataset.information import dataset_drive_bound
from ..models.artifacts import predict_cnn
from ..models.drive import DriveFusion, DriveSetNet
from .splits import wear_levels_mm

__all__ = ["DURATIONS_S", "drive_metrics", "evaluate_drives", "train_drive_set", "run_drive_evaluation",
           "evaluate_robustness"]

#: Drive prefixes evaluated [s].
DURATIONS_S = (60, 300, 600, 1800)


def drive_metrics(per_drive: pd.DataFrame) -> dict:
    """RMSE [mm], bias [mm], 90 % coverage and mean interval width [mm] of per-drive estimates."""
    err = per_drive["tread_depth_mm"] - per_drive["true_tread_depth_mm"]
    inside = (per_drive["true_tread_depth_mm"] >= per_drive["tread_depth_lo_mm"]) & \
             (per_drive["true_tread_depth_mm"] <= per_drive["tread_depth_hi_mm"])
    return {"n_drives": int(len(per_drive)), "tread_depth_rmse_mm": float(np.sqrt(np.mean(err**2))),
            "tread_depth_bias_mm": float(err.mean()), "coverage_90": float(inside.mean()),
            "interval_width_90_mm": float((per_drive["tread_depth_hi_mm"] - per_drive["tread_depth_lo_mm"]).mean())}


def _prefix(labels: pd.DataFrame, rows: np.ndarray, duration_s: float) -> np.ndarray:
    """Rows of ``rows`` within the first ``duration_s`` of their drive."""
    t = labels["time_s"].to_numpy()[rows]
    start = pd.Series(t).groupby(labels["drive_id"].to_numpy()[rows]).transform("min").to_numpy()
    return rows[t - start < duration_s]


def _embed(net, ds, rows, batch: int = 2048) -> np.ndarray:
    lab = ds.labels
    out = []
    with torch.no_grad():
        for s in range(0, len(rows), batch):
            b = rows[s:s + batch]
            out.append(net.embed(torch.from_numpy(np.asarray(ds.strain[b], np.float32)),
                                 torch.from_numpy(lab["pressure_kPa"].to_numpy(np.float32)[b]),
                                 torch.from_numpy(lab["speed_kmh"].to_numpy(np.float32)[b])).numpy())
    return np.concatenate(out) if out else np.empty((0, net.fuse2.out_features), np.float32)


def train_drive_set(embed: np.ndarray, truth: np.ndarray, drive_ids: np.ndarray, *, seed: int,
                    steps: int = 1500, batch_drives: int = 16, max_traces: int = 600,
                    hidden: int = 64, lr: float = 2e-3) -> DriveSetNet:
    """Fit a :class:`DriveSetNet` with a Gaussian NLL on random sub-drives (length 10..max_traces)."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    groups = [np.flatnonzero(drive_ids == d) for d in np.unique(drive_ids)]
    net = DriveSetNet(embed.shape[1], hidden, float(truth.mean()), float(truth.std() + 1e-6))
    net.embed_mean.copy_(torch.from_numpy(embed.mean(0)))
    net.embed_std.copy_(torch.from_numpy(embed.std(0) + 1e-6))
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    E = torch.from_numpy(embed.astype(np.float32))
    for _ in range(steps):
        pick = rng.integers(len(groups), size=batch_drives)
        n = int(rng.integers(10, max_traces + 1))
        idx = np.stack([rng.choice(groups[g], n, replace=len(groups[g]) < n) for g in pick])
        y = (torch.from_numpy(truth[idx[:, 0]].astype(np.float32)) - net.target_mean) / net.target_std
        mu, log_var = net(E[idx])
        loss = 0.5 * (log_var + (mu - y) ** 2 * torch.exp(-log_var)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return net.eval()


def _learned_per_drive(pool: DriveSetNet, embed, rows, labels) -> pd.DataFrame:
    drive = labels["drive_id"].to_numpy()[rows]
    out = []
    with torch.no_grad():
        for d in np.unique(drive):
            sel = drive == d
            m, s = pool.predict_mm(torch.from_numpy(embed[sel].astype(np.float32)).unsqueeze(0))
            out.append((d, float(m[0]), float(s[0]), int(sel.sum())))
    frame = pd.DataFrame(out, columns=["drive_id", "tread_depth_mm", "tread_depth_std_mm", "n_traces"])
    z = 1.6448536269514722
    frame["tread_depth_lo_mm"] = frame["tread_depth_mm"] - z * frame["tread_depth_std_mm"]
    frame["tread_depth_hi_mm"] = frame["tread_depth_mm"] + z * frame["tread_depth_std_mm"]
    return frame


def evaluate_drives(ds, net, heldout_levels_mm: dict, train_levels_mm, *, duration_s: float = 600,
                    seed: int = 0, drive_set_steps: int = 1500, bound_drives: int = 5) -> dict:
    """The ``drives`` section of the report (see module doc) plus the fitted estimators.

    Returns ``{"report": {...}, "fusion": DriveFusion, "drive_set": DriveSetNet, "per_drive": frame}``.
    """
    if not net.gaussian_nll:
        raise ValueError("drive fusion needs a CNN with the Gaussian-NLL head (model=cnn_nll)")
    lab = ds.labels
    levels = wear_levels_mm(lab["wear_mm"].to_numpy())
    tyre = lab["tyre_id"].to_numpy()
    train_rows = np.flatnonzero(np.isin(levels, np.round(np.asarray(train_levels_mm, float), 3)))
    train_tyres = np.unique(tyre[train_rows])
    rng = np.random.default_rng(seed)
    calib_tyres = rng.choice(train_tyres, len(train_tyres) // 2, replace=False)
    calib_rows = train_rows[np.isin(tyre[train_rows], calib_tyres)]
    set_rows = train_rows[~np.isin(tyre[train_rows], calib_tyres)]
    truth = lab["tread_depth_mm"].to_numpy()
    drive = lab["drive_id"].to_numpy()

    rows_all = np.sort(np.concatenate([calib_rows, set_rows, *[
        np.flatnonzero(np.isin(levels, np.round(np.asarray(v, float), 3))) for v in heldout_levels_mm.values()]]))
    mean, std = predict_cnn(net, ds, rows_all, progress=False)
    pos = {r: i for i, r in enumerate(rows_all)}

    def per_trace(rows):
        ix = np.array([pos[r] for r in rows], dtype=np.int64)
        return mean[ix, 0], std[ix, 0]

    calib = _prefix(lab, calib_rows, duration_s)
    fusion = DriveFusion().fit(*per_trace(calib), truth[calib], drive[calib])
    set_prefix = _prefix(lab, set_rows, max(DURATIONS_S))
    emb_set = _embed(net, ds, set_prefix)
    pool = train_drive_set(emb_set, truth[set_prefix], drive[set_prefix], seed=seed, steps=drive_set_steps)

    report, frames = {"duration_s": duration_s}, []
    for set_name, lv in heldout_levels_mm.items():
        rows = np.flatnonzero(np.isin(levels, np.round(np.asarray(lv, float), 3)))
        by_duration, by_model = {}, {}
        for d in DURATIONS_S:
            sub = _prefix(lab, rows, d)
            est = {"fusion": fusion.predict(*per_trace(sub), drive[sub]),
                   "learned": _learned_per_drive(pool, _embed(net, ds, sub), sub, lab)}
            for name, frame in est.items():
                frame["true_tread_depth_mm"] = pd.Series(truth[sub]).groupby(drive[sub]).first().loc[
                    frame["drive_id"]].to_numpy()
                frame["model"], frame["set"], frame["duration_s"] = name, set_name, d
                frames.append(frame)
                by_model.setdefault(name, {})[str(d)] = drive_metrics(frame)
            by_duration[str(d)] = by_model["fusion"][str(d)]["tread_depth_rmse_mm"]
        key = str(int(duration_s))
        full = _prefix(lab, rows, duration_s)
        chosen = rng.permutation(np.unique(drive[full]))[:bound_drives]
        bound = float(np.median([dataset_drive_bound(ds, full[drive[full] == d]) for d in chosen]))
        report[set_name] = {**by_model["fusion"][key], "by_duration_s": by_duration, "bound_mm": bound,
                            "efficiency": by_model["fusion"][key]["tread_depth_rmse_mm"] / bound,
                            "by_model": {m: v[key]["tread_depth_rmse_mm"] for m, v in by_model.items()},
                            "by_model_duration_s": {m: {k: x["tread_depth_rmse_mm"] for k, x in v.items()}
                                                    for m, v in by_model.items()},
                            "coverage_by_model": {m: v[key]["coverage_90"] for m, v in by_model.items()}}
    report["fusion"] = fusion.as_dict()
    return {"report": report, "fusion": fusion, "drive_set": pool,
            "per_drive": pd.concat(frames, ignore_index=True)}


def evaluate_robustness(ds, net, fusion: DriveFusion, heldout_levels_mm: dict, duration_s: float) -> dict:
    """Fusion metrics on drives of tyres outside the training spread (held-out levels only)."""
    lab = ds.labels
    levels = wear_levels_mm(lab["wear_mm"].to_numpy())
    held = sorted({float(x) for v in heldout_levels_mm.values() for x in v})
    rows = _prefix(lab, np.flatnonzero(np.isin(levels, np.round(held, 3))), duration_s)
    if len(rows) == 0:
        raise ValueError(f"{ds.path} has no drive at the held-out levels {held} mm")
    mean, std = predict_cnn(net, ds, rows, progress=False)
    drive = lab["drive_id"].to_numpy()[rows]
    per = fusion.predict(mean[:, 0], std[:, 0], drive)
    per["true_tread_depth_mm"] = pd.Series(lab["tread_depth_mm"].to_numpy()[rows]).groupby(drive).first().loc[
        per["drive_id"]].to_numpy()
    m = drive_metrics(per)
    return {k: m[k] for k in ("n_drives", "tread_depth_rmse_mm", "coverage_90", "tread_depth_bias_mm",
                              "interval_width_90_mm")} | {"dataset": str(ds.path)}


def run_drive_evaluation(dcfg, model_files: dict, report: dict, out_dir, *, seed: int = 0) -> dict:
    """The drive step of ``scripts/evaluate.py``: evaluate, save the estimators, plot.

    ``dcfg`` is the ``drives`` config section (``path``, ``model``, ``duration_s``,
    ``drive_set_steps``, ``robustness_path``: drives of tyres outside the training spread);
    ``model_files`` maps model names to their saved files. Writes
    ``drive/fusion.json``, ``drive/drive_set.pt``, ``drive/per_drive.parquet`` and the figures
    ``drive_rmse_vs_duration.png`` / ``drive_calibration.png`` into ``out_dir``; returns the
    report's ``drives`` section.
    """
    from pathlib import Path

    from ..dataset.reader import open_dataset
    from ..io import atomic_write, write_json
    from ..models.artifacts import load_cnn
    from .plots import drive_calibration_plot, drive_duration_plot

    if dcfg.model not in model_files or not str(model_files[dcfg.model]).endswith(".pt"):
        raise ValueError(f"drives.model={dcfg.model!r} must be a CNN among the evaluated runs "
                         f"{sorted(model_files)} (train it with model=cnn_nll)")
    ds = open_dataset(dcfg.path)
    if "drive_id" not in ds.labels.columns:
        raise ValueError(f"drives.path={dcfg.path!r} is not a drive dataset (no drive_id labels); "
                         "make one with scripts/generate.py --config-name generate_drives")
    res = evaluate_drives(ds, load_cnn(model_files[dcfg.model]), report["heldout"], report["train_levels_mm"],
                          duration_s=float(dcfg.duration_s), seed=seed, drive_set_steps=int(dcfg.drive_set_steps))
    out = Path(out_dir) / "drive"
    write_json(out / "fusion.json", {**res["fusion"].as_dict(), "cnn": str(Path(model_files[dcfg.model]).resolve()),
                                     "dataset": str(Path(dcfg.path).resolve())})
    pool = res["drive_set"]
    with atomic_write(out / "drive_set.pt") as tmp:
        torch.save({"n_embed": pool.embed_mean.numel(), "hidden": pool.score.in_features,
                    "state_dict": pool.state_dict()}, tmp)
    with atomic_write(out / "per_drive.parquet") as tmp:
        res["per_drive"].to_parquet(tmp, index=False)
    section = {**res["report"], "dataset": str(Path(dcfg.path).resolve()), "model": dcfg.model}
    if dcfg.get("robustness_path"):
        section["robustness"] = evaluate_robustness(open_dataset(dcfg.robustness_path),
                                                    load_cnn(model_files[dcfg.model]), res["fusion"],
                                                    report["heldout"], float(dcfg.duration_s))
    drive_duration_plot(section, Path(out_dir) / "drive_rmse_vs_duration.png")
    per = res["per_drive"]
    drive_calibration_plot(per[per["duration_s"] == int(dcfg.duration_s)], Path(out_dir) / "drive_calibration.png")
    return section
