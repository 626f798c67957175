"""Where a closed-loop step goes: each unit's own work against its FMI shell, and the master's parts.

Runs ``--days`` (default 0.5) of ``tandemx_n3`` through ``master.engine.cosim.run_scenario`` (no
checkpoints, as ``bench/profile_fmi_exchange.py``) with thread-CPU timers around the pieces that
are the units' and the master's own work:

- orbit: ``OrbitModel.update`` (of it, the integration, ``SatellitePropagator.advance_to``, apart);
- gnss: ``GnssModel.update``;
- taff: ``TaffFlightSoftware.step`` (the flight core);
- master: ``TruthGeometry.derive_rows`` (the truth-derived columns, per part) and the record
  (``SeriesWriter.put``, a step's outputs into the buffer; ``SeriesWriter.cut``, a Parquet part);

and, beside them, brahe's bare propagation of the scenario's two orbits over the same days
(``bench_orbit.bare``). pythonfmu runs the slaves' Python on the master's thread inside the
FMUs' C layer, so the timers see the slaves' work as it runs in the loop; a unit's time in the run
(``unit_time_s``: set inputs, doStep, get outputs) less its own work is its FMI shell (ctypes, the
C layer, the slave's adapter).  The timers' own cost (two ``thread_time`` calls, ~0.3 us, per
piece) is left in.  Figures: us per 10 s step, the fastest of ``--repeat`` runs (each piece's
minimum); the run is measured in process CPU time, wall beside.

    python bench/profile_closed_loop.py [--days 0.5] [--repeat 3]

The floor it prints is the sum of the pieces that no FMI, adapter or loop change can remove
under the rules of the speed work (bare brahe, the units' own work, the truth geometry and the record),
against the 2x goal; bench/closed-loop-floor.md reads it.
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_orbit  # noqa: E402
from gnss_fmu.model import GnssModel  # noqa: E402
from master.engine.cosim import run_scenario  # noqa: E402
from master.fmutools.build import project_fmus  # noqa: E402
from master.results.provenance import commit, cpu_name, git, load_averages  # noqa: E402
from master.results.timeseries import SeriesWriter  # noqa: E402
from master.experiment.scenario import load_scenario  # noqa: E402
from master.truth.geometry import TruthGeometry  # noqa: E402
from orbit_fmu.config import OrbitConfig  # noqa: E402
from orbit_fmu.model import OrbitModel  # noqa: E402
from orbit_fmu.propagator import SatellitePropagator  # noqa: E402
from taff_fmu.flight import TaffFlightSoftware  # noqa: E402

PIECES = {
    "orbit model": (OrbitModel, "update"),
    "gnss model": (GnssModel, "update"),
    "flight core": (TaffFlightSoftware, "step"),
    "truth geometry": (TruthGeometry, "derive_rows"),
    "record put": (SeriesWriter, "put"),
    "record cut": (SeriesWriter, "cut"),
}
UNIT_OF = {"orbit model": "orbit", "gnss model": "gnss", "flight core": "taff"}


class Timers:
    """Thread-CPU time spent in each piece (s), installed around the classes' methods."""

    def __init__(self) -> None:
        self.spent = {name: 0.0 for name in PIECES}
        self.spent["integration"] = 0.0
        self._saved = []

    def _wrap(self, name: str, fn):
        spent, clock = self.spent, time.thread_time

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            c0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += clock() - c0
        return timed

    def install(self) -> None:
        for name, (cls, attr) in PIECES.items():
            fn = getattr(cls, attr)
            self._saved.append((cls, attr, fn))
            setattr(cls, attr, self._wrap(name, fn))
        # brahe's extension type takes no wrapper: the integration is timed one level up, in
        # the orbit unit's SatellitePropagator.advance_to (brahe's propagate_to and its segments)
        self._saved.append((SatellitePropagator, "advance_to", SatellitePropagator.advance_to))
        SatellitePropagator.advance_to = self._wrap("integration", SatellitePropagator.advance_to)

    def uninstall(self) -> None:
        for cls, attr, fn in reversed(self._saved):
            setattr(cls, attr, fn)
        self._saved = []


def measure_run(days: float) -> dict:
    scenario = load_scenario("tandemx_n3").with_days(days)
    timers = Timers()
    timers.install()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            w0, c0 = time.perf_counter(), time.process_time()
            result = run_scenario(scenario, Path(tmp) / "run", quiet=True, checkpoints=False, fmu_paths=project_fmus())
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        timers.uninstall()
    if result.status != "completed":
        raise SystemExit(f"profile_closed_loop: the run ended {result.status}")
    return {"wall_s": wall, "cpu_s": cpu, "units_s": dict(result.summary["unit_time_s"]), "pieces_s": dict(timers.spent),
            "steps": scenario.steps}


def measure_bare(days: float) -> float:
    cfg = OrbitConfig.from_fmu_values(load_scenario("tandemx_n3").orbit)
    bench_orbit.bare(cfg, 600.0)  # brahe's first propagation of a process is slower
    c0 = time.process_time()
    bench_orbit.bare(cfg, days * 86400.0)
    return time.process_time() - c0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--days", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    load0 = load_averages()
    runs, bares = [], []
    for _ in range(args.repeat):  # interleaved: the machine's speed drifts
        bares.append(measure_bare(args.days))
        runs.append(measure_run(args.days))
    n = runs[0]["steps"]
    for r in runs:
        r["pieces_s"]["record"] = r["pieces_s"]["record put"] + r["pieces_s"]["record cut"]
    us = 1e6 / n
    best = {k: min(r["pieces_s"][k] for r in runs) * us for k in runs[0]["pieces_s"]}
    unit = {k: min(r["units_s"][k] for r in runs) * us for k in runs[0]["units_s"]}
    bare = min(bares) * us
    run = min(runs, key=lambda r: r["cpu_s"])
    dirty = git("status", "--porcelain", "--untracked-files=no")
    print(f"tandemx_n3, {args.days:g} day ({n} steps), fastest of {args.repeat} interleaved rounds; commit {commit()}"
          f"{' (uncommitted changes)' if dirty else ''}; CPU {cpu_name()}; load {load0} -> {load_averages()}")
    print(f"  bare brahe, two orbits        {bare:7.1f} us/step (CPU)")
    print(f"  closed loop, process CPU      {run['cpu_s'] * us:7.1f} us/step  (wall {run['wall_s'] * us:.1f}); "
          f"ratio {run['cpu_s'] * us / bare:.2f}x")
    print("  per unit: time in the run | its own work | its FMI shell (us/step)")
    for piece, name in UNIT_OF.items():
        print(f"    {name:6s} {unit[name]:7.1f} | {piece:12s} {best[piece]:6.1f} | {unit[name] - best[piece]:6.1f}")
    print(f"      of the orbit model, the integration (advance_to): {best['integration']:.1f} "
          f"({best['integration'] / bare:.2f}x bare)")
    print(f"    master {unit['master']:7.1f} | truth geometry {best['truth geometry']:.1f}, record {best['record']:.1f} | "
          f"the rest {unit['master'] - best['truth geometry'] - best['record']:.1f}")
    floor = bare + (best["orbit model"] - best["integration"]) + best["gnss model"] + best["flight core"] \
        + best["truth geometry"] + best["record"]
    print(f"  floor (bare + orbit model outside the integration + gnss model + flight core + truth geometry "
          f"+ record): {floor:.1f} us/step = {floor / bare:.2f}x bare; the 2x goal leaves "
          f"{2 * bare - floor:.1f} us/step for every FMI call, adapter and the loop")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
