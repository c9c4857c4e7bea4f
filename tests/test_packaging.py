"""The package as pyproject.toml builds it: every package and config ships, the extras and the
constraints agree, the console scripts exist, conf/ is found through the package, the hygiene
files are there (issue 21). .ci/install_check.sh installs the built wheel for real."""

from __future__ import annotations

import importlib
import importlib.util
import re
import tomllib

import pytest

from learn.cli import EXTRAS
from tests.helpers import ROOT

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]
#: Distribution name -> module it installs, where they differ.
MODULE_OF = {"hydra-submitit-launcher": "hydra_plugins.hydra_submitit_launcher",
             "hydra-optuna-sweeper": "hydra_plugins.hydra_optuna_sweeper", "scikit-learn": "sklearn",
             "hydra-core": "hydra"}


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~;\[ ]", requirement, maxsplit=1)[0].strip().lower()


def test_every_package_of_the_tree_is_listed():
    """A package missing from `packages` would silently be missing from the wheel."""
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("physics", "learn")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
    assert PYPROJECT["tool"]["setuptools"]["package-dir"] == {"learn.conf": "conf"}
    data = PYPROJECT["tool"]["setuptools"]["package-data"]
    assert "**/*.yaml" in data["learn.conf"] and "py.typed" in data["learn"]
    assert (ROOT / "learn" / "py.typed").exists() and (ROOT / "physics" / "py.typed").exists()


def test_the_core_install_is_torch_free_and_the_extras_are_named():
    core = {_name(r) for r in PROJECT["dependencies"]}
    assert {"numpy", "scipy", "pandas", "pyarrow", "scikit-learn", "skops", "onnxruntime", "hydra-core"} <= core
    assert not core & {"torch", "lightning", "mlflow", "torchmetrics", "onnxscript", "skl2onnx",
                       "hydra-submitit-launcher", "matplotlib"}
    extras = PROJECT["optional-dependencies"]
    assert set(extras) == {"train", "export", "cluster", "sweep", "dev"}
    assert "torch==2.13.0" in extras["train"]  # never another torch (a multi-GB CUDA build)
    for extra, modules in EXTRAS.items():  # the one-line "install [extra]" messages name real extras
        assert {MODULE_OF.get(_name(r), _name(r)) for r in extras[extra]} == set(modules), extra


def test_constraints_pin_every_dependency_exactly():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin"
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    wanted = {_name(r) for r in PROJECT["dependencies"]}
    wanted |= {_name(r) for extra in PROJECT["optional-dependencies"].values() for r in extra}
    assert wanted <= set(pins), sorted(wanted - set(pins))
    assert pins["torch"] == "2.13.0"
    makefile = (ROOT / "Makefile").read_text()
    assert "-c constraints.txt" in makefile and "[train,export,cluster,sweep,dev]" in makefile


@pytest.mark.parametrize("command, target", sorted(PROJECT["scripts"].items()))
def test_console_scripts_and_their_script_wrappers(command, target):
    module, _, func = target.partition(":")
    assert callable(getattr(importlib.import_module(module), func))
    script = ROOT / "scripts" / f"{module.rsplit('.', 1)[1]}.py"
    assert f"from {module} import main" in script.read_text()  # the documented commands keep working
    assert command.startswith("treadwear-")


def test_conf_dir_is_found_inside_an_installed_package(tmp_path):
    """In the wheel conf/ is learn/conf; CONF_DIR must point there, not at a checkout."""
    pkg = tmp_path / "site" / "learn"
    (pkg / "conf").mkdir(parents=True)
    (pkg / "config.py").write_text((ROOT / "learn" / "config.py").read_text())
    spec = importlib.util.spec_from_file_location("installed_config", pkg / "config.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.CONF_DIR == (pkg / "conf").resolve()
    from learn.config import CONF_DIR

    assert (CONF_DIR / "generate.yaml").is_file() and (CONF_DIR / "hydra" / "help" / "predict.yaml").is_file()


def test_licence_citation_changelog_and_tooling():
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in cff and "doi: 10.3390/s25082490" in cff
    assert f"version: {PROJECT['version']}" in cff
    assert f"## [{PROJECT['version']}]" in (ROOT / "CHANGELOG.md").read_text()
    assert "ruff" in (ROOT / ".pre-commit-config.yaml").read_text()
    steps = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
             if line.strip() and not line.startswith("#")]
    assert steps[-4:] == ["make test", "make test-slow", "make lint", "bash .ci/install_check.sh"]
