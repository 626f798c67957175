"""modelDescription.xml post-processing: units, output dependencies, min/max, InitialUnknowns.

Pure (standard library XML only, no build, no FMI call): pythonfmu writes neither units nor
dependencies nor ``InitialUnknowns``, so its FMUs fail ``fmpy validate`` and look
all-feedthrough to a master.  :func:`postprocess_model_description` adds them from the unit's
interface (:mod:`fmu_support.interface`).  This module, with the unit packages, is what an
FMU's build stamp hashes (``master/fmutools/build.py``): editing the build's command line or messages
rebuilds nothing.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.etree import ElementTree as ET


class ModelDescriptionError(ValueError):
    """The unit's metadata does not fit its modelDescription.xml; the message lists every problem."""


BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
"""The exponents of an FMI 2.0 ``BaseUnit`` (fmi2Unit.xsd), in schema order."""

_UNIT_SYMBOLS: dict[str, tuple[dict[str, int], float]] = {
    **{b: ({b: 1}, 1.0) for b in BASE_UNITS},
    "g": ({"kg": 1}, 1e-3),
    "km": ({"m": 1}, 1e3),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "deg": ({"rad": 1}, 0.017453292519943295),
}
"""Unit symbols a unit string may be built from: base-unit exponents and factor to SI."""

_TOKEN = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


def parse_unit(unit: str) -> tuple[dict[str, int], float]:
    """Base-unit exponents and factor of a unit string like ``"m/s2"``, ``"kg.m2"``, ``"deg"`` or ``"1"``.

    Grammar: ``numerator[/denominator]``, each a ``.``- or ``*``-separated product of
    symbols with optional integer exponents (``m2``, ``s-1``); ``"1"`` is dimensionless.

    >>> parse_unit("m/s2")
    ({'m': 1, 's': -2}, 1.0)
    """
    parts = unit.split("/")
    if not unit or len(parts) > 2:
        raise ValueError(f"cannot parse unit {unit!r}")
    exps: dict[str, int] = {}
    factor = 1.0
    for sign, part in zip((1, -1), parts):
        if part == "1":
            continue
        for token in re.split(r"[.*]", part):
            m = _TOKEN.match(token)
            if not m or m.group(1) not in _UNIT_SYMBOLS:
                raise ValueError(f"cannot parse unit {unit!r}: unknown symbol {token!r} "
                                 f"(known: {', '.join(_UNIT_SYMBOLS)}, or '1')")
            power = sign * int(m.group(2) or 1)
            base, f = _UNIT_SYMBOLS[m.group(1)]
            factor *= f ** power
            for b, e in base.items():
                exps[b] = exps.get(b, 0) + e * power
    return {b: exps[b] for b in BASE_UNITS if exps.get(b)}, factor


# --------------------------------------------------------------------------- modelDescription.xml

_DEFAULT_VARIABILITY = "continuous"

_XS_DOUBLE_SPECIALS = {"nan": "NaN", "inf": "INF", "+inf": "INF", "-inf": "-INF"}
"""pythonfmu writes Python's ``nan``/``inf``; XML Schema's xs:double spells them ``NaN``/``INF``/``-INF``."""


def _effective_initial(causality: str, variability: str, initial: str | None) -> str | None:
    """FMI 2.0 sec. 2.2.7: the ``initial`` a variable has when the attribute is absent."""
    if initial is not None:
        return initial
    if causality in ("parameter",) or variability == "constant":
        return "exact"
    if causality in ("calculatedParameter", "output", "local"):
        return "calculated"
    return None  # input, independent


def postprocess_model_description(xml: bytes, *, units: Mapping[str, str],
                                  dependencies: Mapping[str, Sequence[str]],
                                  bounds: Mapping[str, tuple[float | None, float | None]] | None = None) -> bytes:
    """Add units, output dependencies and InitialUnknowns to a pythonfmu ``modelDescription.xml``.

    - Real ``start``/``min``/``max``/``nominal`` written by Python as ``nan``/``inf``/``-inf``
      are respelled ``NaN``/``INF``/``-INF`` (xs:double; pythonfmu 0.7 writes ``f"{x:.16g}"``);
    - every Real variable gets ``unit=`` from ``units`` (one ``UnitDefinitions/Unit`` per
      distinct unit, with its ``BaseUnit``); a Real variable without a unit, a unit for a
      variable that does not exist or is not Real, or an unparsable unit is an error;
    - ``ModelStructure/Outputs`` lists every output (index order) with ``dependencies`` =
      the sorted 1-based ``ScalarVariable`` indices of ``dependencies[output]`` (FMI 2.0
      sec. 2.2.8: at communication points the knowns of a co-simulation FMU are its
      inputs); every output needs an entry and every entry must name inputs;
    - ``ModelStructure/InitialUnknowns`` lists, in index order, the outputs whose
      ``initial`` is ``approx``/``calculated`` and the calculated parameters.  Their
      knowns in Initialization Mode are inputs and variables with ``initial="exact"``:
      an output is declared to depend on its direct inputs and (conservatively) on
      every parameter; a calculated parameter on every parameter;
    - ``bounds`` (optional) gives ``min``/``max`` of Real and Integer variables (None: not
      written); a bound for an unknown, non-numeric variable, or one its start value violates,
      is an error.

    All problems are collected and raised together as one :class:`ModelDescriptionError`.
    """
    root = ET.fromstring(xml)
    if root.get("fmiVersion") != "2.0":
        raise ModelDescriptionError(f"expected an FMI 2.0 modelDescription.xml, got fmiVersion={root.get('fmiVersion')!r}")
    model_variables = root.find("ModelVariables")
    svs = model_variables.findall("ScalarVariable") if model_variables is not None else []
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    by_name = {sv.get("name"): sv for sv in svs}

    def type_elem(sv):
        return next(iter(sv))

    def causality(sv):
        return sv.get("causality", "local")

    problems: list[str] = []

    # units
    for name, unit in units.items():
        if name not in by_name:
            problems.append(f"units name {name!r}, which is not a variable of the FMU")
        elif type_elem(by_name[name]).tag != "Real":
            problems.append(f"units give {name!r} a unit, but it is {type_elem(by_name[name]).tag} "
                            "(only Real variables carry a unit in FMI 2.0)")
    unit_defs: dict[str, tuple[dict[str, int], float]] = {}
    for sv in svs:
        name = sv.get("name")
        if type_elem(sv).tag != "Real":
            continue
        if name not in units:
            problems.append(f"Real variable {name!r} ({causality(sv)}) has no unit "
                            "(use '1' for a dimensionless quantity)")
            continue
        try:
            unit_defs[units[name]] = parse_unit(units[name])
        except ValueError as e:
            problems.append(f"variable {name!r}: {e}")

    # dependencies
    outputs = [sv for sv in svs if causality(sv) == "output"]
    for name, deps in dependencies.items():
        if name not in by_name:
            problems.append(f"dependencies name {name!r}, which is not a variable of the FMU")
        elif causality(by_name[name]) != "output":
            problems.append(f"dependencies name {name!r}, which is not an output "
                            f"(causality={causality(by_name[name])})")
        for dep in deps:
            if dep not in by_name:
                problems.append(f"dependencies[{name!r}] name unknown input {dep!r}")
            elif causality(by_name[dep]) != "input":
                problems.append(f"dependencies[{name!r}] name {dep!r}, which is not an input "
                                f"(causality={causality(by_name[dep])})")
    for sv in outputs:
        if sv.get("name") not in dependencies:
            problems.append(f"output {sv.get('name')!r} has no entry in the dependencies "
                            "(use [] for an output that depends on no input directly)")
    # bounds
    for name, (lo, hi) in (bounds or {}).items():
        sv = by_name.get(name)
        if sv is None:
            problems.append(f"bounds name {name!r}, which is not a variable of the FMU")
            continue
        kind = type_elem(sv).tag
        if kind not in ("Real", "Integer"):
            problems.append(f"bounds given for {name!r}, which is {kind} (only Real and Integer have min/max)")
            continue
        start = type_elem(sv).get("start")
        if start is not None and start.lower() not in _XS_DOUBLE_SPECIALS:
            x = float(start)
            if (lo is not None and x < lo) or (hi is not None and x > hi):
                problems.append(f"variable {name!r}: start {start} outside [{lo}, {hi}]")
    if problems:
        raise ModelDescriptionError("modelDescription.xml post-processing failed:\n  " + "\n  ".join(problems))

    # apply: unit attributes, xs:double spellings, UnitDefinitions (after ModelExchange/CoSimulation)
    for sv in svs:
        if type_elem(sv).tag == "Real":
            real = type_elem(sv)
            real.set("unit", units[sv.get("name")])
            for attr in ("start", "min", "max", "nominal"):
                if real.get(attr) is not None:
                    real.set(attr, _XS_DOUBLE_SPECIALS.get(real.get(attr).lower(), real.get(attr)))
    for name, (lo, hi) in (bounds or {}).items():
        elem = type_elem(by_name[name])
        for attr, value in (("min", lo), ("max", hi)):
            if value is not None:
                elem.set(attr, repr(float(value)) if elem.tag == "Real" else str(int(value)))
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    if unit_defs:
        unit_defs_elem = ET.Element("UnitDefinitions")
        for unit in sorted(unit_defs):
            exps, factor = unit_defs[unit]
            attrib = {b: str(e) for b, e in exps.items()}
            if factor != 1.0:
                attrib["factor"] = repr(factor)
            ET.SubElement(ET.SubElement(unit_defs_elem, "Unit", name=unit), "BaseUnit", attrib)
        position = max((i + 1 for i, child in enumerate(root) if child.tag in ("ModelExchange", "CoSimulation")),
                       default=0)
        root.insert(position, unit_defs_elem)

    # ModelStructure
    parameters = [index[sv.get("name")] for sv in svs if causality(sv) == "parameter"]
    for old in root.findall("ModelStructure"):
        root.remove(old)
    structure = ET.SubElement(root, "ModelStructure")
    if outputs:
        outputs_elem = ET.SubElement(structure, "Outputs")
        for sv in outputs:
            deps = sorted({index[d] for d in dependencies[sv.get("name")]})
            ET.SubElement(outputs_elem, "Unknown", index=str(index[sv.get("name")]),
                          dependencies=" ".join(map(str, deps)))
    initial_unknowns = []
    for sv in svs:
        cz = causality(sv)
        init = _effective_initial(cz, sv.get("variability", _DEFAULT_VARIABILITY), sv.get("initial"))
        if cz == "output" and init in ("approx", "calculated"):
            deps = sorted({index[d] for d in dependencies[sv.get("name")]} | set(parameters))
        elif cz == "calculatedParameter":
            deps = sorted(parameters)
        else:
            continue
        initial_unknowns.append((index[sv.get("name")], deps))
    if initial_unknowns:
        iu_elem = ET.SubElement(structure, "InitialUnknowns")
        for i, deps in initial_unknowns:
            ET.SubElement(iu_elem, "Unknown", index=str(i), dependencies=" ".join(map(str, deps)))

    for elem in root.iter():  # re-indent from scratch
        if elem.text is not None and not elem.text.strip():
            elem.text = None
        if elem.tail is not None and not elem.tail.strip():
            elem.tail = None
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def read_model_structure(fmu: Path) -> dict[str, dict]:
    """Per variable name: ``{"unit", "type", "causality", "dependencies": [names] | None,
    "initial_dependencies", "min", "max"}`` of a built FMU.

    Read straight from ``modelDescription.xml`` (dependencies resolved from indices to
    names), for tests and reports.
    """
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    svs = root.find("ModelVariables").findall("ScalarVariable")
    def bound(elem, attr):
        text = elem.get(attr)
        return None if text is None else (int(text) if elem.tag == "Integer" else float(text))

    info = {sv.get("name"): {"unit": next(iter(sv)).get("unit"), "type": next(iter(sv)).tag,
                             "causality": sv.get("causality", "local"), "dependencies": None,
                             "initial_dependencies": None, "min": bound(next(iter(sv)), "min"),
                             "max": bound(next(iter(sv)), "max")}
            for sv in svs}
    names = [sv.get("name") for sv in svs]
    structure = root.find("ModelStructure")
    for section, key in (("Outputs", "dependencies"), ("InitialUnknowns", "initial_dependencies")):
        for unknown in structure.findall(f"{section}/Unknown"):
            deps = unknown.get("dependencies")
            info[names[int(unknown.get("index")) - 1]][key] = (
                None if deps is None else [names[int(i) - 1] for i in deps.split()])
    return info


