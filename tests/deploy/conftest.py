"""Fixtures of the deploy tests: ``exp``, one real export of tiny runs (built once per test run)."""

import pytest

from tests.helpers.runs import build_export, exported
from tests.helpers.shared import shared_dir


@pytest.fixture(scope="session")
def exp(tmp_path_factory):
    e = exported(shared_dir(tmp_path_factory, "export", build_export))
    assert e["result"].returncode == 0, e["result"].stderr[-3000:]
    return e
