"""The docstring examples of the project's modules run, and hold (``python -m doctest`` semantics)."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
MODULES = sorted(".".join(p.relative_to(REPO).with_suffix("").parts) for pkg in ("fmu_support", "orbit_fmu", "gnss_fmu", "taff_fmu", "master")
                 for p in (REPO / pkg).rglob("*.py") if p.name != "__init__.py")


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def test_there_are_examples_to_run():
    attempted = sum(doctest.testmod(importlib.import_module(n)).attempted for n in MODULES)
    assert attempted >= 8
