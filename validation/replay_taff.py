"""Replay a recorded run's inputs into this checkout's ``taff.fmu`` alone, open loop, and record its outputs.

    python validation/replay_taff.py RUN_DIR --out OUT.csv [--steps N] [--scenario FILE.toml]

The flight software of RUN_DIR's run saw, at step k, the inputs the master connected into taff
(master/experiment/connections.py) as row k of the time series recorded them (repr floats: exact).  This
feeds the same inputs (the ground plan announced ahead as the master announced it, ``[ground]
announce_lead_s``, master/engine/ground.py), with the run plan's start values, into this checkout's taff.fmu (built if
stale) through fmpy (the master's ``FmuUnit``, in this process: the slave imports this checkout's
``taff_fmu``, as in a run) and writes, per step, the time and taff's outputs (estimates, sigmas, the
last command, the state machines, the flags).  Replayed by the checkout of the run, it reproduces
the run's own columns bit for bit; replayed by another revision (a scratch checkout, ``git archive
REV``, with this script copied into it), it shows what that revision's arithmetic changes with the
closed loop cut (``validation/compare_timeseries.py --common`` on the two files).  In the closed loop
the smallest change of a command's epoch moves the orbit unit's burn boundaries, and with them the
truth by its integrator's error, which the estimates then follow (bench/flight-core-profile.md).
A fault scenario is not replayed faithfully: the master's faults change what taff sees (outages,
outliers, telecommands during the run) between the recorded source values and taff's inputs.  Replay a
run with the checkout that made it first: 0 differing columns says the replay is faithful (it is for
tandemx_n3 and tandemx_n15; for faults/pair_events it is not).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from master.experiment.connections import inputs_of  # noqa: E402
from master.engine.fmi import FmuUnit  # noqa: E402
from master.engine.ground import ground_announcer  # noqa: E402
from master.experiment.plan import RunPlan  # noqa: E402
from master.experiment.scenario import STEP_S, load_scenario  # noqa: E402
from master.results.timeseries import csv_records  # noqa: E402
from taff_fmu.interface import INTERFACE  # noqa: E402

OUTPUTS = tuple(v.name for v in INTERFACE.variables if v.causality == "output")
"""Every output of the taff unit, in interface order."""


def _typed(text: str, kind: str):
    if kind == "Real":
        return float(text)
    if kind == "Boolean":
        return text in ("1", "True", "true")
    return int(text)


def _number(x, kind: str):
    return float(x) if kind == "Real" else int(x)


def replay(run_dir: Path, out: Path, steps: int | None = None, scenario: str | None = None) -> int:
    """Write OUT (time and taff's outputs per step) from RUN_DIR's recorded inputs; returns the steps replayed.

    ``scenario``: the run's scenario (name or .toml path) when its summary's name is not one of
    scenarios/ (a fault scenario of scenarios/faults/)."""
    if scenario is None:
        scenario = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))["scenario"]
    plan = RunPlan.from_scenario(load_scenario(scenario))
    feeds = inputs_of("taff", plan.connections())
    from master.fmutools.build import ensure_built

    unit = FmuUnit("taff", ensure_built("taff"))
    kinds = {c.dst: unit.variables[c.dst].type for c in feeds}
    in_ports = {kind: unit.port([c.dst for c in feeds if kinds[c.dst] == kind]) for kind in sorted(set(kinds.values()))}
    sources = {kind: [c.src for c in feeds if kinds[c.dst] == kind] for kind in in_ports}
    outputs = [n for n in OUTPUTS if unit.variables[n].type != "String"]
    out_ports = {kind: unit.port([n for n in outputs if unit.variables[n].type == kind]) for kind in sorted({unit.variables[n].type for n in outputs})}
    ground = ground_announcer(plan)
    done = 0
    with open(out, "w", newline="", encoding="utf-8") as fo:
        rows = csv_records(run_dir)
        writer = csv.writer(fo)
        writer.writerow(["time", *(n for port in out_ports.values() for n in port.names)])
        try:
            for k, row in enumerate(rows):
                if steps is not None and k >= steps:
                    break
                t_end = float(row["time"])
                if k == 0:
                    unit.instantiate(start_time_s=t_end - STEP_S, stop_time_s=t_end + 1e9)
                    unit.set_parameters(plan.start_values["taff"])
                    unit.exit_initialization()
                announced = ground.view(t_end, {}) if ground is not None else {}  # what the master gave taff instead of the report
                for kind, port in in_ports.items():
                    unit.set(port, [_number(announced[src], kind) if src in announced else _typed(row[src], kind) for src in sources[kind]])
                unit.do_step(t_end - STEP_S, STEP_S)
                values = [v for kind, port in out_ports.items() for v in unit.get(port)]
                writer.writerow([repr(t_end), *(repr(float(v)) if isinstance(v, float) else str(int(v)) for v in values)])
                done += 1
        finally:
            unit.close()
    return done


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a run directory (summary.json, timeseries/)")
    parser.add_argument("--out", type=Path, required=True, help="the CSV to write")
    parser.add_argument("--steps", type=int, default=None, help="replay only the first STEPS steps")
    parser.add_argument("--scenario", default=None, help="the run's scenario file, when not in scenarios/ (default: the name in summary.json)")
    args = parser.parse_args(argv)
    n = replay(args.run_dir, args.out, args.steps, args.scenario)
    print(f"{n} steps replayed into {REPO.name}'s taff.fmu -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
