"""Shared fixtures of the test suite.

``built_fmu(name) -> Path`` gives the up-to-date ``fmus/<name>.fmu`` (``name`` in
``master.build.UNITS``: orbit, gnss, taff), building it on first use in the session
when its sources changed (``master.build.ensure_built``).  Nothing is skipped: a
missing slave module or a failed build makes every test that asks for that FMU
fail with the build's message.

    def test_something(built_fmu):
        fmu = built_fmu("taff")
"""

from __future__ import annotations

from pathlib import Path

import pytest

from master.build import BuildError, ensure_built


@pytest.fixture(scope="session")
def built_fmu():
    """Factory ``name -> Path`` of a built, validated FMU; each FMU is checked/built once per session."""
    paths: dict[str, Path] = {}
    failures: dict[str, str] = {}

    def get(name: str) -> Path:
        if name in failures:
            pytest.fail(failures[name], pytrace=False)
        if name not in paths:
            try:
                paths[name] = ensure_built(name)
            except BuildError as e:
                failures[name] = f"cannot build fmus/{name}.fmu: {e}"
            if name in failures:
                pytest.fail(failures[name], pytrace=False)
        return paths[name]

    return get
