"""Cost of an FMU state in the data-only format, per unit: its size, and the time of taking it
(fmi2GetFMUstate + fmi2SerializedFMUstateSize + fmi2SerializeFMUstate + fmi2FreeFMUstate, as a
checkpoint does) and of restoring it (fmi2DeSerializeFMUstate + fmi2SetFMUstate + fmi2FreeFMUstate)
through fmpy on the built FMUs, and of the slave's own encode and decode in plain Python.

    python bench/bench_fmu_state.py [--steps K] [--reps N]

The units are coupled as in ``taff run`` (tandemx_n3) and stepped K steps first, so the states
hold what a checkpoint holds (a converged filter, a maneuver cycle, the orbit's kept segments).
Prints a markdown table (medians of N repetitions, microseconds) headed by the machine and the date.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import time

from master.fmutools.build import ensure_built
from master.experiment.connections import UNIT_ORDER
from master.engine.cosim import CoSimulation
from master.results.provenance import commit, cpu_name, load_averages
from master.experiment.plan import RunPlan
from master.experiment.scenario import load_scenario


def _median_us(fn, reps: int) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def _python_slave(name: str):
    """The unit's slave class (its encode and decode run in this process as in the FMU)."""
    from gnss_fmu.gnss_slave import Gnss
    from orbit_fmu.orbit_slave import Orbit
    from taff_fmu.taff_slave import Taff

    return {"orbit": Orbit, "gnss": Gnss, "taff": Taff}[name]


def measure(steps: int, reps: int) -> list[tuple[str, int, float, float, float]]:
    """Per unit: (name, bytes, take us, restore us, decode-and-check us)."""
    plan = RunPlan.from_scenario(load_scenario("tandemx_n3").with_days(max(0.05, 1.2 * steps * 10.0 / 86400.0)))
    sim = CoSimulation(plan, {name: ensure_built(name) for name in UNIT_ORDER})
    sim.setup()
    try:
        for k in range(steps):
            sim.step(k)
        rows = []
        for name in UNIT_ORDER:
            unit = sim.units[name]
            data = unit.get_state_bytes()
            take = _median_us(unit.get_state_bytes, reps)
            restore = _median_us(lambda: unit.set_state_bytes(data), max(3, reps // 5) if name == "orbit" else reps)
            decode = _median_us(lambda: _python_slave(name).STATE.decode(data), reps)
            rows.append((name, len(data), take, restore, decode))
        return rows
    finally:
        sim.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps before the states are taken (default 2000: 20000 s)")
    parser.add_argument("--reps", type=int, default=50, help="repetitions per figure (default 50; orbit's restore: a fifth)")
    args = parser.parse_args()
    load_before = load_averages()
    rows = measure(args.steps, args.reps)
    print(f"`python bench/bench_fmu_state.py --steps {args.steps} --reps {args.reps}` at {commit()}, "
          f"{datetime.date.today().isoformat()}, {cpu_name()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load averages before {load_before}, after {load_averages()}.\n")
    print("| unit | state (bytes) | take: Get + Serialize (us) | restore: DeSerialize + Set (us) | decode and check in Python (us) |")
    print("|---|---|---|---|---|")
    for name, size, take, restore, decode in rows:
        print(f"| {name} | {size} | {take:.0f} | {restore:.0f} | {decode:.0f} |")


if __name__ == "__main__":
    main()
