"""``treadwear-run``, the main job (`make run`): dataset -> every model -> held-out evaluation -> runs/latest.

    treadwear-run                                  # default dataset and models
    treadwear-run --models cnn ridge               # a subset
    python scripts/run_all.py ...                  # the same

Paths are relative to the working directory. The steps run the apps of :mod:`learn.apps` in
their own processes (``python -m learn.apps.<app>``), all with one job id
(``$TREADWEAR_JOB_ID``, made up here unless set) that tags every MLflow run of the job:

1. generates the default dataset with ``treadwear-generate`` unless it is already complete, and
   the drive datasets (``--config-name generate_drives fleet=passenger_205_55r16``: a fleet of
   cars, every wheel position, payloads, driving styles): ``data/drives-train`` (1,000 tyres at
   the training wear levels, one 10-minute drive each, on the vehicle classes and wheel positions
   that are not held out: fits the drive estimators), ``data/drives-heldout`` (tyres at the
   held-out levels on the whole fleet, one 30-minute drive each: the drive-level evaluation, by
   fleet group), ``data/drives-heldout-mismatch`` (held-out tyres outside the training spread),
   ``data/drives-invariance-{a,b}`` (the same held-out tyres on two other cars) and
   ``data/drives-stream`` (6 held-out tyres, one 10-minute drive each with its continuous 10 kHz
   gauge signal: the stream front end, ``drives.streams``), and the tyre lives
   ``data/life-heldout`` (``--config-name generate_life``: 24 tyres on the fleet from new to the
   limit, tracked drive by drive);
2. trains each model with ``treadwear-train model=<name>`` in its own process (so that the
   peak memory of each model is its own), run directories under ``runs/main/<stamp>/``; steps
   1-2 run two at a time on one core each (the default dataset first, alone, on both cores), the
   CNN as soon as the default dataset is complete, beside the drive datasets (one process,
   ``learn.apps.generate_sets`` with ``runs/main/<stamp>/drive_sets.json``) and then the feature
   models, longest first;
3. re-evaluates the saved models with ``treadwear-evaluate`` and writes the combined report to
   ``runs/latest/report.{json,md}`` plus ``runs/latest/runs.json`` (every run dir and model file),
   with the drive-level section (tyres at held-out wear levels, one estimate per drive) and
   the figures report.md embeds;
4. prints the summary table and where the report and the MLflow runs are.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from ..cli import EXTRAS, require
from ..io import write_json

COMMAND = "treadwear-run"
MODELS = ("cnn", "cnn_nll", "ridge", "gpr", "svr", "gbt")
#: What ``make run`` trains: one CNN, with the Gaussian-NLL head (conf/model/cnn_nll.yaml), serving
#: the per-trace headline, the exported cnn.onnx and the drive models (2-3 % above the MSE CNN's
#: held-out RMSE, docs/learning.md); ``--models cnn ...`` adds the MSE CNN for comparison.
DEFAULT_MODELS = ("cnn_nll", "ridge", "gpr", "svr", "gbt")
#: The order in which the feature models train: longest first on the default dataset (about
#: 40 / 32 / 28 / 20 s on one core here).
FEATURE_ORDER = ("gpr", "gbt", "svr", "ridge")
FLEET = "fleet=passenger_205_55r16"
#: Drives of tyres outside the training spread (model mismatch): tyre-to-tyre stiffness spread,
#: footprint shape ranges, gauge gain error and noise doubled; tyres at the held-out levels only.
MISMATCH = (FLEET, "n_drives=40", "seed=2492", "tyres.drives_per_tyre=1",
            "sampling.stiffness_variation_pct.k_w_N_m2=10", "sampling.stiffness_variation_pct.k_v_N_m2=10",
            "sampling.stiffness_variation_pct.E_Pa=10", "sampling.stiffness_variation_pct.k_x_N_m2=20",
            "sampling.unitire_n.min=1.125", "sampling.unitire_n.max=3.375", "sampling.unitire_lambda.max=0.45",
            "sensor.gain_error_pct_rms=2.0", "sensor.noise_ue_rms=10.0")


#: Fitting drives: many tyres, few revolutions each (the drive models learn across tyres), on the
#: fleet without its held-out vehicle classes and wheel positions (:func:`heldout_fleet`).
DRIVES_TRAIN = (FLEET, "n_drives=1000", "seed=2493", "tyres.drives_per_tyre=1", "drive.revolution_rate_Hz=0.15")
#: Evaluation drives: the held-out levels only, one 30-minute drive per tyre, the whole fleet.
DRIVES_HELDOUT = (FLEET, "n_drives=160", "seed=2491", "tyres.drives_per_tyre=1", "drive.duration_s=1800",
                  "drive.revolution_rate_Hz=0.4")
#: The same tyres and drives (one seed) on two cars: a light hatchback's front-left wheel with the
#: driver alone, and a loaded MPV's rear-right wheel.
INVARIANCE = (FLEET, "n_drives=40", "seed=2494", "tyres.drives_per_tyre=1", "drive.revolution_rate_Hz=0.5")
INVARIANCE_CARS = {"a": ("compact_hatchback", "front_left", 1.0), "b": ("compact_mpv", "rear_right", 0.0)}
#: Stream drives: the continuous 10 kHz gauge signal of 6 ten-minute fleet drives at the held-out levels.
DRIVES_STREAM = (FLEET, "n_drives=6", "seed=2495", "tyres.drives_per_tyre=1", "stream=true")
#: Tyre lives (conf/generate_life.yaml; their own seed: tyres never used for fitting), small enough
#: for make run: 24 tyres on the fleet (12 calibrate the tracker, 12 are scored), 6 installation
#: drives, then a 10-minute drive every 3,000-6,000 km at 0.15 revolutions per second
#: (docs/learning.md, "Tyre lives").
LIFE = (FLEET, "n_tyres=24", "seed=2496", "life.installation_drives=6", "life.drive_interval_km.min=3000",
        "life.drive_interval_km.max=6000", "drive.revolution_rate_Hz=0.15")


def wear_split() -> tuple[list[float], list[float]]:
    """(training, held-out) wear levels [mm] of the drive datasets: the drive grid of
    ``conf/generate_drives.yaml`` split by ``conf/split/wear_levels.yaml``."""
    from physics import TireParameters

    from ..config import compose, to_container
    from ..dataset import schema as _generate_schema  # noqa: F401  (registers the config schemas)
    from ..dataset.sampling import wear_levels
    from ..experiment import schema as _train_schema  # noqa: F401

    heldout = sorted({float(x) for v in compose("train").split.heldout.values() for x in v})
    grid = wear_levels(to_container(compose("generate_drives").sampling.wear_levels_mm),
                       "sampling.wear_levels_mm", TireParameters())
    return [x for x in grid if round(x, 3) not in {round(h, 3) for h in heldout}], heldout


def heldout_fleet() -> tuple[list[str], list[str], list[str]]:
    """(held-out vehicle classes, held-out wheel positions, every class of the fleet) of
    ``conf/evaluate.yaml`` and ``conf/fleet/passenger_205_55r16.yaml``."""
    from ..config import compose
    from ..dataset import schema as _generate_schema  # noqa: F401  (registers the config schemas)
    from ..experiment import schema as _train_schema  # noqa: F401

    d = compose("evaluate", ["run_dirs=[x]"]).drives
    classes = list(compose("generate_drives", [FLEET]).fleet.classes)
    return list(d.heldout_vehicle_classes or []), list(d.heldout_wheel_positions or []), classes


def _only(cls: str, wheel: str, driver_only: float, classes) -> tuple:
    """Overrides that keep one class, one wheel position and a payload share of the fleet."""
    from ..dataset.vehicle import WHEELS

    return (*(f"fleet.classes.{c}.weight=0" for c in classes if c != cls),
            *(f"fleet.wheel_positions.{w}=0" for w in WHEELS if w != wheel),
            f"fleet.payload.driver_only_fraction={driver_only:g}")


def _levels(values) -> str:
    return "sampling.wear_levels_mm.values=[" + ",".join(f"{v:g}" for v in values) + "]"


def _app(name: str) -> list[str]:
    """The command line of one app in its own process (works in a checkout and when installed)."""
    return [sys.executable, "-m", f"learn.apps.{name}"]


#: (step, wall seconds, CPU seconds of its processes) of every step run so far (the closing table).
TIMINGS: list[tuple[str, float, float]] = []
#: Steps run side by side on a 2-core machine, one core each: the generation jobs (one worker each)
#: and the models (one thread each) are mostly serial work, so two at a time keep both cores busy
#: where one job with two workers would leave one idle in its start-up, finalising and last shard,
#: and two threads of one small CNN would wait on each other whenever the other core is busy.
SLOTS = 2
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def _step(cmd: list[str], step: str | None, env: dict | None) -> int:
    shown = " ".join(cmd[2:]).replace("learn.apps.", "treadwear-") if cmd[1:2] == ["-m"] else " ".join(cmd)
    print("+", shown, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=None if env is None else {**os.environ, **env})
    _, status, usage = os.wait4(proc.pid, 0)  # the step's own CPU seconds, its workers' included
    proc.returncode = os.waitstatus_to_exitcode(status)
    TIMINGS.append((step or shown.split()[0], time.perf_counter() - t0, usage.ru_utime + usage.ru_stime))
    if proc.returncode != 0:
        print(f"step failed ({proc.returncode}): {shown}", file=sys.stderr, flush=True)
    return proc.returncode


def _run(cmd: list[str], step: str | None = None) -> None:
    if _step(cmd, step, None) != 0:
        sys.exit(f"step failed: {step or cmd[2:4]}")


def _init_store(uri: str) -> None:
    """Create the tracking store's tables once, in this process, before steps run side by side
    (two processes migrating a new sqlite file at the same moment would collide)."""
    from ..tracking import check_store

    check_store(uri, "--tracking-uri")


@dataclass(frozen=True)
class Step:
    """One step of the job: its command line, its name, extra environment, the steps it waits for
    and the slots (cores) it takes."""

    cmd: list[str]
    name: str
    env: dict | None = None
    after: tuple[str, ...] = ()
    slots: int = 1


def _run_steps(steps: list[Step]) -> None:
    """Run ``steps`` on :data:`SLOTS` slots: whenever slots are free, the listed steps whose ``after``
    steps have all ended start in list order while their ``slots`` fit (a step that does not fit
    yet holds back the ready steps listed after it). A step that waits for a failed one does not
    run; exit after all the others have ended if any failed (the results of the others stay:
    generation resumes)."""
    names = {s.name for s in steps}
    pending, running, ended, failed = list(steps), {}, set(), []
    with ThreadPoolExecutor(max_workers=SLOTS) as pool:
        while pending or running:
            for s in [s for s in pending if any(a in failed for a in s.after)]:
                pending.remove(s)
                failed.append(s.name)
            free = SLOTS - sum(s.slots for s in running.values())
            for s in [s for s in pending if all(a in ended or a not in names for a in s.after)]:
                if min(s.slots, SLOTS) > free:
                    break
                pending.remove(s)
                free -= min(s.slots, SLOTS)
                running[pool.submit(_step, s.cmd, s.name, s.env)] = s
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                s = running.pop(future)
                (ended.add if future.result() == 0 else failed.append)(s.name)
    if failed:
        sys.exit(f"steps failed: {', '.join(failed)}")


def _run_side_by_side(steps: list[tuple[list[str], str]], env: dict | None = None) -> None:
    """(command, step) pairs, :data:`SLOTS` at a time in the order listed (:func:`_run_steps`)."""
    _run_steps([Step(cmd, name, env) for cmd, name in steps])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=COMMAND, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data-dir", default="data/strain-default", help="dataset directory")
    ap.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS), choices=MODELS)
    ap.add_argument("--drives-dir", default="data/drives-heldout",
                    help="drive dataset for the drive-level evaluation ('none': skip it); the fitting "
                         "drives are <dir>/../drives-train, the mismatch drives <dir>-mismatch")
    ap.add_argument("--out", default="runs", help="root of runs/main and runs/latest")
    ap.add_argument("--tracking-uri", default=None,
                    help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)")
    ap.add_argument("--generate", nargs="*", default=[], help="extra treadwear-generate overrides")
    ap.add_argument("--train", nargs="*", default=[], help="extra treadwear-train overrides")
    args = ap.parse_args(argv)
    require(COMMAND, *EXTRAS["train"])

    from ..tracking import JOB_ID_ENV, new_job_id, tracking_uri

    uri = tracking_uri(args.tracking_uri)
    job = os.environ.setdefault(JOB_ID_ENV, new_job_id())  # inherited by every step
    data = Path(args.data_dir)
    t0 = time.perf_counter()
    base = Path(args.out) / "main" / time.strftime("%Y-%m-%d_%H-%M-%S")  # this job's run directories
    gen = f"generate {data.name}"
    # Every dataset not yet complete, then the models. The default dataset comes first, on both
    # cores (two workers: the CNN, the longest step, waits for it); the others take one worker each.
    steps = []
    if not (data / "manifest.json").exists():
        steps.append(Step([*_app("generate"), f"out_dir={data}", "progress=false", f"workers={SLOTS}",
                           f"mlflow.tracking_uri={uri}", *args.generate], gen, slots=SLOTS))
    drives = None if args.drives_dir == "none" or "cnn_nll" not in args.models else Path(args.drives_dir)
    if drives is not None:
        train_levels, heldout = wear_split()
        held_classes, held_wheels, classes = heldout_fleet()
        fit = drives.with_name("drives-train")
        mismatch = drives.with_name(drives.name + "-mismatch")
        invariance = {k: drives.with_name(f"drives-invariance-{k}") for k in INVARIANCE_CARS}
        stream = drives.with_name("drives-stream")
        not_held = (*(f"fleet.classes.{c}.weight=0" for c in held_classes),
                    *(f"fleet.wheel_positions.{w}=0" for w in held_wheels))
        jobs = [(fit, (*DRIVES_TRAIN, *not_held, _levels(train_levels))),
                (drives, (*DRIVES_HELDOUT, _levels(heldout))),
                (drives.with_name("life-heldout"), LIFE),
                (mismatch, (*MISMATCH, _levels(heldout))),
                (stream, (*DRIVES_STREAM, _levels(heldout)))]
        jobs += [(invariance[k], (*INVARIANCE, *_only(*car, classes), _levels(heldout)))
                 for k, car in INVARIANCE_CARS.items()]
        # The drive sets one after the other in one process (learn.apps.generate_sets): seven
        # processes would each pay about 5 s of start-up, as much as a small set's physics.
        sets = [["generate_life" if out.name.startswith("life") else "generate_drives",
                 [f"out_dir={out}", *overrides, "progress=false", "workers=1", f"mlflow.tracking_uri={uri}"]]
                for out, overrides in jobs if not (out / "manifest.json").exists()]
        if sets:
            write_json(base / "drive_sets.json", sets)  # (atomic_write makes the directory)
            steps.append(Step([*_app("generate_sets"), str(base / "drive_sets.json")], "generate drive sets"))
    common = [f"data.path={data}", f"logger.mlflow.tracking_uri={uri}",
              "experiment=default"]
    run_dirs = {name: base / f"train_{name}" for name in args.models}
    # Every model trains on one thread beside another step: the small CNN gains little from a
    # second thread and loses much when the other core is busy. The CNNs start as soon as the
    # dataset is complete (the longest steps); the drive datasets and the feature models share
    # the other core.
    alone = len(steps) + len(args.models) == 1
    train = [Step([*_app("train"), f"model={n}", f"hydra.run.dir={run_dirs[n]}", *common, *args.train,
                   *([] if alone else ["torch_threads=1"])], f"train {n}", None if alone else ONE_THREAD, (gen,))
             for n in args.models]
    cnns = [t for t in train if t.name.startswith("train cnn")]
    head = 2 if steps and steps[0].name == gen else 0  # the dataset and the drive sets first
    # The feature models longest first, so that the step that may end up running beside nothing is short.
    rank = {name: i for i, name in enumerate(FEATURE_ORDER)}
    features = sorted((t for t in train if t not in cnns), key=lambda t: rank.get(t.name.split()[1], len(rank)))
    steps = steps[:head] + cnns + steps[head:] + features
    if len(steps) > 1:  # the store and its experiments exist before steps write to it side by side
        _init_store(uri)
    _run_steps(steps)
    run_dirs = [str(run_dirs[n]) for n in args.models]
    _run([*_app("evaluate"), f"run_dirs=[{','.join(run_dirs)}]",
          f"latest_dir={Path(args.out) / 'latest'}", f"hydra.run.dir={base / 'evaluate'}",
          f"data.path={data}", f"logger.mlflow.tracking_uri={uri}",
          *([f"drives.path={drives}", f"drives.train_path={fit}", f"drives.robustness_path={mismatch}",
             f"drives.invariance_paths=[{invariance['a']},{invariance['b']}]", f"drives.stream_path={stream}",
             f"life.path={drives.with_name('life-heldout')}"] if drives is not None else [])], step="evaluate")
    print(f"\nmain job finished in {time.perf_counter() - t0:.0f} s; per step (wall s, CPU s of its processes):")
    for step, wall, cpu in TIMINGS:
        print(f"  {step:<36} {wall:7.1f} {cpu:7.1f}")
    print(f"summary: {Path(args.out) / 'latest' / 'report.json'} (and report.md, runs.json)")
    print(f"run directories: {base}")
    print(f"MLflow: mlflow ui --backend-store-uri {uri}  (experiment 'treadwear'; this job's runs: "
          f"tags.job_id = '{job}')")
    return 0


if __name__ == "__main__":
    sys.exit(main())
