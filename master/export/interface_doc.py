"""docs/interfaces.md, generated: every variable of the three FMUs by its full name, the scenario
keys, the connection table, the time-series columns and the summary keys.

    python -m master.export.interface_doc            # print it
    python -m master.export.interface_doc --write    # write docs/interfaces.md
    python -m master.export.interface_doc --check    # exit 1 when docs/interfaces.md is stale

Everything comes from the units' interfaces (``<package>/interface.py``), the scenario schema
(:mod:`master.experiment.schema`), the connection table (:mod:`master.experiment.connections`), the fault kinds
(:mod:`master.experiment.faults`), the derived columns (:mod:`master.truth.geometry`) and the summary keys
(:mod:`master.results.summary`); a test
fails when the file differs from what this module generates.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from master import REPO_ROOT
from fmu_support.interface import INPUT, OUTPUT, PARAMETER, Var
from master.experiment.connections import CONNECTIONS, UNIT_ORDER
from master.experiment.faults import COMMON_KEYS, KINDS
from master.results.summary import SUMMARY_KEYS
from master.experiment.schema import INTERFACES, SCHEMA, STEP_S
from master.truth.geometry import DERIVED
from taff_fmu.interface import Flag

DOC_PATH = REPO_ROOT / "docs" / "interfaces.md"

_PACKAGE = {"orbit": "orbit_fmu", "gnss": "gnss_fmu", "taff": "taff_fmu"}


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "NaN" if math.isnan(v) else f"{v:.10g}"
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _range(v: Var) -> str:
    if v.choices:
        return "one of " + ", ".join(f'"{c}"' for c in v.choices)
    return v.range.describe(integer=v.type == "Integer") if v.range is not None else ("any finite" if v.type in ("Real", "Integer") else "")


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(_cell(c) for c in r) + " |" for r in rows)]


def _fed_from() -> dict[tuple[str, str], str]:
    return {(c.dst_unit, c.dst): f"{c.src_unit}.`{c.src}`" + (f" ({c.group})" if c.group.startswith("apriori") else "") for c in CONNECTIONS}


def _unit_section(unit: str) -> list[str]:
    interface = INTERFACES[unit]
    fed = _fed_from()
    lines = [f"## fmus/{unit}.fmu (package `{_PACKAGE[unit]}`, `{_PACKAGE[unit]}/interface.py`)", ""]
    params = interface.of(PARAMETER)
    lines += [f"Parameters ({len(params)}; set before initialisation; a scenario sets them in the section named; an FMU run in"
              " this unit's place may lack any, unless the scenario sets it):", ""]
    lines += _table(("name", "type", "unit", "default", "allowed", "scenario", "meaning"),
                    [(f"`{v.name}`", v.type, v.unit, _value(v.default), _range(v), f"[{v.section}]" if v.section else "derived", v.description)
                     for v in params])
    inputs = interface.of(INPUT)
    lines += ["", f"Inputs ({len(inputs)}; \"required\": an FMU run in this unit's place must have it, else it is not fed):", ""]
    lines += _table(("name", "type", "unit", "start", "allowed", "from", "required", "meaning"),
                    [(f"`{v.name}`", v.type, v.unit, _value(v.default), _range(v) if v.section else "",
                      f"master, [{v.section}]" if v.section else fed.get((unit, v.name), "(not connected)"),
                      "yes" if v.required else "no", v.description)
                     for v in inputs])
    outputs = interface.of(OUTPUT)
    n_inputs = len(inputs)
    lines += ["", f"Outputs ({len(outputs)}; also the time-series columns of that name; every one required of an FMU run in"
              " this unit's place):", ""]

    def depends(v: Var) -> str:
        if not v.depends:
            return "none"
        if len(v.depends) == n_inputs:
            return "every input"
        return ", ".join(f"`{d}`" for d in v.depends)

    lines += _table(("name", "type", "unit", "direct feedthrough from", "meaning"),
                    [(f"`{v.name}`", v.type, v.unit, depends(v), v.description) for v in outputs])
    if unit == "taff":
        lines += ["", "Bits of `nav_flags` (`taff_fmu.interface.Flag`; docs/taff.md says when each is raised): "
                  + ", ".join(f"`{f.name}` {f.value}" for f in Flag if f.value) + "."]
    return lines + [""]


def _master_sections() -> list[str]:
    lines = ["## Scenario keys of the master", "",
             "Beside the unit sections above (`[orbit]`, `[gnss]`, `[taff]`, `[telecommands]`), a scenario holds:", ""]
    rows = []
    for section in ("scenario", "ground", "montecarlo", "units"):
        rows += [(f"[{section}]", f"`{v.name}`", v.type, v.unit if v.type == "Real" else "", _range(v), v.description)
                 for v in SCHEMA[section].values()]
    lines += _table(("section", "key", "type", "unit", "allowed", "meaning"), rows)
    kinds = ", ".join(f"`{k}`" + (f" (target {'/'.join(s.targets)})" if s.targets else "") + (f" ({', '.join(s.keys)})" if s.keys else "")
                      for k, s in KINDS.items())
    lines += ["", f"and `[[faults]]` tables (docs/faults.md): keys {', '.join(f'`{k}`' for k in COMMON_KEYS)} and by kind: {kinds};"
              " a `telecommand` fault sets any `tc_*` input (type-checked only: a refused value is what it tests)."
              " `extends = \"<base>\"` at the top of a file: the base's keys plus the file's.", ""]
    return lines


def _connections() -> list[str]:
    lines = ["## Connection table (`master/experiment/connections.py`)", "",
             f"{len(CONNECTIONS)} rows; checked against the interfaces above when the module is imported."
             " A scenario's `[ground]` may cut the `apriori_*` rows of a satellite.", ""]
    return lines + _table(("from", "to", "group"), [(f"{c.src_unit}.`{c.src}`", f"{c.dst_unit}.`{c.dst}`", c.group) for c in CONNECTIONS]) + [""]


def _time_series() -> list[str]:
    outputs = sum(len(INTERFACES[u].of(OUTPUT)) for u in UNIT_ORDER)
    lines = ["## A run's time series and summary (`master/truth/geometry.py`, `master/results/summary.py`)", "",
             f"`timeseries/` (Parquet; `taff export-csv` for a CSV): `time` (s since `epoch_utc`), then the outputs of orbit,"
             f" gnss and taff in the order of their tables above ({outputs} columns; each with its unit and meaning in the"
             f" field metadata, Integers as int32, Booleans as bool), then the columns the master derives from the truth:", ""]
    lines += _table(("column", "unit", "meaning"), [(f"`{name}`", unit, meaning) for name, (unit, meaning) in DERIVED.items()])
    lines += ["", "`summary.json`:", ""]
    lines += _table(("key", "meaning"), [(f"`{k}`", v) for k, v in SUMMARY_KEYS.items()])
    return lines + [""]


def generate() -> str:
    """The text of docs/interfaces.md."""
    total = sum(len(INTERFACES[u]) for u in UNIT_ORDER)
    lines = [
        "# Interface control: variables of the three FMUs",
        "",
        "Generated by `python -m master.export.interface_doc --write` from the units' interfaces; do not edit by hand"
        " (a test fails when this file is stale).",
        "",
        "Names are lower snake case `<who>_<quantity>_<frame>_<axis>`, who in {leader, chaser}, frame in"
        " {eci (GCRF), ecef (ITRF), rtn (Hill frame of the satellite named)}. `time` is seconds since the"
        " scenario epoch `epoch_utc`. SI units everywhere. The ranges are those each unit enforces at"
        " initialisation and the scenario loader checks before any FMU starts; FMI `min`/`max` in each"
        f" modelDescription.xml carry the finite ends. {total} variables in all.",
        "",
    ]
    for unit in UNIT_ORDER:
        lines += _unit_section(unit)
    lines += _connections()
    lines += _master_sections()
    lines += _time_series()
    lines += [
        "## Timing",
        "",
        f"The master steps orbit -> gnss -> taff at t_k = t0 + k h, h = {STEP_S:g} s. At step k the orbit unit"
        " integrates [t_k, t_k+1] with the command inputs taff produced at the end of step k-1; a command"
        " whose burn would start before t_k is refused (reported, never executed). TAFF therefore issues a"
        " command `tc_cmd_lead_time` before its epoch. gnss and taff see this step's orbit and gnss outputs:"
        " at `fmi2DoStep(t_k, h)` taff's inputs are the solutions of t_k + h and its outputs the estimates at t_k + h.",
        "",
        "## Faults on the wires",
        "",
        "Faults map onto the names above and nothing else: the gnss parameters `isl_outages`,"
        " `<who>_rx_outages`, `<who>_outlier_windows`, `<who>_outlier_rtn_*`; the taff inputs `tc_*` (set by"
        " the master at `start_s`, restored at `end_s`); and, on the wires, the connections `<who>_nav_*`"
        " (gnss -> taff), `cmd_*` (taff -> orbit) and `apriori_<who>_man_*` (orbit -> taff), whose values the"
        " master replaces during the window (`master/experiment/faults.py`); the link faults hold back or drop"
        " the taff unit's outputs as the master receives them.",
        "",
        *_link_section(),
    ]
    return "\n".join(lines)


def _link_section() -> list[str]:
    """The hardware-in-the-loop link's packets (``taff_target/layout.py``) and the timing record."""
    from master.results.timing import COLUMNS
    from taff_target.layout import packet_table

    lines = ["## The hardware-in-the-loop link (`taff_target/layout.py`; docs/hil.md)", "",
             "CCSDS Space Packets (CCSDS 133.0-B-2) over TCP between a client (`taff run --target`, the standalone FMU) and"
             " `taff target`: 6-byte primary header, no secondary header, one APID per stream, a 14-bit sequence count per"
             " APID and direction, messages above 65536 bytes segmented. Each packet data field is a message: a service"
             " code, then its body; the FMU values travel as the blocks below, generated from the taff unit's interface.", "",
             packet_table().rstrip("\n"), "",
             "## A run's timing record (`master/results/timing.py`)", "",
             "`timing/` beside `timeseries/` (Parquet, written the same way), kept out of the time series that the byte-identity"
             " and equivalence checks compare:", ""]
    lines += _table(("column", "unit", "meaning"), [(f"`{c.name}`", c.unit, c.description) for c in COLUMNS])
    return lines + [""] + _events_section()


def _events_section() -> list[str]:
    """A run's events file (``master/results/events.py``)."""
    from master.results.events import COLUMNS as EVENT_COLUMNS

    lines = ["## A run's events (`master/results/events.py`)", "",
             "`events.parquet` beside `timeseries/`: one row per event the flight software raised (docs/taff.md, Events), "
             "rewritten whole whenever the time series writes a part, so a stopped run keeps its events up to its last part "
             "(`taff events DIR`, `master.api.load(DIR).events()`):", ""]
    lines += _table(("column", "unit", "meaning"), [(f"`{name}`", unit, meaning) for name, unit, meaning in EVENT_COLUMNS])
    return lines + [""]


HIL_DOC_PATH = DOC_PATH.with_name("hil.md")
PACKET_TABLE_BEGIN = "<!-- packet table: generated by python -m master.export.interface_doc --write -->"
PACKET_TABLE_END = "<!-- end of the packet table -->"


def hil_doc(text: str) -> str:
    """docs/hil.md's ``text`` with the packet table between its markers made anew (taff_target/layout.py)."""
    from taff_target.layout import packet_table

    begin, end = text.index(PACKET_TABLE_BEGIN) + len(PACKET_TABLE_BEGIN), text.index(PACKET_TABLE_END)
    return text[:begin] + "\n\n" + packet_table() + "\n" + text[end:]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m master.export.interface_doc",
                                     description="Generate docs/interfaces.md (and docs/hil.md's packet table).")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--write", action="store_true", help=f"write {DOC_PATH.name}")
    group.add_argument("--check", action="store_true", help=f"exit 1 when {DOC_PATH.name} differs from the generated text")
    args = parser.parse_args(argv)
    text = generate()
    hil = HIL_DOC_PATH.read_text(encoding="utf-8")
    if args.write:
        DOC_PATH.write_text(text, encoding="utf-8")
        HIL_DOC_PATH.write_text(hil_doc(hil), encoding="utf-8")
        return 0
    if args.check:
        stale = DOC_PATH.read_text(encoding="utf-8") != text or hil != hil_doc(hil)
        if stale:
            print(f"{DOC_PATH} is stale: run python -m master.export.interface_doc --write", file=sys.stderr)
        return int(stale)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
