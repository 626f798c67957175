"""Validation of a built FMU with two independent tools: ``fmpy validate`` and ``fmutool -check``."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

FMUTOOL_TIMEOUT_S = 120.0
"""Upper bound on one ``fmutool -check`` subprocess, s."""


def fmutool_available() -> bool:
    return importlib.util.find_spec("fmu_manipulation_toolbox") is not None


def validate_fmu(path: Path | str, *, require_fmutool: bool = True) -> list[str]:
    """Problems found in the FMU at ``path`` by ``fmpy validate`` and ``fmutool -check``; [] if none.

    ``fmpy validate`` checks the schema, variable names, start values, causality /
    variability / initial combinations, units and the ModelStructure (including
    InitialUnknowns).  ``fmutool -check`` (fmu-manipulation-toolbox) validates against
    the FMI 2.0 XSD and checks the standard's semantic rules.  Without the toolbox
    installed, that is itself a problem unless ``require_fmutool`` is False.
    """
    from fmpy.validation import validate_fmu as fmpy_validate

    path = Path(path)
    problems = [f"fmpy validate: {p}" for p in fmpy_validate(str(path))]
    if not fmutool_available():
        if require_fmutool:
            problems.append("fmutool -check: fmu-manipulation-toolbox is not installed (pip install -e '.[test]')")
        return problems
    cmd = [sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmutool", "-input", str(path), "-check"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=FMUTOOL_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return problems + [f"fmutool -check: no answer within {FMUTOOL_TIMEOUT_S:.0f} s"]
    output = (proc.stdout + proc.stderr).splitlines()
    errors = [line.strip() for line in output if re.match(r"^\s*(ERROR|FATAL|CRITICAL)", line)]
    if proc.returncode != 0:
        problems += [f"fmutool -check: {e}" for e in errors] or [
            f"fmutool -check: exit {proc.returncode}: " + " | ".join(output[-5:])]
    elif errors:
        problems += [f"fmutool -check: {e}" for e in errors]
    return problems


