"""A script's ``main()`` run in the test's process, as its command line would run it.

Hydra parses the patched ``sys.argv`` exactly as when the script runs, without the interpreter
start and imports of a subprocess (2-4 s each). What Hydra leaves behind in the process (its
logging handlers on the captured streams, its ``HydraConfig``, ``GlobalHydra``) is undone after
each run, so that later in-process runs of the same worker start clean.
"""

from __future__ import annotations

import importlib.util
import logging
import sys
from types import SimpleNamespace

from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig

from tests.helpers import ROOT


def in_process(script, *args, capsys, monkeypatch, cwd=None):
    """scripts/<script>'s ``main()`` with the command line ``script *args``, in this process (Hydra
    parses ``sys.argv``, as when the script runs; no interpreter start): the result's fields those
    of a finished process."""
    spec = importlib.util.spec_from_file_location(f"script_{script[:-3]}", ROOT / "scripts" / script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(sys, "argv", [str(ROOT / "scripts" / script), *args])
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    if cwd is not None:
        monkeypatch.chdir(cwd)
    GlobalHydra.instance().clear()
    capsys.readouterr()
    # Hydra configures logging (handlers on the captured stderr) and sets its HydraConfig: undone after
    saved, hydra_cfg = _logging_state(), HydraConfig.instance().cfg
    try:
        module.main()
        code = 0
    except SystemExit as exc:
        code = exc.code
    finally:
        _restore_logging(saved)
        HydraConfig.instance().cfg = hydra_cfg
        GlobalHydra.instance().clear()
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)


def _logging_state():
    loggers = [logging.root, *(lg for lg in logging.Logger.manager.loggerDict.values()
                               if isinstance(lg, logging.Logger))]
    return [(lg, lg.handlers[:], lg.level, lg.disabled, lg.propagate) for lg in loggers]


def _restore_logging(saved):
    known = {id(lg) for lg, *_ in saved}
    for lg, handlers, level, disabled, propagate in saved:
        lg.handlers[:], lg.level, lg.disabled, lg.propagate = handlers, level, disabled, propagate
    for lg in logging.Logger.manager.loggerDict.values():  # loggers the app made: no handlers left
        if isinstance(lg, logging.Logger) and id(lg) not in known:
            lg.handlers.clear()
