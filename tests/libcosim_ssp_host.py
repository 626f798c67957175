"""Load an SSP file with libcosim's own SSP importer, step it, print chosen outputs as JSON.

    python tests/libcosim_ssp_host.py FILE.ssp STEPS UNIT:VARIABLE...

A stand-alone script run in its own process by tests/test_ssp.py (the pythonfmu FMUs inside must
not share the test process's interpreter, where the project's packages are already imported).
Prints ``{"slaves": [...], "time_s": t, "values": {"unit:variable": value}}`` on the last line.
libcosim steps with its fixed-step algorithm (all units step from the same communication point,
then exchange values), not the fmpy master's Gauss-Seidel order.
"""

from __future__ import annotations

import json
import sys

from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver


def main(argv: list[str]) -> int:
    ssp, steps, wanted = argv[0], int(argv[1]), argv[2:]
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    slaves = {s.name.decode(): s.index for s in execution.slave_infos()}
    if not execution.step(steps):
        raise RuntimeError(f"libcosim failed stepping {ssp}: {execution.status()}")
    readers = {
        CosimVariableType.REAL: observer.last_real_values,
        CosimVariableType.INTEGER: observer.last_integer_values,
        CosimVariableType.BOOLEAN: observer.last_boolean_values,
    }
    values = {}
    for item in wanted:
        unit, name = item.split(":", 1)
        index = slaves[unit]
        var = next(v for v in execution.slave_variables(index) if v.name.decode() == name)
        values[item] = readers[CosimVariableType(var.type)](index, [var.reference])[0]
    print(json.dumps({"slaves": sorted(slaves), "time_s": execution.status().current_time / 1e9, "values": values}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
