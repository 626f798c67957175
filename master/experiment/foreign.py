"""Whether an FMU can run in a unit's place: ``taff check-fmu UNIT FILE.fmu``, and the check
``taff run --fmu UNIT=FILE.fmu`` (or a scenario's ``[units]``) makes before anything starts.

The FMU's zip and modelDescription.xml are read (fmpy, schema-validated), nothing is extracted
or instantiated, and compared with the unit's interface (``<package>/interface.py``, the same
:class:`~fmu_support.interface.Var` objects the project's own FMU is built from):

- every output and every required input (:attr:`Var.required`) present, with the interface's
  type and causality, a variability the master can use (a parameter ``fixed`` or ``tunable``:
  set before initialisation; an input or output ``discrete`` or ``continuous``: the master
  sets and reads them at each 10 s communication point, a zero-order hold either way) and, for
  a Real, the interface's unit (the same name, or one of the same base units and factor);
- an input that is not required and missing is not fed (the a-priori maneuvers, the
  telecommands); a parameter the scenario sets and the FMU lacks is a problem, one the master
  derives (the seeds) is not set;
- a scenario key the FMU has but whose start value differs from the interface's default is set
  to the interface's default by the testbed (one scenario is one experiment, whatever FMU runs);
- the FMU's own variables unknown to the interface are listed (parameters keep their start
  values, inputs are never fed, outputs not recorded);
- the capabilities the master relies on: FMI 2.0 Co-Simulation with a binary for this platform,
  driven at a fixed 10 s step (``canHandleVariableCommunicationStepSize`` is not needed);
  ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` for the checkpoints (optional: without
  them no checkpoint is written and the run cannot be resumed);
- Python code that the testbed's process would not run: a pythonfmu FMU runs in the master's
  interpreter and imports its modules by name from its ``resources/``, so a package or slave
  module named like one of the project's (``taff_fmu``, ``fmu_support``, ``taff_slave``, ...), which
  the testbed has imported already, would run the project's copy instead of the FMU's.  Such code
  must be the project's byte for byte (the project's own FMU, copied, is); otherwise it is a
  problem (rename the package).

:func:`check_fmu` returns an :class:`FmuCheck`: the rows of the table, the problems (one line
each) and what the run plan needs (which inputs are not fed, which defaults to set).
"""

from __future__ import annotations

import hashlib
import math
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmu_support.interface import INPUT, OUTPUT, PARAMETER, REAL, Var
from master.fmutools.build import REPO_ROOT, SHARED_PACKAGE, UNITS, files_of
from master.experiment.connections import CONNECTIONS
from master.fmutools.model_description import BASE_UNITS, parse_unit
from master.results.provenance import shown_path
from master.experiment.schema import INTERFACES, STEP_S

FITS, PROBLEM, NOTE = "fits", "PROBLEM", "note"
"""Verdicts of a row: it fits, it stops the FMU from running in the testbed, or worth knowing."""

USABLE_VARIABILITY = {PARAMETER: ("fixed", "tunable"), INPUT: ("discrete", "continuous"), OUTPUT: ("discrete", "continuous")}
"""Variabilities the master can use, by causality (module docstring)."""


class UnitRefused(ValueError):
    """An FMU given for a unit cannot run in the testbed; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclass(frozen=True)
class Row:
    """One line of the table: a variable or a capability, what the testbed expects, what the FMU has."""

    item: str
    expected: str
    found: str
    verdict: str
    remark: str = ""


@dataclass(frozen=True)
class FmuCheck:
    """The result of :func:`check_fmu` (module docstring)."""

    unit: str
    path: Path
    sha256: str
    rows: tuple[Row, ...]
    guid: str = ""
    model_name: str = ""
    generation_tool: str = ""
    variables: frozenset[str] = frozenset()
    """Names of the FMU's variables."""
    not_fed: tuple[str, ...] = ()
    """Inputs of the interface the FMU does not have: the testbed does not feed them."""
    not_set: tuple[str, ...] = ()
    """Start values the master derives (seeds) for which the FMU has no variable."""
    defaults_set: Mapping[str, Any] = field(default_factory=dict)
    """Interface defaults the testbed sets because the FMU's start value differs from them."""
    can_checkpoint: bool = False
    """canGetAndSetFMUstate and canSerializeFMUstate: checkpoints and ``--resume``."""

    @property
    def problems(self) -> list[str]:
        """One line per problem: ``"<item>: <why>"``."""
        return [f"{r.item}: {r.remark}" for r in self.rows if r.verdict == PROBLEM]

    @property
    def ok(self) -> bool:
        return not self.problems

    def identity(self) -> dict[str, Any]:
        """Which FMU this is: path, GUID, sha256, model name, generation tool."""
        return {"fmu": shown_path(self.path), "guid": self.guid, "sha256": self.sha256, "model_name": self.model_name,
                "generation_tool": self.generation_tool}

    def checkpoint_blocker(self) -> str:
        """Why runs with this FMU write no checkpoint ("" when they do)."""
        if self.can_checkpoint:
            return ""
        return (f"the {self.unit} unit's FMU {self.path.name} cannot get, set and serialize its state "
                "(canGetAndSetFMUstate, canSerializeFMUstate): no checkpoints, the run cannot be resumed")

    def table(self) -> str:
        """The rows as an aligned text table, with a heading naming the FMU."""
        head = (f"{self.path}: {self.model_name or '?'}, GUID {self.guid or '?'}, sha256 {self.sha256}"
                + (f", made by {self.generation_tool}" if self.generation_tool else ""))
        cells = [("variable / capability", "testbed expects", "FMU has", "verdict")]
        cells += [(r.item, r.expected, r.found, r.verdict + (f": {r.remark}" if r.remark else "")) for r in self.rows]
        widths = [max(len(c[k]) for c in cells) for k in range(3)]
        lines = [head, ""]
        for k, c in enumerate(cells):
            lines.append("  ".join(c[j].ljust(widths[j]) for j in range(3)) + "  " + c[3])
            if k == 0:
                lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 7)
        return "\n".join(lines)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def fmu_identity(path: Path) -> dict[str, Any]:
    """Path (:func:`shown_path`), GUID, sha256, model name and generation tool of an FMU (the project's own included)."""
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=False)
    return {"fmu": shown_path(path), "guid": md.guid, "sha256": file_sha256(Path(path)), "model_name": md.modelName,
            "generation_tool": md.generationTool or ""}


# --------------------------------------------------------------------------- variables

def _describe(causality: str, type_: str, variability: str, unit: str) -> str:
    return " ".join(p for p in (causality, type_, variability, unit) if p)


def _var_unit(v) -> str:
    """The unit of an fmpy ModelVariable: its own, else its declared type's."""
    if v.unit:
        return v.unit
    declared = getattr(v, "declaredType", None)
    return (getattr(declared, "unit", None) or "") if declared is not None else ""


def _base(name: str, definitions: Mapping[str, Any]) -> tuple[dict[str, int], float] | None:
    """Base-unit exponents and factor of a unit name: its UnitDefinitions entry, else parsed."""
    unit = definitions.get(name)
    if unit is not None and unit.baseUnit is not None:
        b = unit.baseUnit
        if b.offset:
            return None
        exps = {k: int(getattr(b, k)) for k in BASE_UNITS if getattr(b, k)}
        return exps, float(b.factor)
    try:
        return parse_unit(name)
    except ValueError:
        return None


def same_unit(expected: str, found: str, definitions: Mapping[str, Any]) -> bool:
    """Whether the FMU's unit ``found`` is the interface's ``expected``: the same name, or the same
    base units and factor (``"m.s-1"`` is ``"m/s"``; ``"km"`` is not ``"m"``)."""
    if found == expected:
        return True
    if not found:
        return False
    a, b = _base(expected, {}), _base(found, definitions)
    return a is not None and b is not None and a[0] == b[0] and math.isclose(a[1], b[1], rel_tol=1e-12)


def _typed_start(v) -> Any:
    """The start value of an fmpy ModelVariable as a Python value of its type (None when absent)."""
    text = v.start
    if text is None:
        return None
    try:
        if v.type == "Real":
            return float(text)
        if v.type == "Integer":
            return int(text)
        if v.type == "Boolean":
            return str(text).lower() in ("true", "1")
    except ValueError:
        return None
    return str(text)


START_REL_TOL = 1e-15
"""Two Real start values this close are one: XML starts are written to 16 significant digits
(pythonfmu writes 3.2640000000000002 as 3.264)."""


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=START_REL_TOL)
    return a == b


def _value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, (float, str)) else str(x)


def _mismatch(spec: Var, v, definitions: Mapping[str, Any]) -> list[str]:
    """What does not fit in a variable the FMU has under the interface's name."""
    why = []
    if v.type != spec.type:
        why.append(f"type {v.type}, the interface's is {spec.type}")
    if v.causality != spec.causality:
        why.append(f"causality {v.causality}, the interface's is {spec.causality}")
    elif v.variability not in USABLE_VARIABILITY[spec.causality]:
        article = "an" if spec.causality[0] in "aeiou" else "a"
        why.append(f"variability {v.variability}: the master needs {article} {spec.causality} to be "
                   f"{' or '.join(USABLE_VARIABILITY[spec.causality])}")
    if spec.type == REAL and v.type == REAL and not same_unit(spec.unit, _var_unit(v), definitions):
        found = _var_unit(v)
        why.append(f"unit {found!r}, the interface's is {spec.unit!r}" if found else f"no unit, the interface's is {spec.unit!r}")
    return why


def _variable_rows(unit: str, md, start_values: Mapping[str, Any]) -> tuple[list[Row], dict[str, Any]]:
    interface = INTERFACES[unit]
    feeds = {c.src: f"{c.dst_unit}.{c.dst}" for c in CONNECTIONS if c.src_unit == unit}
    fed_by = {c.dst: f"{c.src_unit}.{c.src}" for c in CONNECTIONS if c.dst_unit == unit}
    fmu_vars = {v.name: v for v in md.modelVariables}
    definitions = {u.name: u for u in md.unitDefinitions}
    rows: list[Row] = []
    out: dict[str, Any] = {"not_fed": [], "not_set": [], "defaults_set": {}}
    for spec in interface:
        expected = _describe(spec.causality, spec.type, spec.variability, spec.unit)
        v = fmu_vars.get(spec.name)
        sets = spec.name in start_values
        if v is None:
            if spec.causality == OUTPUT:
                wired = f"; it feeds {feeds[spec.name]}" if spec.name in feeds else ""
                rows.append(Row(spec.name, expected, "-", PROBLEM, f"missing (an output the testbed records{wired})"))
            elif spec.causality == INPUT and spec.required:
                source = f", fed from {fed_by[spec.name]}" if spec.name in fed_by else ""
                rows.append(Row(spec.name, expected, "-", PROBLEM, f"missing (a required input{source})"))
            elif spec.causality == INPUT:
                out["not_fed"].append(spec.name)
                said = f" (the scenario sets {_value(start_values[spec.name])})" if sets else ""
                rows.append(Row(spec.name, expected + " (optional)", "-", NOTE, f"not in the FMU: not fed{said}"))
            elif sets and spec.section:
                rows.append(Row(spec.name, expected, "-", PROBLEM,
                                f"the scenario sets [{spec.section}] {spec.name} = {_value(start_values[spec.name])}, "
                                "the FMU has no such parameter"))
            elif sets:
                out["not_set"].append(spec.name)
                rows.append(Row(spec.name, expected, "-", NOTE, "not in the FMU: the master's value is not set"))
            else:
                rows.append(Row(spec.name, expected, "-", NOTE, "not in the FMU: a scenario that sets it is refused"
                                if spec.section else "not in the FMU"))
            continue
        found = _describe(v.causality, v.type, v.variability, _var_unit(v) if v.type == REAL else "")
        why = _mismatch(spec, v, definitions)
        if why:
            rows.append(Row(spec.name, expected, found, PROBLEM, "; ".join(why)))
            continue
        remark = ""
        if spec.section and not sets:
            start = _typed_start(v)
            if not _same_value(start, spec.default):
                out["defaults_set"][spec.name] = spec.default
                remark = f"start {_value(start)}, the interface's default {_value(spec.default)}: the testbed sets it"
        rows.append(Row(spec.name, expected, found, NOTE if remark else FITS, remark))
    for v in md.modelVariables:
        if v.name in interface or v.causality not in (PARAMETER, INPUT, OUTPUT):
            continue
        found = _describe(v.causality, v.type, v.variability, _var_unit(v) if v.type == REAL else "")
        what = {PARAMETER: f"unknown to the testbed: keeps its start value {v.start}",
                INPUT: f"unknown to the testbed: never fed, keeps its start value {v.start}",
                OUTPUT: "unknown to the testbed: not recorded"}[v.causality]
        rows.append(Row(v.name, "-", found, NOTE, what))
    return rows, out


# --------------------------------------------------------------------------- capabilities

def _capability_rows(md, names: set[str]) -> tuple[list[Row], bool]:
    """Rows of the co-simulation capabilities; returns (rows, can checkpoint)."""
    import fmpy

    rows = [Row("FMI version", "2.0", md.fmiVersion or "-", FITS if md.fmiVersion == "2.0" else PROBLEM,
                "" if md.fmiVersion == "2.0" else "the master drives FMI 2.0 FMUs")]
    cs = md.coSimulation
    if cs is None:
        kind = "Model Exchange only" if md.modelExchange is not None else "neither Co-Simulation nor Model Exchange"
        rows.append(Row("Co-Simulation", "CoSimulation element", kind, PROBLEM,
                        f"{kind}: the master runs Co-Simulation FMUs (fmi2DoStep); it has no solver for a Model Exchange FMU"))
        return rows, False
    rows.append(Row("Co-Simulation", "CoSimulation element", f"modelIdentifier {cs.modelIdentifier}", FITS))
    binary = f"binaries/{fmpy.platform}/{cs.modelIdentifier}{fmpy.sharedLibraryExtension}"
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})
    rows.append(Row(f"binary for {fmpy.platform}", binary, "present" if binary in names else f"missing (platforms: {', '.join(platforms) or 'none'})",
                    FITS if binary in names else PROBLEM, "" if binary in names else "no binary this machine can load"))
    stated = md.defaultExperiment.stepSize if md.defaultExperiment is not None else None
    step_found = f"DefaultExperiment stepSize {stated}" if stated else "no default step"
    multiple = True
    if stated:
        try:
            ratio = STEP_S / float(stated)
            multiple = ratio >= 1.0 - 1e-9 and abs(ratio - round(ratio)) < 1e-9
        except (ValueError, ZeroDivisionError):
            multiple = False
    rows.append(Row("communication step", f"fixed {STEP_S:g} s (variable step not needed)", step_found, FITS if multiple else NOTE,
                    "" if multiple else f"{STEP_S:g} s is not a whole number of its default steps: it may refuse fmi2DoStep"))
    state = bool(cs.canGetAndSetFMUstate and cs.canSerializeFMUstate)
    found = f"canGetAndSetFMUstate {str(bool(cs.canGetAndSetFMUstate)).lower()}, canSerializeFMUstate {str(bool(cs.canSerializeFMUstate)).lower()}"
    rows.append(Row("state get/set, serialize", "optional: checkpoints, --resume", found, FITS if state else NOTE,
                    "" if state else "no checkpoint is written: a run with it cannot be resumed"))
    if cs.canBeInstantiatedOnlyOncePerProcess:
        rows.append(Row("instances per process", "one per run", "canBeInstantiatedOnlyOncePerProcess true", NOTE,
                        "one run per process (taff faults and montecarlo workers run several)"))
    if cs.needsExecutionTool:
        rows.append(Row("execution tool", "none provided", "needsExecutionTool true", NOTE,
                        "it must find its tool at run time (a pythonfmu FMU: the testbed's Python and the packages it imports)"))
    return rows, state


# --------------------------------------------------------------------------- Python code of the FMU

def _project_sources() -> dict[str, dict[str, Path]]:
    """Top-level names the testbed's process imports from this repository (its packages and the
    project FMUs' slave modules) -> {path under resources/: the repository's file}."""
    out: dict[str, dict[str, Path]] = {}
    for package in (*(spec.package for spec in UNITS.values()), SHARED_PACKAGE, "master"):
        root = REPO_ROOT / package
        out[package] = {f"resources/{package}/{p.relative_to(root).as_posix()}": p for p in files_of(root)}
    for spec in UNITS.values():
        out[spec.slave_module] = {f"resources/{spec.slave_module}.py": spec.slave_file}
    return out


def _shadow_rows(zf: zipfile.ZipFile, names: set[str]) -> list[Row]:
    """A row per top-level Python package or module of ``resources/`` that bears a project name."""
    rows = []
    for name, ours in _project_sources().items():
        theirs = {n for n in names if n == f"resources/{name}.py" or n.startswith(f"resources/{name}/")}
        theirs = {n for n in theirs if not n.endswith("/") and "__pycache__" not in n and not n.endswith(".pyc")}
        if not theirs:
            continue
        what = f"resources/{name}" + ("/" if any(n.startswith(f"resources/{name}/") for n in theirs) else ".py")
        differ = sorted(n for n in theirs if n not in ours or zf.read(n) != ours[n].read_bytes())
        differ += sorted(n for n, p in ours.items() if n not in theirs and p.suffix == ".py")
        if differ:
            rows.append(Row(what, f"not the testbed's {name}, or byte for byte it", f"{len(differ)} file(s) differ, e.g. {differ[0]}", PROBLEM,
                            f"this process imports the testbed's own {name}, and pythonfmu would run that, not the FMU's: "
                            "rename the package (or module)"))
        else:
            rows.append(Row(what, f"not the testbed's {name}, or byte for byte it", "the testbed's, byte for byte", FITS))
    return rows


# --------------------------------------------------------------------------- the check

def check_fmu(unit: str, path: str | Path, *, start_values: Mapping[str, Any] | None = None) -> FmuCheck:
    """The FMU at ``path`` against ``unit``'s interface (module docstring).

    ``start_values``: what the run plan would set on the unit before initialisation (a
    scenario's keys and the master's seeds); without them only the interface is checked.
    Never raises for a bad FMU: every problem is a row.
    """
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError

    if unit not in INTERFACES:
        raise ValueError(f"unknown unit {unit!r} (units: {', '.join(INTERFACES)})")
    path = Path(path)
    start_values = dict(start_values or {})

    def refused(item: str, why: str, sha: str = "") -> FmuCheck:
        return FmuCheck(unit, path, sha, (Row(item, "an FMI 2.0 FMU", "-", PROBLEM, why),))

    if not path.is_file():
        return refused("file", f"no such file {path}")
    sha = file_sha256(path)
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            code_rows = _shadow_rows(zf, names)
    except (zipfile.BadZipFile, OSError) as exc:
        return refused("zip archive", f"cannot be read as a zip archive ({exc}): corrupt, or not an FMU", sha)
    if "modelDescription.xml" not in names:
        return refused("modelDescription.xml", "missing from the archive", sha)
    try:
        md = read_model_description(str(path), validate=True)
    except ValidationError as exc:
        rows = tuple(Row("modelDescription.xml", "valid against the FMI schema", "-", PROBLEM, p) for p in exc.problems)
        return FmuCheck(unit, path, sha, rows)
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions on unreadable XML
        return refused("modelDescription.xml", f"cannot be read: {exc}", sha)
    capability_rows, state = _capability_rows(md, names)
    variable_rows, plan = _variable_rows(unit, md, start_values)
    return FmuCheck(
        unit=unit, path=path, sha256=sha, rows=(*capability_rows, *code_rows, *variable_rows), guid=md.guid or "",
        model_name=md.modelName or "", generation_tool=md.generationTool or "",
        variables=frozenset(v.name for v in md.modelVariables), not_fed=tuple(plan["not_fed"]),
        not_set=tuple(plan["not_set"]), defaults_set=dict(plan["defaults_set"]), can_checkpoint=state,
    )


__all__ = ["FITS", "NOTE", "PROBLEM", "FmuCheck", "Row", "UnitRefused", "check_fmu", "file_sha256", "fmu_identity", "same_unit"]
