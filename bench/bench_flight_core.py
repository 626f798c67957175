"""Benchmark: one TAFF flight-core call (a 10 s update with a full measurement update).

Run by hand:  python bench/bench_flight_core.py [--calls 5000] [--write]
It converges a flight software on one orbit of synthetic data (J2 truth of tests/synthetic.py),
then times ``TaffFlightSoftware.step`` on the following pre-computed inputs and reports the
median and the 95th percentile in microseconds.  ``--write`` appends the result to
bench/flight-core-results.md with machine, date and commit.
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import platform
import statistics
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from synthetic import default_formation, run_flight  # noqa: E402
from master.results import provenance as machine_record  # noqa: E402
from taff_fmu.flight import NavSolution, TaffFlightSoftware  # noqa: E402
from taff_fmu.telecommands import Telecommands  # noqa: E402


def machine() -> str:
    from master.results.provenance import cpu_name

    cpu = cpu_name()
    return f"{platform.node()} {platform.machine()} {cpu}, Python {platform.python_version()}, numpy {np.__version__}"


def prepared_calls(calls: int = 5000, *, flight=None, telecommands=None) -> tuple[TaffFlightSoftware, Telecommands, list[tuple[float, NavSolution, NavSolution]]]:
    """A flight software converged on one orbit of synthetic data and the inputs of its next ``calls`` calls
    (also used by bench/profile_flight_core.py); ``flight``, ``telecommands``: the modules to take them
    from (default: this tree's taff_fmu.flight and taff_fmu.telecommands; bench/pair_flight_core.py gives another revision's)."""
    fsw_class, nav = (TaffFlightSoftware, NavSolution) if flight is None else (flight.TaffFlightSoftware, flight.NavSolution)
    tc = (Telecommands if telecommands is None else telecommands.Telecommands)(inplane_enabled=True)
    truth = default_formation(mean_anomaly_rad=0.3)
    fsw = fsw_class(telecommands=tc)
    rng = np.random.default_rng(1)
    run_flight(fsw, truth, steps=600, rng=rng, tc=tc)
    inputs = []
    for k in range(601, 601 + calls):
        t = 10.0 * k
        truth.step_to(t)
        (rl, vl), (rc, vc) = truth.ecef(0), truth.ecef(1)
        inputs.append((t, nav(tuple(rc), tuple(vc), True), nav(tuple(rl + rng.normal(0, 5, 3)), tuple(vl), True)))
    return fsw, tc, inputs


def measure(calls: int = 5000) -> tuple[float, float]:
    """Median and 95th percentile of one flight-core call, us, over ``calls`` calls (bench/run_all.py uses it)."""
    fsw, tc, inputs = prepared_calls(calls)
    times_us = []
    for t, chaser, leader in inputs:
        t0 = time.perf_counter_ns()
        fsw.step(t, chaser=chaser, leader=leader, tc=tc)
        times_us.append((time.perf_counter_ns() - t0) / 1000.0)
    return statistics.median(times_us), float(np.percentile(times_us, 95))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--write", action="store_true", help="append the result to bench/flight-core-results.md")
    args = ap.parse_args()
    median, p95 = measure(args.calls)
    line = f"| {datetime.date.today()} | {machine_record.commit()} | {machine()} | {args.calls} | {median:.1f} | {p95:.1f} |"
    print(f"flight-core call: median {median:.1f} us, p95 {p95:.1f} us over {args.calls} calls")
    if args.write:
        out = ROOT / "bench" / "flight-core-results.md"
        if not out.exists():
            out.write_text(
                "# Flight-core call benchmark\n\n`python bench/bench_flight_core.py --write`: one `TaffFlightSoftware.step`"
                " (10 s update with a 3-component measurement update, in-plane control on). Goal: median under 100 us"
                " (the paper's LEON-3 took 14 ms).\n\n| date | commit | machine | calls | median (us) | p95 (us) |\n|---|---|---|---|---|---|\n"
            )
        with out.open("a") as fh:
            fh.write(line + "\n")


if __name__ == "__main__":
    main()
