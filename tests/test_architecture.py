"""The package layering of ``learn/`` (docs/architecture.md), checked on the source and at run time.

Layers, lowest first: the shared modules (``config``, ``io``, ``targets``, ``tracking``, ``cli``), then
``dataset``, ``signal`` (the stream front end), ``models``, ``experiment``, ``deploy`` and the
command-line ``apps``. A module may import its own layer and the layers below, never one above;
imports form no cycle (function-level imports included); the runtime serves ONNX and skops models
without importing torch, and no app imports torch, Lightning or MLflow before it runs (``--help``
works with the core install).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT

LEARN = ROOT / "learn"
LAYERS = {"config": 0, "io": 0, "targets": 0, "tracking": 0, "cli": 0, "dataset": 1, "signal": 1.5, "models": 2,
          "experiment": 3, "deploy": 4, "apps": 5}
FACADES = {"learn", "learn.data"}  # re-exports for the public API, above every layer


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """``learn.*`` modules that ``path`` imports anywhere (top level or inside functions)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("learn")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("learn"):
                continue
            for a in node.names:  # `from . import tracking` names a module
                sub = f"{mod}.{a.name}"
                out.add(sub if (LEARN.parent / (sub.replace(".", "/") + ".py")).exists() else mod)
    return out


GRAPH = {_module_name(p): _imports(p) for p in LEARN.rglob("*.py")}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_the_graph_covers_every_layer():
    assert {_layer(m) for m in GRAPH} >= set(LAYERS.values())
    assert GRAPH["learn.experiment.train"] >= {"learn.tracking", "learn.experiment.fit"}


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m not in FACADES))
def test_no_module_imports_a_higher_layer(module):
    own = _layer(module)
    higher = sorted(m for m in GRAPH[module] if m not in FACADES and (_layer(m) or 0) > own)
    assert not higher, f"{module} (layer {own}) imports higher layers: {higher}"


def test_no_import_cycles():
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(GRAPH.get(m, ())):
            n = n if n in GRAPH else n.rsplit(".", 1)[0]  # `from pkg import name`
            if n == m or n not in GRAPH:
                continue
            if state.get(n) == "open":
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_no_module_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in LEARN.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_torch_free_modules_do_not_import_torch():
    code = ("import sys; import learn.deploy.runtime, learn.deploy.inputs, learn.deploy.card, "
            "learn.models.artifacts, learn.models.features, learn.models.estimators, learn.dataset.generate, "
            "learn.deploy.sources, learn.tracking, learn.cli, learn.signal, learn.models.tracker, "
            "learn.deploy.life_runtime, learn.experiment.train, learn.experiment.fit, learn.experiment.wear_data; "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"


def test_the_apps_import_no_training_stack():
    """The apps import torch, Lightning, MLflow and matplotlib only once they run."""
    apps = sorted(m for m in GRAPH if m.startswith("learn.apps."))
    assert {"learn.apps.generate", "learn.apps.train", "learn.apps.predict", "learn.apps.run_all"} <= set(apps)
    heavy = ("torch", "lightning", "mlflow", "matplotlib", "onnx", "skl2onnx")
    code = (f"import sys; import {', '.join(apps)}; "
            f"print(sorted(m for m in {heavy!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]"


def test_evaluation_and_export_never_import_lightning():
    """Only training needs Lightning: evaluation (drives, lives, streams included) and the export
    load the saved models with plain torch, so that they do not pay its import (about 4 s here)."""
    mods = ("learn.experiment.evaluate", "learn.experiment.drive_report", "learn.experiment.life",
            "learn.experiment.streams", "learn.deploy.export_run")
    code = f"import sys; import {', '.join(mods)}; print('lightning' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"
