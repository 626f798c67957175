"""Export the testbed as an SSP 1.0 file (System Structure and Parameterization, Modelica
Association, 2019): ``taff export-ssp [SCENARIO] --out FILE.ssp``.

The file is a zip holding

- ``SystemStructure.ssd``: one system ``taff_testbed`` with the components ``orbit``, ``gnss`` and
  ``taff`` (sources ``resources/<unit>.fmu``), a connector for every input and output of each FMU
  (typed, with the unit its modelDescription.xml declares), the connections of the table in
  :mod:`master.experiment.connections` (the same rows the fmpy master uses, a-priori rows cut as the scenario
  says), a ``DefaultExperiment`` from 0 to the scenario's length, and an Open Simulation Platform
  annotation giving the fixed 10 s communication step;
- ``resources/<unit>.fmu``: the three FMUs the run plan names (:meth:`RunPlan.fmu_paths`: the
  project's builds, or a foreign FMU in a unit's place, copied unchanged, its inputs the testbed
  does not feed left unconnected);
- ``resources/<unit>.ssv``: each component's parameter values, bound to it by a
  ``ParameterBinding``: the run plan's start values of the unit (:attr:`RunPlan.start_values`,
  exactly what the fmpy master sets: the scenario's values, the derived seeds, the sensor faults,
  the initial telecommands with an exclusion-window fault's window).  Names are the FMU
  variable names, types those of the FMU, Reals written with ``repr`` so that they read back exactly.

Every XML document is validated against the SSP 1.0 schemas that fmpy ships
(``fmpy/ssp/schema``) before the file is written, and the result reads back with
``fmpy.ssp.ssd.read_ssd``.  Keys the scenario leaves out take the FMU's default and are not
written.  What the SSP does not carry: the master's Gauss-Seidel order orbit -> gnss -> taff
(SSP 1.0 has no place for it) and the derived columns of a run (true ROE, control error).
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any

from lxml import etree

from master.experiment.connections import GROUND, UNIT_ORDER
from master.experiment.plan import RunPlan
from master.experiment.schema import STEP_S
from master.fmutools.build import project_fmus

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
OSP_NS = "https://opensimulationplatform.com/SSP/1.0"
SYSTEM_NAME = "taff_testbed"
SSP_VERSION = "1.0"
GENERATION_TOOL = "taff export-ssp"


class SspExportError(ValueError):
    """The testbed cannot be written as SSP; the message names the unit and the variable."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmu_source(unit: str) -> str:
    return f"resources/{unit}.fmu"


def _ssv_source(unit: str) -> str:
    return f"resources/{unit}.ssv"




def _format_value(kind: str, value: Any, where: str) -> str:
    """An SSV value attribute: xs:double (exact repr), xs:int, xs:boolean or xs:string."""
    if kind == "Real":
        x = float(value)
        if not math.isfinite(x):
            raise SspExportError(f"{where}: {x!r} is not a finite Real")
        return repr(x)
    if kind == "Integer":
        if isinstance(value, bool) or int(value) != value:
            raise SspExportError(f"{where}: expected an Integer, got {value!r}")
        return str(int(value))
    if kind == "Boolean":
        if not isinstance(value, (bool, int)) or int(value) not in (0, 1):
            raise SspExportError(f"{where}: expected a Boolean, got {value!r}")
        return "true" if value else "false"
    if kind == "String":
        return str(value)
    raise SspExportError(f"{where}: unsupported FMU variable type {kind}")


def _parameter_set(unit: str, values: dict[str, Any], variables: dict) -> etree._Element:
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]}, version=SSP_VERSION, name=f"{unit}_parameters")
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for name, value in values.items():
        var = variables.get(name)
        if var is None:
            raise SspExportError(f"{unit}: scenario sets {name!r}, which is not a variable of {unit}.fmu")
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=name)
        etree.SubElement(p, _q("ssv", var.type), value=_format_value(var.type, value, f"{unit}.{name}"))
    return root


_BASE_FIELDS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


def _base(base_unit) -> tuple:
    return tuple(getattr(base_unit, k) for k in _BASE_FIELDS)


def _units_element(model_descriptions: dict) -> etree._Element | None:
    """ssd:Units: the union of the FMUs' UnitDefinitions (the same unit must mean the same thing)."""
    units: dict[str, Any] = {}
    for unit, md in model_descriptions.items():
        for u in md.unitDefinitions:
            if u.name in units and u.baseUnit is not None and units[u.name].baseUnit is not None:
                if _base(units[u.name].baseUnit) != _base(u.baseUnit):
                    raise SspExportError(f"{unit}: unit {u.name!r} is defined differently in two FMUs")
            units.setdefault(u.name, u)
    if not units:
        return None
    el = etree.Element(_q("ssd", "Units"))
    for name, u in units.items():
        ue = etree.SubElement(el, _q("ssc", "Unit"), name=name)
        b = u.baseUnit
        attrs = {}
        if b is not None:
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                if getattr(b, k):
                    attrs[k] = str(int(getattr(b, k)))
            if b.factor != 1.0:
                attrs["factor"] = repr(float(b.factor))
            if b.offset != 0.0:
                attrs["offset"] = repr(float(b.offset))
        etree.SubElement(ue, _q("ssc", "BaseUnit"), **attrs)
    return el


def system_structure(plan: RunPlan, model_descriptions: dict) -> tuple[etree._Element, dict[str, etree._Element]]:
    """The SystemStructure.ssd root and the parameter set of each unit, from the FMUs' model
    descriptions (fmpy ``ModelDescription`` by unit name) and the run plan."""
    scenario = plan.scenario
    root = etree.Element(
        _q("ssd", "SystemStructureDescription"),
        nsmap={"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"], "osp": OSP_NS},
        version=SSP_VERSION,
        name=scenario.name,
        description=scenario.description or scenario.name,
        generationTool=GENERATION_TOOL,
    )
    system = etree.SubElement(root, _q("ssd", "System"), name=SYSTEM_NAME,
                              description="orbit -> gnss -> taff closed loop (docs/design.md, data flow), fixed step 10 s")
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    parameter_sets: dict[str, etree._Element] = {}
    for unit in UNIT_ORDER:
        md = model_descriptions[unit]
        variables = {v.name: v for v in md.modelVariables}
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=unit, type="application/x-fmu-sharedlibrary",
                                source=_fmu_source(unit))
        connectors = etree.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output"):
                continue
            c = etree.SubElement(connectors, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            type_el = etree.SubElement(c, _q("ssc", v.type))
            if v.type == "Real" and v.unit:
                type_el.set("unit", v.unit)
        values = dict(plan.start_values[unit])
        if values:
            parameter_sets[unit] = _parameter_set(unit, values, variables)
            bindings = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
            etree.SubElement(bindings, _q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                             source=_ssv_source(unit))
    conns = etree.SubElement(system, _q("ssd", "Connections"))
    for c in (c for c in plan.connections() if c.src_unit != GROUND):  # the ground's telecommands are the master's
        for unit, name in ((c.src_unit, c.src), (c.dst_unit, c.dst)):
            if name not in {v.name for v in model_descriptions[unit].modelVariables}:
                raise SspExportError(f"{unit}: connection {c} names {name!r}, which is not a variable of {unit}.fmu")
        etree.SubElement(conns, _q("ssd", "Connection"), startElement=c.src_unit, startConnector=c.src,
                         endElement=c.dst_unit, endConnector=c.dst)
    units = _units_element(model_descriptions)
    if units is not None:
        root.append(units)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
                                  stopTime=repr(scenario.steps * STEP_S))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=repr(STEP_S))
    return root, parameter_sets


def _schema(name: str) -> etree.XMLSchema:
    import fmpy.ssp.ssd

    return etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.ssd.__file__), "schema", name))


def validate(root: etree._Element, schema_file: str, what: str) -> None:
    """Validate against one of the SSP 1.0 schemas shipped with fmpy; raises naming the errors."""
    schema = _schema(schema_file)
    if not schema.validate(root):
        errors = "; ".join(f"line {e.line}: {e.message}" for e in schema.error_log)
        raise SspExportError(f"{what} does not validate against {schema_file}: {errors}")


def export_ssp(plan: RunPlan, out: str | Path, *, fmu_paths: dict[str, Path] | None = None) -> Path:
    """Write the testbed of a run plan as the SSP file ``out``; returns its path.

    ``fmu_paths`` maps unit names to FMUs (default: the plan's, :meth:`RunPlan.fmu_paths`: a
    foreign FMU of the scenario's ``[units]`` in its unit's place, else the project's, built if stale).
    """
    from fmpy import read_model_description

    if fmu_paths is None:
        fmu_paths = plan.fmu_paths(project_fmus(plan.project_units()))
    model_descriptions = {unit: read_model_description(str(fmu_paths[unit])) for unit in UNIT_ORDER}
    root, parameter_sets = system_structure(plan, model_descriptions)
    validate(root, "SystemStructureDescription.xsd", "SystemStructure.ssd")
    for unit, ps in parameter_sets.items():
        validate(ps, "SystemStructureParameterValues.xsd", _ssv_source(unit))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True))
        for unit in UNIT_ORDER:
            zf.write(fmu_paths[unit], _fmu_source(unit), compress_type=zipfile.ZIP_STORED)
            if unit in parameter_sets:
                zf.writestr(_ssv_source(unit), etree.tostring(parameter_sets[unit], xml_declaration=True, encoding="UTF-8", pretty_print=True))
    tmp.replace(out)
    return out


__all__ = ["SspExportError", "export_ssp", "system_structure", "validate"]
