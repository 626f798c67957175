"""Benchmark: the flight-core call of this tree against a git revision's, side by side in one process.

Run by hand:  python bench/pair_flight_core.py BASE [--calls 5000] [--rounds 3] [--write]

BASE's ``taff_fmu`` is taken with ``git archive`` into a scratch folder as the package
``taff_fmu_base`` (its imports are relative, the neutral ``fmu_support`` is this tree's); both flight
softwares are converged on the same synthetic orbit (bench/bench_flight_core.py's set-up) and then
called on the same inputs, call by call in turns (the order alternating), so that a slow spell of the
machine (a 2-vCPU VM's host) falls on both.  Reported per round: each one's median call (us) and the
median of the per-call differences, this tree minus BASE; and that both ended with the same estimate
and command count.  ``--write`` appends the rounds to bench/flight-core-results.md.
"""

from __future__ import annotations

import argparse
import datetime
import io
import pathlib
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from bench_flight_core import machine, prepared_calls  # noqa: E402
from master.results import provenance  # noqa: E402


def base_package(rev: str, into: pathlib.Path) -> str:
    """``taff_fmu`` of ``rev`` unpacked into ``into`` as the package ``taff_fmu_base``; its short commit."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "taff_fmu"], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    (into / "taff_fmu").rename(into / "taff_fmu_base")
    sys.path.insert(0, str(into))
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], check=True, capture_output=True, text=True).stdout.strip()


def one_round(calls: int) -> tuple[float, float, float, bool]:
    """(this tree's median, BASE's median, median of the per-call differences) in us, and whether both ended alike."""
    import taff_fmu.flight as here_flight
    import taff_fmu.telecommands as here_tc
    import taff_fmu_base.flight as base_flight
    import taff_fmu_base.telecommands as base_tc

    here = prepared_calls(calls, flight=here_flight, telecommands=here_tc)
    base = prepared_calls(calls, flight=base_flight, telecommands=base_tc)
    times = {id(here): [], id(base): []}
    for k in range(calls):
        for who in ((here, base) if k % 2 else (base, here)):
            fsw, tc, inputs = who
            t, chaser, leader = inputs[k]
            t0 = time.perf_counter_ns()
            fsw.step(t, chaser=chaser, leader=leader, tc=tc)
            times[id(who)].append((time.perf_counter_ns() - t0) / 1000.0)
    a, b = times[id(here)], times[id(base)]
    alike = here[0].out.cmd_id == base[0].out.cmd_id and here[0].out.roe_est_m.tolist() == base[0].out.roe_est_m.tolist()
    return statistics.median(a), statistics.median(b), statistics.median(x - y for x, y in zip(a, b)), alike


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", help="the git revision to compare with (e.g. the commit before a change)")
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="append the rounds to bench/flight-core-results.md")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        base = base_package(args.base, pathlib.Path(scratch))
        rows = []
        for r in range(args.rounds):
            here_us, base_us, diff_us, alike = one_round(args.calls)
            print(f"round {r + 1}: this tree {here_us:.1f} us, {base} {base_us:.1f} us, per-call difference {diff_us:+.2f} us, "
                  f"same results: {alike}")
            rows.append(f"| {datetime.date.today()} | {provenance.commit()} vs {base} (side by side) | {machine()} | {args.calls} | "
                        f"{here_us:.1f} vs {base_us:.1f} | difference {diff_us:+.2f} |")
    if args.write:
        with (ROOT / "bench" / "flight-core-results.md").open("a") as fh:
            fh.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
