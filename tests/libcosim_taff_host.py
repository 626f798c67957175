"""Drive ``fmus/taff.fmu`` alone under libcosimpy (the Open Simulation Platform's engine) from a
recorded time series; a stand-alone script, run in its own process by tests/test_external_host.py.

    python tests/libcosim_taff_host.py SPEC.json RESULT.json

SPEC.json holds ``fmu`` (path), ``csv`` (a run's time series exported as CSV), ``step_s`` (10.0), ``steps``,
``initial`` {variable: value} (parameters and telecommands, set before initialisation, as the
master sets them), ``inputs`` {taff input: csv column} (the master's connections into taff) and
``outputs`` [taff outputs to record].  Timing, as in the fmpy master: at step k the FMU's
do_step(t_k, h) sees the inputs recorded in the row of time t_k + h (the row is written after the
step, with the values every unit produced during it).  RESULT.json gets ``outputs`` {name: [value
after step k]}, ``times`` and ``taff_fmu_file`` and ``fmu_support_file``: where the FMU's Python packages were imported from.

This script imports nothing of the project (only libcosimpy and the standard library), and it
runs in its own process because every pythonfmu FMU in a process shares that process's Python
interpreter: inside the test process ``taff_fmu`` is already imported from the source tree, so
the FMU would silently run the project's package instead of the copy it carries.
"""

from __future__ import annotations

import csv
import json
import sys

from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

NS_PER_S = 1_000_000_000


def _parse(kind: CosimVariableType, text: str):
    """A CSV cell (written with repr(float), ints, 0/1 booleans) as the FMU type."""
    if kind == CosimVariableType.REAL:
        return float(text)
    if kind == CosimVariableType.INTEGER:
        return int(text)
    if kind == CosimVariableType.BOOLEAN:
        return bool(int(text))
    raise ValueError(f"unsupported input type {kind} for value {text!r}")


def run(spec: dict) -> dict:
    log_output_level(CosimLogLevel.WARNING)
    h_ns = int(round(spec["step_s"] * NS_PER_S))
    execution = CosimExecution.from_step_size(step_size=h_ns)
    slave = CosimLocalSlave(fmu_path=spec["fmu"], instance_name="taff")
    index = execution.add_local_slave(local_slave=slave)
    if index < 0:
        raise RuntimeError(f"libcosim refused {spec['fmu']}")
    variables = {v.name.decode(): (v.reference, CosimVariableType(v.type)) for v in execution.slave_variables(index)}
    missing = [n for n in (*spec["initial"], *spec["inputs"], *spec["outputs"]) if n not in variables]
    if missing:
        raise KeyError(f"taff.fmu has no variables {missing}")

    setters = {
        CosimVariableType.REAL: execution.real_initial_value,
        CosimVariableType.INTEGER: execution.integer_initial_value,
        CosimVariableType.BOOLEAN: execution.boolean_initial_value,
        CosimVariableType.STRING: execution.string_initial_value,
    }
    for name, value in spec["initial"].items():
        vr, kind = variables[name]
        cast = {CosimVariableType.REAL: float, CosimVariableType.INTEGER: int, CosimVariableType.BOOLEAN: bool, CosimVariableType.STRING: str}[kind]
        if not setters[kind](index, vr, cast(value)):
            raise RuntimeError(f"initial value {name} = {value!r} refused")

    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator=manipulator)
    override = {
        CosimVariableType.REAL: manipulator.slave_real_values,
        CosimVariableType.INTEGER: manipulator.slave_integer_values,
        CosimVariableType.BOOLEAN: manipulator.slave_boolean_values,
    }
    inputs_by_kind: dict[CosimVariableType, list[tuple[int, str]]] = {}
    for name, column in spec["inputs"].items():
        vr, kind = variables[name]
        inputs_by_kind.setdefault(kind, []).append((vr, column))
    outputs_by_kind: dict[CosimVariableType, list[tuple[int, str]]] = {}
    for name in spec["outputs"]:
        vr, kind = variables[name]
        outputs_by_kind.setdefault(kind, []).append((vr, name))
    readers = {
        CosimVariableType.REAL: observer.last_real_values,
        CosimVariableType.INTEGER: observer.last_integer_values,
        CosimVariableType.BOOLEAN: observer.last_boolean_values,
    }

    results: dict[str, list] = {name: [] for name in spec["outputs"]}
    times: list[float] = []
    with open(spec["csv"], newline="", encoding="utf-8") as f:
        rows = csv.DictReader(f)
        for k, row in zip(range(spec["steps"]), rows):
            for kind, ports in inputs_by_kind.items():
                if not override[kind](index, [vr for vr, _ in ports], [_parse(kind, row[c]) for _, c in ports]):
                    raise RuntimeError(f"override of {[c for _, c in ports]} refused at step {k}")
            if not execution.step():
                raise RuntimeError(f"libcosim step {k} (t = {k * spec['step_s']} s) failed: {execution.status()}")
            status = execution.status()
            times.append(status.current_time / NS_PER_S)
            for kind, ports in outputs_by_kind.items():
                for (_, name), value in zip(ports, readers[kind](index, [vr for vr, _ in ports])):
                    results[name].append(value)
    module, shared = sys.modules.get("taff_fmu"), sys.modules.get("fmu_support")
    return {"outputs": results, "times": times, "taff_fmu_file": getattr(module, "__file__", None),
            "fmu_support_file": getattr(shared, "__file__", None)}


def main(argv: list[str]) -> int:
    spec_path, result_path = argv
    with open(spec_path, encoding="utf-8") as f:
        spec = json.load(f)
    result = run(spec)
    with open(result_path, "w", encoding="utf-8") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
