"""Replay a recorded fmpy-master run into ``taff.fmu`` from the native C host
(``docs/examples/fmi2_c_host.c``), and check the host's outputs against the master's.

    taff run tandemx_n3 --days 1 --out runs/day
    python -m master.export.native_replay prepare runs/day --out replay        # replay/{taff_fmu/,plan.txt,inputs.txt}
    env -i PATH=/usr/bin:/bin ./fmi2_c_host replay/plan.txt replay/inputs.txt replay/outputs.txt
    python -m master.export.native_replay check runs/day replay/outputs.txt     # exit 0: identical to the master

The plan sets taff's start values as the master does (the run plan's, ``RunPlan.start_values``,
in initialization mode), feeds at step k the inputs the master connected
into taff (master/experiment/connections.py) as row k of the time series recorded them (the row of time
t_k + h, written after the step with the values every unit produced during it), and reads the
estimates and the discrete outputs after every step.  The values go as repr(float), so
the comparison is exact (NaN equals NaN).  A scenario whose faults change telecommands during the
run is not replayed (the telecommands are set once, as start values).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

from master.experiment.connections import GROUND, inputs_of
from master.experiment.plan import RunPlan
from master.experiment.scenario import STEP_S, Scenario, load_scenario
from master.results.timeseries import csv_records
from taff_fmu.interface import ROE

ESTIMATES = tuple(f"roe_est_{n}" for n in ROE)
DISCRETE = ("cmd_id", "fsm_inplane_state", "fsm_outofplane_state", "filter_converged", "nav_flags")
OUTPUTS = (*ESTIMATES, *DISCRETE)
"""What the host reads after every step, in this order (after the time)."""


@dataclass(frozen=True)
class Replay:
    plan: Path
    inputs: Path
    output_kinds: tuple[str, ...]  # "real", "integer" or "boolean" per name of OUTPUTS


def read_rows(run_dir: Path) -> list[dict]:
    """The run's time series as text, one dict per step (:func:`master.results.timeseries.csv_records`: exact)."""
    return list(csv_records(run_dir))


def write_replay(out_dir: Path, fmu_dir: Path, scenario: Scenario, rows: list[dict], steps: int | None = None) -> Replay:
    """PLAN and INPUTS of the C host (its header comment) for the first ``steps`` rows (all by default)."""
    from fmpy import read_model_description

    steps = len(rows) if steps is None else steps
    md = read_model_description(str(fmu_dir))
    variables = {v.name: v for v in md.modelVariables}
    lines = [f"fmu {Path(fmu_dir).resolve()} {md.coSimulation.modelIdentifier} {md.guid}", f"step {STEP_S!r} {steps}"]
    run_plan = RunPlan.from_scenario(scenario)
    for name, value in run_plan.start_values["taff"].items():
        v = variables[name]
        text = repr(float(value)) if v.type == "Real" else str(value) if v.type == "String" else str(int(value))
        lines.append(f"set {v.type.lower()} {v.valueReference} {text}")
    feeds = [c for c in inputs_of("taff", run_plan.connections()) if c.src_unit != GROUND]  # a recorded run: the units' outputs only
    lines += [f"input {variables[c.dst].type.lower()} {variables[c.dst].valueReference}" for c in feeds]
    kinds = tuple(variables[n].type.lower() for n in OUTPUTS)
    lines += [f"output {kind} {variables[n].valueReference}" for kind, n in zip(kinds, OUTPUTS)]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plan, inputs = out_dir / "plan.txt", out_dir / "inputs.txt"
    plan.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with open(inputs, "w", encoding="utf-8") as f:
        for row in rows[:steps]:
            f.write(" ".join(row[c.src] for c in feeds) + "\n")
    return Replay(plan, inputs, kinds)


def same_float(a: float, b: float) -> bool:
    """Exactly equal, NaN equal to NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))


def compare(outputs_file: Path, rows: list[dict], kinds: tuple[str, ...] | None = None) -> list[str]:
    """Differences between the host's OUTPUTS file and the master's ``rows`` (one per step); [] when identical."""
    table = [line.split() for line in Path(outputs_file).read_text(encoding="utf-8").splitlines()]
    problems = [] if len(table) == len(rows) else [f"{len(table)} output rows for {len(rows)} recorded steps"]
    n = min(len(table), len(rows))
    table, rows = table[:n], rows[:n]
    if [float(t[0]) for t in table] != [float(r["time"]) for r in rows]:
        problems.append("the times differ")
    for j, name in enumerate(OUTPUTS, start=1):
        real = kinds[j - 1] == "real" if kinds else name in ESTIMATES
        bad = [k for k, (t, r) in enumerate(zip(table, rows))
               if not (same_float(float(t[j]), float(r[name])) if real else int(t[j]) == int(r[name]))]
        if bad:
            k = bad[0]
            problems.append(f"{name} differs at {len(bad)} steps, first at t = {rows[k]['time']} s: "
                            f"host {table[k][j]}, master {rows[k][name]}")
    return problems


def _prepare(run_dir: Path, out_dir: Path, fmu: Path, steps: int | None) -> int:
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    scenario = load_scenario(summary["scenario"])
    fmu_dir = out_dir / "taff_fmu"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(fmu_dir)
    replay = write_replay(out_dir, fmu_dir, scenario, read_rows(run_dir), steps)
    print(f"{replay.plan}\n{replay.inputs}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m master.export.native_replay", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    prepare = sub.add_parser("prepare", help="write the FMU, PLAN and INPUTS for the C host from a run directory")
    prepare.add_argument("run_dir", type=Path)
    prepare.add_argument("--out", type=Path, required=True)
    prepare.add_argument("--fmu", type=Path, default=None, help="default: fmus/taff.fmu (built if stale)")
    prepare.add_argument("--steps", type=int, default=None, help="replay only the first STEPS steps (default: all)")
    check = sub.add_parser("check", help="compare the host's OUTPUTS with the run's time series")
    check.add_argument("run_dir", type=Path)
    check.add_argument("outputs", type=Path)
    check.add_argument("--steps", type=int, default=None, help="the replay had only the first STEPS steps")
    args = parser.parse_args(argv)
    if args.command == "prepare":
        from master.fmutools.build import ensure_built

        return _prepare(args.run_dir, args.out, args.fmu or ensure_built("taff"), args.steps)
    rows = read_rows(args.run_dir)[:args.steps]
    problems = compare(args.outputs, rows)
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 1
    print(f"{len(rows)} steps: {', '.join(OUTPUTS)} identical to the master's")
    return 0


if __name__ == "__main__":
    sys.exit(main())
