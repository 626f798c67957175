"""Short closed-loop runs against a committed reference: the guard that a change moved no figure.

    python tests/reference_runs.py            # run the cases here, compare with the reference
    python tests/reference_runs.py --record   # re-make the reference (a figure changed on purpose)

Each case is a scenario shortened to a fraction of a day that still holds what it is there
for: the first in-plane pair of ``tandemx_n3`` (M1 at 4895 s, M2 at 7744 s), an ISL outage
ending just before that M2 (``faults/pair_events``), the measurement-level GNSS model.  The
reference is each case's time series as CSV (``taff export-csv``, gzipped, ``tests/data/reference/``) and a
tolerance per column (``tolerances.json``), so that the verdict holds on any machine:

- every discrete column (the units' integer and boolean outputs: state-machine states, command
  ids, flags, counts; and ``time``) must be identical;
- every continuous column must lie within its tolerance of the reference, NaN where the
  reference is NaN.  The tolerance is measured, not chosen: ``--record`` runs the cases under
  each kernel set of :data:`KERNEL_SETS` (other OpenBLAS kernels, numpy's SIMD paths off), takes
  for each column the largest difference from the default kernels' run, and for each family of
  columns (the components of one vector: :func:`family`) the largest of its columns; a column's
  tolerance is :data:`MARGIN` times its family's spread, and at least :data:`ULP_FLOOR` ulp of
  the column's largest magnitude (a column no kernel set moved may still move a few ulp elsewhere).

A change that moves a result by a millimetre fails (tests/test_reference_runs.py shows it on a
1 mm change of the initial formation); the arithmetic of another CPU does not.
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REFERENCE_DIR = ROOT / "tests" / "data" / "reference"
TOLERANCES = REFERENCE_DIR / "tolerances.json"

CASES = (
    ("tandemx_n3", 0.1),
    ("faults/pair_events", 0.1),
    ("tandemx_n3_gnss_measurement", 0.03),
)
"""(scenario, days): what each short run covers is in the module docstring."""

KERNEL_SETS = {
    "default": {},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "numpy-baseline": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"},
}
"""The arithmetic the spread is measured over: environment variables of each run."""

MARGIN = 100.0
"""Tolerance of a continuous column over the largest difference seen across the kernel sets: the
closed loop amplifies a last-bit difference, and a machine of another kind may amplify it more."""

ULP_FLOOR = 64
"""A continuous column's tolerance is at least this many ulp of its largest magnitude."""


def case_key(name: str, days: float) -> str:
    return f"{name} {days:g} d"


def case_file(name: str, days: float) -> Path:
    return REFERENCE_DIR / f"{name.replace('/', '_')}_{days:g}d.csv.gz"


def discrete_columns() -> set[str]:
    """``time`` and every integer or boolean output of the three units."""
    from fmu_support.interface import BOOLEAN, INTEGER
    from master.experiment.schema import INTERFACES

    return {"time", *(n for iface in INTERFACES.values() for n in iface.names("output", INTEGER, BOOLEAN))}


def column_units() -> dict[str, str]:
    """The physical unit of each column the units declare (the master's truth geometry: by its name)."""
    from master.experiment.schema import INTERFACES

    units = {}
    for iface in INTERFACES.values():
        units.update(iface.units())
    return units


def unit_of(column: str, units: dict[str, str]) -> str:
    """A column's unit: the interface's, else the truth geometry's naming (roe_* and *_err_* in m, angles in rad)."""
    if column in units:
        return units[column] or "1"
    if column.endswith("_rad"):
        return "rad"
    return "m"


def _component_names() -> frozenset[str]:
    """Last name parts that name a component (the interfaces' axes, R/T/N and ROE): the columns that
    differ only there form one family."""
    from fmu_support.interface import AXES, ROE, RTN

    return frozenset((*AXES, *RTN, *ROE))


def family(column: str) -> str:
    """A column's family: its name without a last component part (chaser_r_eci_x -> chaser_r_eci)."""
    head, _, last = column.rpartition("_")
    return head if head and last in _component_names() else column


def run_cases(work: Path) -> dict[str, Path]:
    """Run every case into ``work``; each one's run directory."""
    from master.engine.cosim import run_scenario
    from master.fmutools.build import project_fmus
    from master.experiment.scenario import load_scenario

    out = {}
    for name, days in CASES:
        result = run_scenario(load_scenario(name).with_days(days), work / name.replace("/", "_"), quiet=True, checkpoints=False, fmu_paths=project_fmus())
        if result.status != "completed":
            raise RuntimeError(f"{name}: {result.status}: {result.summary.get('message')}")
        out[case_key(name, days)] = result.out_dir
    return out


def read_series(path: Path) -> dict[str, np.ndarray]:
    """A time series (a run directory, a ``.csv`` or ``.csv.gz`` file) as columns of floats."""
    from master.results.timeseries import read_time_series

    if path.suffix != ".gz":
        return read_time_series(path)
    with tempfile.TemporaryDirectory() as tmp:
        plain = Path(tmp) / "timeseries.csv"
        plain.write_bytes(gzip.decompress(path.read_bytes()))
        return read_time_series(plain)


def reference(name: str, days: float) -> dict[str, np.ndarray]:
    return read_series(case_file(name, days))


def committed_tolerances() -> dict:
    return json.loads(TOLERANCES.read_text())


def largest_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| over the rows where both are finite; inf when they are not NaN (or inf) at the same rows."""
    if a.shape != b.shape:
        return math.inf
    fa, fb = np.isfinite(a), np.isfinite(b)
    if not np.array_equal(fa, fb) or not np.array_equal(a[~fa], b[~fb], equal_nan=True):
        return math.inf
    return float(np.max(np.abs(a[fa] - b[fb]))) if fa.any() else 0.0


def compare(series: dict[str, np.ndarray], ref: dict[str, np.ndarray], tolerances: dict[str, float],
            discrete: set[str]) -> list[str]:
    """What differs between a run and its reference: one line per column, worst first ([] when none)."""
    problems = []
    if list(series) != list(ref):
        missing, extra = sorted(set(ref) - set(series)), sorted(set(series) - set(ref))
        return [f"the columns differ: missing {missing[:5]}, new {extra[:5]}" if missing or extra else "the column order differs"]
    if series["time"].shape != ref["time"].shape:
        return [f"{series['time'].size} rows, the reference has {ref['time'].size}"]
    worst = []
    for column, want in ref.items():
        got = series[column]
        if column in discrete:
            if not np.array_equal(got, want, equal_nan=True):
                k = int(np.flatnonzero(~((got == want) | (np.isnan(got) & np.isnan(want))))[0])
                problems.append(f"{column}: discrete, differs first at t = {ref['time'][k]:.0f} s ({got[k]!r} != {want[k]!r})")
            continue
        d, limit = largest_difference(got, want), tolerances[column]
        if d > limit:
            worst.append((d / limit if limit else math.inf, f"{column}: differs by {d:.3g} (tolerance {limit:.3g})"))
    return problems + [line for _, line in sorted(worst, key=lambda x: -x[0])]


# --------------------------------------------------------------------------- recording

def _run_under(kernel: str, env: dict[str, str], work: Path) -> dict[str, Path]:
    """Run the cases in a fresh interpreter under one kernel set (the variables act at numpy's import)."""
    out = work / kernel
    full = {k: v for k, v in os.environ.items() if k not in {"OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES"}}
    subprocess.run([sys.executable, __file__, "--run-into", str(out)], env={**full, **env}, check=True, cwd=ROOT)
    return {case_key(n, d): out / n.replace("/", "_") for n, d in CASES}


def measure_tolerances(runs: dict[str, dict[str, Path]]) -> dict:
    """Per column, the largest difference of each kernel set's run from the default one; per unit, the
    largest of its columns; and the resulting tolerance of each continuous column."""
    discrete, units = discrete_columns(), column_units()
    spread: dict[str, float] = {}
    magnitude: dict[str, float] = {}
    for key in runs["default"]:
        base = read_series(runs["default"][key])
        for column, x in base.items():
            finite = x[np.isfinite(x)]
            magnitude[column] = max(magnitude.get(column, 0.0), float(np.max(np.abs(finite))) if finite.size else 0.0)
            for kernel, paths in runs.items():
                if kernel != "default":
                    d = largest_difference(read_series(paths[key])[column], x)
                    spread[column] = max(spread.get(column, 0.0), d)
    bad = sorted(c for c in spread if c in discrete and spread[c] != 0.0)
    if bad:
        raise RuntimeError(f"discrete columns differ between kernel sets: {bad}")
    infinite = sorted(c for c, d in spread.items() if not math.isfinite(d))
    if infinite:
        raise RuntimeError(f"continuous columns NaN at other rows between kernel sets: {infinite}")
    per_family: dict[str, float] = {}
    for column, d in spread.items():
        if column not in discrete:
            per_family[family(column)] = max(per_family.get(family(column), 0.0), d)
    columns = {}
    for column in spread:
        if column in discrete:
            continue
        floor = ULP_FLOOR * math.ulp(magnitude[column]) if magnitude[column] else 0.0
        columns[column] = {"unit": unit_of(column, units), "spread": spread[column],
                           "tolerance": max(MARGIN * per_family[family(column)], floor)}
    return {"family_spread": dict(sorted(per_family.items())), "columns": columns}


def record() -> int:
    from master.results.provenance import commit, cpu_name
    from master.results.timeseries import csv_rows

    REFERENCE_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="taff-reference-") as tmp:
        runs = {kernel: _run_under(kernel, env, Path(tmp)) for kernel, env in KERNEL_SETS.items()}
        measured = measure_tolerances(runs)
        for name, days in CASES:
            data = "".join(",".join(row) + "\n" for row in csv_rows(runs["default"][case_key(name, days)])).encode()
            case_file(name, days).write_bytes(gzip.compress(data, compresslevel=9, mtime=0))
    record = {
        "made_with": "python tests/reference_runs.py --record",
        "machine": cpu_name(), "date": datetime.date.today().isoformat(), "commit": commit(),
        "kernel_sets": KERNEL_SETS, "margin": MARGIN, "ulp_floor": ULP_FLOOR,
        "cases": {case_key(n, d): case_file(n, d).name for n, d in CASES},
        **measured,
    }
    TOLERANCES.write_text(json.dumps(record, indent=1) + "\n")
    for name, d in sorted(record["family_spread"].items(), key=lambda kv: -kv[1])[:12]:
        print(f"largest difference across kernel sets, {name:>24}: {d:.3g} -> tolerance {MARGIN * d:.3g}")
    print(f"wrote {TOLERANCES.relative_to(ROOT)} and {len(CASES)} reference series")
    return 0


def check(work: Path) -> list[str]:
    """Run the cases here and compare each with its reference: the problems, case by case."""
    tolerances = {c: v["tolerance"] for c, v in committed_tolerances()["columns"].items()}
    discrete = discrete_columns()
    paths = run_cases(work)
    out = []
    for name, days in CASES:
        key = case_key(name, days)
        out += [f"{key}: {p}" for p in compare(read_series(paths[key]), reference(name, days), tolerances, discrete)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help="re-make tests/data/reference/ (runs every kernel set)")
    ap.add_argument("--run-into", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.run_into:
        run_cases(args.run_into)
        return 0
    if args.record:
        return record()
    with tempfile.TemporaryDirectory(prefix="taff-reference-") as tmp:
        problems = check(Path(tmp))
    print("\n".join(problems) if problems else "every case within the reference's tolerances")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
