"""Fixtures of the deploy tests: ``exp``, one real export of tiny runs (built once per process)."""

import pytest

from tests.helpers.runs import exported


@pytest.fixture(scope="module")
def exp():
    e = exported()
    assert e["result"].returncode == 0, e["result"].stderr[-3000:]
    return e
