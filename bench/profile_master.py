"""The master's own cost per step: the truth-derived columns and the record (bench/profile-master.md).

Runs ``--steps`` steps of a scenario's closed loop (default tandemx_n3) to collect real outputs,
then, on those and without the units:

- ``derive``: :meth:`master.truth.geometry.TruthGeometry.derive` of one row at a time, us per row;
- ``derive_rows``: :meth:`~master.truth.geometry.TruthGeometry.derive_rows` of the rows of an hour at once, us per row;
- ``Recorder``: the whole record as the run makes it (each step's outputs into the buffer, the truth
  columns per part, a Parquet part every simulated hour, the compaction at the end), us per row;

each the median over ``--repeat`` passes of the mean CPU time per row.  ``--profile`` adds a cProfile of
one pass of the recorder (top ``--top`` by cumulative time).  The digest printed at the end is
:func:`master.results.timeseries.series_digest` of the record the last pass wrote: equal before and after
a change means the same values, bit for bit.

    python bench/profile_master.py [--steps 2000] [--repeat 7] [--profile] [--top 20]
"""

from __future__ import annotations

import argparse
import cProfile
import platform
import pstats
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from master.engine.cosim import CoSimulation, Recorder  # noqa: E402
from master.fmutools.build import project_fmus  # noqa: E402
from master.results.provenance import cpu_name, load_averages  # noqa: E402
from master.experiment.plan import RunPlan  # noqa: E402
from master.results.timeseries import PART_ROWS, SERIES_DIR, read_time_series, series_digest  # noqa: E402
from master.experiment.scenario import load_scenario  # noqa: E402
from master.truth.geometry import INPUTS, TruthGeometry  # noqa: E402


def collect_rows(scenario: str, steps: int) -> tuple[list[tuple[float, dict]], dict[str, list[str]], tuple[float, ...]]:
    """(t, each unit's outputs) of ``steps`` closed-loop steps, the recorded columns by unit and the nominal ROE (m)."""
    plan = RunPlan.from_scenario(load_scenario(scenario))
    sim = CoSimulation(plan, plan.fmu_paths(project_fmus(plan.project_units())))
    rows = []
    try:
        sim.setup()
        for k in range(steps):
            t = sim.step(k)
            rows.append((t, {name: dict(values) for name, values in sim.latest.items()}))
        recorded = sim.recorded
    finally:
        sim.close()
    return rows, recorded, plan.roe_nominal_m


def per_row_us(fn, rows, repeat: int) -> float:
    """Median over ``repeat`` passes of the mean CPU time of ``fn(t, row)`` per row (us).

    CPU time of this process, not wall time: on a machine whose cores other processes share, the
    wall time counts the waits for a core too (their cache pressure still shows)."""
    passes = []
    for _ in range(repeat):
        c0 = time.process_time()
        for t, row in rows:
            fn(t, row)
        passes.append((time.process_time() - c0) / len(rows) * 1e6)
    return statistics.median(passes)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="scenarios/tandemx_n3.toml")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--profile", action="store_true", help="cProfile one pass of the recorder over the rows")
    ap.add_argument("--top", type=int, default=20)
    args = ap.parse_args(argv)

    rows, recorded, roe_nominal = collect_rows(args.scenario, args.steps)
    truth = TruthGeometry(roe_nominal_m=np.array(roe_nominal))
    flat = [(t, {n: v for values in latest.values() for n, v in values.items()}) for t, latest in rows]
    print(f"{platform.node()} {platform.machine()} {cpu_name()}, Python {platform.python_version()}, numpy {np.__version__}; "
          f"{len(rows)} rows of {args.scenario}, {sum(map(len, recorded.values()))} recorded columns; load {load_averages()}")

    derive_us = per_row_us(truth.derive, flat, args.repeat)
    hours = [flat[k:k + PART_ROWS] for k in range(0, len(flat), PART_ROWS)]
    columns = [{n: np.array([row[n] for _, row in hour], dtype=float) for n in INPUTS} for hour in hours]
    passes = []
    for _ in range(args.repeat):
        c0 = time.process_time()
        for c in columns:
            truth.derive_rows(c)
        passes.append((time.process_time() - c0) / len(flat) * 1e6)
    derive_rows_us = statistics.median(passes)
    with tempfile.TemporaryDirectory() as tmp:
        passes = []
        for _ in range(args.repeat):
            rec = Recorder(Path(tmp) / SERIES_DIR, recorded, truth, rows_expected=len(rows))
            c0 = time.process_time()
            rec.open()
            for t, latest in rows:
                rec.write(t, latest)
            rec.close()
            passes.append((time.process_time() - c0) / len(rows) * 1e6)
        record_us = statistics.median(passes)
        digest = series_digest(read_time_series(Path(tmp) / SERIES_DIR))
    print(f"derive          {derive_us:7.1f} us per row")
    print(f"derive_rows     {derive_rows_us:7.1f} us per row")
    print(f"Recorder        {record_us:7.1f} us per row (outputs, truth columns, Parquet parts, compaction)")
    print(f"digest of the record: {digest}; load {load_averages()}")

    if args.profile:
        with tempfile.TemporaryDirectory() as tmp:
            prof = cProfile.Profile()
            rec = Recorder(Path(tmp) / SERIES_DIR, recorded, truth, rows_expected=len(rows))
            prof.enable()
            rec.open()
            for t, latest in rows:
                rec.write(t, latest)
            rec.close()
            prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
