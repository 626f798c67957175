"""The per-step cost of moving values across the FMI boundary (bench/profile-fmi-exchange.md).

Runs ``tandemx_n3`` for half a day (4320 steps) through ``master.engine.cosim.run_scenario``:

1. unprofiled, ``--repeat`` times (default 3; the fastest run is kept, the machine is shared):
   wall time and ``unit_time_s`` per unit, as microseconds per step;
2. the exchange in a run: the same run, with every unit's ``_Wiring.push`` (connected inputs
   set) and ``_Wiring.pull`` (outputs got) timed in CPU time of the thread (``time.thread_time``:
   a shared machine's other processes do not count); the fastest of ``--repeat`` runs, per step
   (the slaves' side of each fmi2Get*/fmi2Set* runs inside these calls);
3. under cProfile (the slaves' Python runs on the master's thread, inside the FMUs' C layer, so
   the profiler sees both sides): per step, the calls and the cumulative time of the exchange
   functions -- the slaves' value getters/setters, ``setattr``, the master's FMI calls
   (``FmuUnit.call``), its ports' get/set, the wiring's push/pull and the row.

    python bench/profile_fmi_exchange.py [--days 0.5] [--repeat 3] [--top 0]

``--top N`` also prints the N functions with the most own time.  Profiled times are inflated by
the profiler; the unprofiled figures are the ones to compare.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import time  # noqa: E402

from master.engine import cosim  # noqa: E402
from master.engine.cosim import run_scenario  # noqa: E402
from master.fmutools.build import project_fmus  # noqa: E402
from master.experiment.scenario import load_scenario  # noqa: E402

EXCHANGE = (
    # (file suffix, function name): the slaves' side
    ("pythonfmu/fmi2slave.py", "get_real"), ("pythonfmu/fmi2slave.py", "get_integer"),
    ("pythonfmu/fmi2slave.py", "get_boolean"), ("pythonfmu/fmi2slave.py", "set_real"),
    ("pythonfmu/fmi2slave.py", "set_integer"), ("pythonfmu/fmi2slave.py", "set_boolean"),
    ("pythonfmu/fmi2slave.py", "<lambda>"),
    ("fmu_support/slave.py", "get_real"), ("fmu_support/slave.py", "get_integer"),
    ("fmu_support/slave.py", "get_boolean"), ("fmu_support/slave.py", "set_real"),
    ("fmu_support/slave.py", "set_integer"), ("fmu_support/slave.py", "set_boolean"),
    ("~", "<built-in method builtins.setattr>"), ("~", "<built-in method builtins.getattr>"),
    # the master's side
    ("master/engine/fmi.py", "call"), ("master/engine/fmi.py", "get"), ("master/engine/fmi.py", "set"), ("master/engine/fmi.py", "set_changed"),
    ("master/engine/cosim.py", "push"), ("master/engine/cosim.py", "pull"), ("master/engine/cosim.py", "row"),
    ("master/engine/cosim.py", "step"),
)


def _run(scenario, out: Path) -> dict:
    """The run's summary, with the process's CPU time (s) added as ``cpu_s``."""
    c0 = time.process_time()
    summary = run_scenario(scenario, out, quiet=True, checkpoints=False, fmu_paths=project_fmus()).summary
    return {**summary, "cpu_s": time.process_time() - c0}


def exchange_us(scenario, out: Path) -> float:
    """The master's exchange in a real run (module docstring, 2.): us per step."""
    spent = [0.0]

    def timed(method):
        def wrapper(*args):
            t0 = time.thread_time()
            method(*args)
            spent[0] += time.thread_time() - t0
        return wrapper

    push, pull = cosim._Wiring.push, cosim._Wiring.pull
    cosim._Wiring.push, cosim._Wiring.pull = timed(push), timed(pull)
    try:
        _run(scenario, out)
    finally:
        cosim._Wiring.push, cosim._Wiring.pull = push, pull
    return 1e6 * spent[0] / scenario.steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--top", type=int, default=0)
    args = ap.parse_args(argv)
    scenario = load_scenario("tandemx_n3").with_days(args.days)
    steps = scenario.steps
    with tempfile.TemporaryDirectory() as tmp:
        _run(scenario, Path(tmp) / "warm")  # builds stale FMUs, warms the caches
        summary = min((_run(scenario, Path(tmp) / f"plain{i}") for i in range(args.repeat)), key=lambda s: s["wall_time_s"])
        print(f"tandemx_n3, {args.days} day ({steps} steps), unprofiled, fastest of {args.repeat}: wall {summary['wall_time_s']:.2f} s, "
              f"CPU {summary['cpu_s']:.2f} s")
        for unit, s in summary["unit_time_s"].items():
            print(f"  {unit:7s} {s:6.2f} s  {1e6 * s / steps:7.1f} us/step")
        best = min(exchange_us(scenario, Path(tmp) / f"timed{i}") for i in range(args.repeat))
        print(f"exchange in the run (push + pull of the three units), fastest of {args.repeat}: {best:.1f} us/step")
        prof = cProfile.Profile()
        prof.enable()
        _run(scenario, Path(tmp) / "profiled")
        prof.disable()
    stats = pstats.Stats(prof)
    print(f"\nprofiled (x profiler overhead), per step of {steps}:")
    print(f"  {'function':58s} {'calls':>7s} {'cum us':>8s}")
    for (path, _line, func), (_cc, ncalls, _tt, ct, _callers) in sorted(stats.stats.items()):
        for suffix, name in EXCHANGE:
            if func == name and path.replace("\\", "/").endswith(suffix):
                where = "builtins" if suffix == "~" else suffix
                print(f"  {where + ' ' + func:58s} {ncalls / steps:7.1f} {1e6 * ct / steps:8.1f}")
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
