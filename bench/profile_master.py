"""The master's own cost per step: the truth-derived columns and the time-series row (bench/profile-master.md).

Runs ``--steps`` steps of a scenario's closed loop (default tandemx_n3) to collect real rows,
then, on those rows and without the units:

- ``derive``: :meth:`master.truth.geometry.TruthGeometry.derive` alone, us per row;
- ``csv row``: :meth:`master.results.timeseries.TimeSeriesWriter.write` of the prepared values alone;
- ``Recorder.write``: the whole row (recorded values + derive + CSV) as the run does it;

each the median over ``--repeat`` passes of the mean CPU time per row.  ``--profile`` adds a cProfile of
``derive`` (top ``--top`` by own time).  The SHA-256 printed at the end is that of the file
``Recorder`` wrote over the rows (``--repeat`` times): equal before and after a change means the same bytes.

    python bench/profile_master.py [--steps 2000] [--repeat 7] [--profile] [--top 20]
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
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
from master.results.timeseries import TimeSeriesWriter  # noqa: E402
from master.experiment.scenario import load_scenario  # noqa: E402
from master.truth.geometry import DERIVED_COLUMNS, TruthGeometry  # noqa: E402


def collect_rows(scenario: str, steps: int) -> tuple[list[tuple[float, dict]], list[str], tuple[float, ...]]:
    """(t, row) of ``steps`` closed-loop steps, the recorded columns and the nominal ROE (m)."""
    plan = RunPlan.from_scenario(load_scenario(scenario))
    sim = CoSimulation(plan, plan.fmu_paths(project_fmus(plan.project_units())))
    rows = []
    try:
        sim.setup()
        for k in range(steps):
            t = sim.step(k)
            rows.append((t, sim.row()))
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
    ap.add_argument("--profile", action="store_true", help="cProfile derive() over the rows")
    ap.add_argument("--top", type=int, default=20)
    args = ap.parse_args(argv)

    rows, recorded, roe_nominal = collect_rows(args.scenario, args.steps)
    truth = TruthGeometry(roe_nominal_m=np.array(roe_nominal))
    print(f"{platform.node()} {platform.machine()} {cpu_name()}, Python {platform.python_version()}, numpy {np.__version__}; "
          f"{len(rows)} rows of {args.scenario}, {len(recorded)} recorded columns; load {load_averages()}")

    derive_us = per_row_us(truth.derive, rows, args.repeat)
    values = [[t, *map(row.__getitem__, recorded), *truth.derive(t, row)] for t, row in rows]
    with tempfile.TemporaryDirectory() as tmp:
        writer = TimeSeriesWriter(Path(tmp) / "w.csv", ["time", *recorded, *DERIVED_COLUMNS])
        csv_us = per_row_us(lambda t, row, it=iter(values * args.repeat): writer.write(next(it)), rows, args.repeat)
        writer.close()
        rec = Recorder(Path(tmp) / "timeseries.csv", recorded, truth)
        rec.open()
        record_us = per_row_us(rec.write, rows, args.repeat)
        rec.close()
        digest = hashlib.sha256((Path(tmp) / "timeseries.csv").read_bytes()).hexdigest()
    print(f"derive          {derive_us:7.1f} us per row")
    print(f"csv row         {csv_us:7.1f} us per row ({len(values[0])} values)")
    print(f"Recorder.write  {record_us:7.1f} us per row")
    print(f"sha256 of the rows Recorder wrote: {digest}; load {load_averages()}")

    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        for t, row in rows:
            truth.derive(t, row)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
