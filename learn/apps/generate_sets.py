"""``python -m learn.apps.generate_sets JOBS.json``: several datasets made one after the other in one process.

``JOBS.json`` holds a list of ``[config_name, [override, ...]]`` pairs; each makes what
``treadwear-generate --config-name <config_name> <override> ...`` makes, to the same bytes, but
without a process of its own: its start-up (imports, MLflow, loading the compiled kernels) is
about 5 s of CPU per dataset here, as much as the physics of a small drive set. `make run`
(``treadwear-run``) makes its drive datasets, tyre lives and streams this way, on one core.

A dataset whose config or generation fails gets its error (one line for a user error, else the
traceback) and the next one goes on: the complete ones stay, and a re-run resumes the others. Each
dataset's wall and CPU seconds are printed. Exit status 0, or 2 if any dataset failed.
"""

from __future__ import annotations

import json
import resource
import sys
import time
import traceback

from ..cli import EXIT_USER_ERROR, composition_message, error_message, require

COMMAND = "treadwear-run"  # the command that runs this module


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def read_jobs(path) -> list[tuple[str, list[str]]]:
    """The ``[config_name, [override, ...]]`` pairs of the JSON file ``path``; ValueError if it holds
    anything else."""
    with open(path) as f:
        jobs = json.load(f)
    if not isinstance(jobs, list) or not all(
            isinstance(j, list) and len(j) == 2 and isinstance(j[0], str) and isinstance(j[1], list)
            and all(isinstance(o, str) for o in j[1]) for j in jobs):
        raise ValueError("must hold a JSON list of [config_name, [override, ...]] pairs")
    return [(name, list(overrides)) for name, overrides in jobs]


def _make(config_name: str, overrides: list[str]) -> bool:
    """Make one dataset; False, its error printed, if that failed."""
    from ..config import compose
    from ..dataset import schema as _schema  # noqa: F401  (registers the generation schemas)
    from ..dataset.generate import run

    try:
        cfg = compose(config_name, overrides)
    except Exception as exc:  # Hydra's composition errors: one line, as the app prints them
        print(f"error: {composition_message(exc)}", file=sys.stderr, flush=True)
        return False
    try:
        run(cfg)
    except Exception as exc:
        msg = error_message(exc)
        if msg is None:  # a bug: its traceback
            traceback.print_exc()
        else:
            print(f"error: {msg}", file=sys.stderr, flush=True)
        return False
    return True


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    if len(args) != 1:
        print("error: usage: python -m learn.apps.generate_sets JOBS.json (one argument, got "
              f"{len(args)})", file=sys.stderr, flush=True)
        return EXIT_USER_ERROR
    try:
        jobs = read_jobs(args[0])
    except (OSError, ValueError) as exc:
        print(f"error: {args[0]}: {exc}", file=sys.stderr, flush=True)
        return EXIT_USER_ERROR
    require(COMMAND, "matplotlib", "mlflow")  # the data cards' figures, the MLflow runs
    failed = []
    for config_name, overrides in jobs:
        shown = " ".join(["treadwear-generate", "--config-name", config_name, *overrides])
        print("+", shown, flush=True)
        t0, c0 = time.perf_counter(), _cpu_s()
        out = next((o.split("=", 1)[1] for o in overrides if o.startswith("out_dir=")), config_name)
        if not _make(config_name, overrides):
            failed.append(out)
        print(f"  {out}: {time.perf_counter() - t0:.1f} s wall, {_cpu_s() - c0:.1f} s CPU", flush=True)
    for out in failed:
        print(f"failed: {out}", file=sys.stderr, flush=True)
    return EXIT_USER_ERROR if failed else 0


if __name__ == "__main__":
    sys.exit(main())
