"""Profile of the flight-core call that bench/bench_flight_core.py times (what guided the speed work).

Run by hand:  python bench/profile_flight_core.py [--calls 5000] [--top 25]
Prepares the same converged flight software and inputs as the benchmark, runs ``--calls`` calls of
``TaffFlightSoftware.step`` under cProfile and prints the functions sorted by their own time.
cProfile roughly doubles the cost of each Python call, so read the shares, not the microseconds;
bench/flight-core-profile.md keeps the command and the top items of the last profile.
"""

from __future__ import annotations

import argparse
import cProfile
import pathlib
import pstats
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from bench_flight_core import prepared_calls  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--top", type=int, default=25)
    args = ap.parse_args()
    fsw, tc, inputs = prepared_calls(args.calls)
    profile = cProfile.Profile()
    profile.enable()
    for t, chaser, leader in inputs:
        fsw.step(t, chaser=chaser, leader=leader, tc=tc)
    profile.disable()
    pstats.Stats(profile).strip_dirs().sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
