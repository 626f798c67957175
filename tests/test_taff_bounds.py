"""Bounds on the flight software's shape: no function of taff_fmu/ longer than
MAX_FUNCTION_LINES, and an in-plane machine of at most MAX_INPLANE_FIELDS fields."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

PACKAGE = Path(__file__).resolve().parents[1] / "taff_fmu"
MAX_FUNCTION_LINES = 40
"""From the ``def`` line to the function's last line, docstring included."""
MAX_INPLANE_FIELDS = 8


def _functions(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


def test_no_function_of_the_flight_software_is_longer_than_the_bound():
    long = [f"{path.name}:{line} {name} ({n} lines)" for path in sorted(PACKAGE.glob("*.py"))
            for name, line, n in _functions(path) if n > MAX_FUNCTION_LINES]
    assert not long, f"functions longer than {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


def test_the_inplane_machine_keeps_a_handful_of_fields():
    from taff_fmu.state_machine import InPlaneStateMachine

    names = [f.name for f in dataclasses.fields(InPlaneStateMachine)]
    assert len(names) <= MAX_INPLANE_FIELDS, names
    assert vars(InPlaneStateMachine()).keys() == set(names)  # no attribute beside the fields


def test_the_bound_counts_a_function_from_its_def_line_to_its_end(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    '''doc'''\n    return 1\n\n\nclass C:\n    def g(self):\n        pass\n")
    assert sorted(_functions(src)) == [("f", 1, 3), ("g", 7, 2)]
