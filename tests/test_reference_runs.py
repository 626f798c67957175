"""A change moved no figure: short closed-loop runs against the committed reference, on any machine.

The cases, the reference and how each column's tolerance was measured are in
tests/reference_runs.py; a figure changed on purpose is recorded with
``python tests/reference_runs.py --record`` (and the evidence in validation/ re-made).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reference_runs import (CASES, case_file, case_key, check, committed_tolerances, compare, discrete_columns,
                            read_series, reference)

pytestmark = pytest.mark.closedloop


@pytest.fixture(scope="module")
def tolerances():
    return {c: v["tolerance"] for c, v in committed_tolerances()["columns"].items()}


def test_every_case_and_every_column_is_recorded(tolerances):
    record = committed_tolerances()
    assert sorted(record["cases"]) == sorted(case_key(n, d) for n, d in CASES)
    discrete = discrete_columns()
    for name, days in CASES:
        assert case_file(name, days).is_file()
        columns = set(reference(name, days))
        assert columns - discrete <= set(tolerances), sorted(columns - discrete - set(tolerances))
    assert all(t >= 0.0 for t in tolerances.values())


def test_short_runs_match_the_reference(tmp_path, built_fmu):
    for name in ("orbit", "gnss", "taff"):  # built (or found fresh) before any run
        built_fmu(name)
    problems = check(tmp_path)
    assert not problems, ("the short runs moved beyond the reference's tolerances (if on purpose: "
                          "`python tests/reference_runs.py --record`, and re-make validation/):\n  " + "\n  ".join(problems[:20]))


def test_the_guard_sees_a_millimetre(tmp_path, built_fmu, tolerances):
    """The initial along-track separation 1 mm off: a real run's positions move by about a millimetre,
    far beyond the tolerances, and the guard says so."""
    from master.engine.cosim import run_scenario
    from master.fmutools.build import project_fmus
    from master.experiment.scenario import load_scenario

    name, days = CASES[0]
    base = load_scenario(name).with_days(days)
    moved = dataclasses.replace(base, orbit={**base.orbit, "roe0_du": base.orbit.get("roe0_du", 65.0) + 1e-3})
    result = run_scenario(moved, tmp_path / "moved", quiet=True, checkpoints=False, fmu_paths=project_fmus())
    problems = compare(read_series(result.out_dir), reference(name, days), tolerances, discrete_columns())
    assert any(p.startswith(("chaser_r_eci", "roe_true_du", "roe_est_du")) for p in problems), problems


def test_the_comparison_flags_each_kind_of_change(tolerances):
    name, days = CASES[1]
    ref = reference(name, days)
    discrete = discrete_columns()
    assert compare({k: v.copy() for k, v in ref.items()}, ref, tolerances, discrete) == []

    def changed(column, edit):
        series = {k: v.copy() for k, v in ref.items()}
        edit(series[column])
        return compare(series, ref, tolerances, discrete)

    def shift(by):
        return lambda x: x.__iadd__(by)

    assert changed("filt_err_t", shift(1e-3))[0].startswith("filt_err_t: differs by 0.001")
    assert changed("cmd_dv_rtn_t", shift(1e-6))[0].startswith("cmd_dv_rtn_t: differs")
    within = tolerances["chaser_r_eci_x"] / 2
    assert changed("chaser_r_eci_x", shift(within)) == []

    def first_finite_to_nan(x):
        x[np.flatnonzero(np.isfinite(x))[0]] = np.nan

    assert changed("roe_est_da", first_finite_to_nan)[0].startswith("roe_est_da: differs by inf")
    state = next(c for c in sorted(discrete) if c.endswith("_state") and c in ref)
    out = changed(state, lambda x: x.__setitem__(-1, x[-1] + 1))
    assert out and out[0].startswith(f"{state}: discrete, differs first at t = ")
    fewer = {k: v[:-1] for k, v in ref.items()}
    assert compare(fewer, ref, tolerances, discrete) == [f"{ref['time'].size - 1} rows, the reference has {ref['time'].size}"]
