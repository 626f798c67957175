"""The standalone TAFF FMU: ``fmus/taff.fmu``'s variables behind a small C library that links no Python.

:func:`build_standalone` makes an FMI 2.0 Co-Simulation FMU whose ``binaries/linux64/taff_standalone.so``
is ``master/fmutools/native/taff_standalone.c`` (with ``taff_sha256.c``), compiled here with the
project's C compiler (:func:`master.fmutools.native_loader.find_c_compiler`) against
``taff_link_layout.h``, which :func:`taff_target.layout.c_header` generates from the unit's interface
at every build.  The library keeps every value itself and runs the flight software in a process
of its own, the target (``taff_target``), over the link of :mod:`taff_target.layout` (docs in the C
file's header):

- ``resources/target/`` holds the target frozen with its interpreter and numpy (the folder of
  :func:`master.fmutools.freeze.freeze_target`, executable ``taff-target``) when ``frozen_target``
  is given: each instance starts its own at ``fmi2Instantiate`` and links to it there (fork + exec
  on a socketpair; a target that cannot start fails ``fmi2Instantiate``), one process per instance,
  ended by ``fmi2FreeInstance``;
- with the parameter ``target_address`` (``tcp://HOST:PORT`` of a running ``taff target``) it links
  over TCP instead, at ``fmi2ExitInitializationMode`` (FMI 2.0 sets parameters after
  ``fmi2Instantiate``, up to and in initialization mode); a target of its own is then stopped unused;
- without a frozen target the FMU is *link-only*: it needs ``target_address``, and without one its
  ``fmi2ExitInitializationMode`` fails with a message saying so.

``modelDescription.xml`` is taff.fmu's (the same variables, units, ModelStructure, InitialUnknowns)
with the modelIdentifier ``taff_standalone``, a GUID of its own (derived from taff.fmu's, the
interface digest and the C sources, so a rebuild of the same sources gives the same GUID),
``needsExecutionTool="false"``, the log categories ``taffLink`` (the link's own messages) and
``taffEvents`` (the flight software's events, as taff.fmu declares it) and the
String parameter ``target_address`` appended (value reference after the last variable).  The FMU is
then validated by ``fmpy validate`` and ``fmutool -check`` (:func:`master.fmutools.validation.validate_fmu`).

    from master.fmutools.standalone import build_standalone
    build_standalone(taff_fmu=Path("fmus/taff.fmu"), out=Path("fmus/taff-standalone.fmu"),
                     frozen_target=folder, work_dir=Path("build/standalone/shim"))
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
import time
import uuid
import zipfile
from pathlib import Path
from typing import Callable
from xml.etree import ElementTree as ET

from master.fmutools import native_loader
from master.fmutools.validation import fmutool_available, validate_fmu
from taff_fmu.events import LOG_CATEGORY, LOG_CATEGORY_DESCRIPTION

MODEL_IDENTIFIER = "taff_standalone"
NATIVE_DIR = Path(__file__).resolve().with_name("native")
SOURCE = NATIVE_DIR / "taff_standalone.c"
SHA256_SOURCE = NATIVE_DIR / "taff_sha256.c"
"""Included by SOURCE (one translation unit)."""
HEADER_NAME = "taff_link_layout.h"
TARGET_DIR = "resources/target"
TARGET_EXECUTABLE = "taff-target"
ADDRESS_VARIABLE = "target_address"
LOG_CATEGORIES = (
    ("logStatusWarning", "Log messages with fmi2Warning status."),
    ("logStatusDiscard", "Log messages with fmi2Discard status."),
    ("logStatusError", "Log messages with fmi2Error status."),
    ("logStatusFatal", "Log messages with fmi2Fatal status."),
    ("logAll", "Log all messages."),
    ("taffLink", "The link to the target: start, connection, loss, timing (the standalone FMU's own messages)."),
    (LOG_CATEGORY, LOG_CATEGORY_DESCRIPTION),
)
"""The FMU's log categories: pythonfmu's, the link's and the flight software's events' (taff.fmu's)."""
MAX_ZIPPED_BYTES = 40 * 1024 * 1024
"""The largest size of the FMU zipped, bytes (a larger one is built, and said)."""


class StandaloneBuildError(RuntimeError):
    """The standalone FMU could not be built; the message says why."""


def _guid(taff_guid: str) -> str:
    from taff_target.layout import INTERFACE_DIGEST

    h = hashlib.sha256(taff_guid.encode() + INTERFACE_DIGEST + SOURCE.read_bytes() + SHA256_SOURCE.read_bytes())
    return str(uuid.uuid5(uuid.NAMESPACE_URL, f"taff-standalone:{h.hexdigest()}"))


def model_description(xml: bytes, *, guid: str) -> bytes:
    """taff.fmu's ``modelDescription.xml`` made the standalone FMU's (module docstring)."""
    root = ET.fromstring(xml)
    root.set("guid", guid)
    root.set("description", (root.get("description", "") + " (standalone: the flight software runs in a target process of its own, "
                             "linked over CCSDS Space Packets; no Python on the host)").strip())
    cs = root.find("CoSimulation")
    if cs is None:
        raise StandaloneBuildError("taff.fmu's modelDescription.xml has no CoSimulation element")
    cs.attrib.clear()
    cs.attrib.update({"modelIdentifier": MODEL_IDENTIFIER, "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
                      "canInterpolateInputs": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
                      "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                      "providesDirectionalDerivative": "false"})
    categories = root.find("LogCategories")
    if categories is None:
        categories = ET.Element("LogCategories")
        root.insert(list(root).index(root.find("ModelVariables")), categories)
    for child in list(categories):
        categories.remove(child)
    for name, text in LOG_CATEGORIES:
        ET.SubElement(categories, "Category", {"name": name, "description": text})
    variables = root.find("ModelVariables")
    refs = [int(v.get("valueReference")) for v in variables]
    if any(v.get("name") == ADDRESS_VARIABLE for v in variables):
        raise StandaloneBuildError(f"taff.fmu has a variable {ADDRESS_VARIABLE} already")
    from taff_target.layout import INTERFACE

    if sorted(refs) != list(range(len(INTERFACE))) or [v.get("name") for v in variables] != [v.name for v in INTERFACE]:
        raise StandaloneBuildError("taff.fmu's variables are not the interface of this source tree (taff_fmu/interface.py): "
                                   "rebuild fmus/taff.fmu (taff build taff)")
    address = ET.SubElement(variables, "ScalarVariable", {
        "name": ADDRESS_VARIABLE, "valueReference": str(len(INTERFACE)),
        "description": "the target to run the flight software on: tcp://HOST:PORT (or HOST:PORT) of a running `taff target`; "
                       "empty: the target carried in resources/target/, started by the FMU (one process per instance)",
        "causality": "parameter", "variability": "fixed", "initial": "exact"})
    ET.SubElement(address, "String", {"start": ""})
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def compile_shim(out: Path, *, guid: str, work_dir: Path, cc: list[str] | None = None) -> Path:
    """Compile the shim into ``out`` (the header generated into ``work_dir``); checks it needs only libc."""
    from taff_target.layout import build_name, c_header

    work_dir.mkdir(parents=True, exist_ok=True)
    (work_dir / HEADER_NAME).write_text(c_header(), encoding="utf-8")
    cc = list(cc) if cc is not None else native_loader.find_c_compiler()
    build = f"{MODEL_IDENTIFIER} FMU ({build_name()})"
    cmd = [*cc, "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-std=c11", "-Wall", "-Wextra",
           f"-I{work_dir}", f"-I{NATIVE_DIR}", f"-DTAFF_GUID={native_loader._c_string(guid)}",
           f"-DTAFF_BUILD={native_loader._c_string(build)}", "-o", str(out), str(SOURCE)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=native_loader.COMPILE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise StandaloneBuildError(f"compiling {SOURCE.name} took longer than {native_loader.COMPILE_TIMEOUT_S:.0f} s") from None
    if proc.returncode != 0 or not out.is_file():
        raise StandaloneBuildError(f"compiling {SOURCE} failed (exit {proc.returncode}):\n    "
                                   + "\n    ".join((proc.stderr or proc.stdout).strip().splitlines()[-20:]))
    needed = needed_libraries(out)
    if needed is not None and any(not lib.startswith("libc.so") for lib in needed):
        raise StandaloneBuildError(f"{out.name} needs {', '.join(needed)}: it may link libc only")
    if b"libpython" in out.read_bytes():
        raise StandaloneBuildError(f"{out.name} names libpython")
    return out


def needed_libraries(library: Path) -> list[str] | None:
    """The DT_NEEDED entries of ``library`` (``readelf -d``), None without readelf."""
    readelf = shutil.which("readelf")
    if not readelf:
        return None
    proc = subprocess.run([readelf, "-d", str(library)], capture_output=True, text=True, timeout=60)
    return [line.split("[", 1)[1].split("]", 1)[0] for line in proc.stdout.splitlines() if "(NEEDED)" in line]


def _add_tree(zout: zipfile.ZipFile, folder: Path, prefix: str) -> int:
    """Every file under ``folder`` (links followed: a zip holds none) as ``prefix/...``, modes kept."""
    count = 0
    for path in sorted(folder.rglob("*")):
        if not path.is_file():
            continue
        info = zipfile.ZipInfo(f"{prefix}/{path.relative_to(folder).as_posix()}", date_time=(1980, 1, 1, 0, 0, 0))
        info.external_attr = (stat.S_IFREG | (path.stat().st_mode & 0o777)) << 16
        info.compress_type = zipfile.ZIP_DEFLATED
        zout.writestr(info, path.read_bytes())
        count += 1
    return count


def build_standalone(*, taff_fmu: Path, out: Path, frozen_target: Path | None, work_dir: Path,
                     log: Callable[[str], None] = print) -> Path:
    """Make the standalone FMU ``out`` from ``taff_fmu``'s model description and, when given, the
    frozen target folder (holding ``taff-target``); validate it; return ``out``."""
    t0 = time.monotonic()
    taff_fmu, out, work_dir = Path(taff_fmu), Path(out), Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    if frozen_target is not None:
        frozen_target = Path(frozen_target)
        exe = frozen_target / TARGET_EXECUTABLE
        if not exe.is_file() or not os.access(exe, os.X_OK):
            raise StandaloneBuildError(f"{frozen_target}: no executable {TARGET_EXECUTABLE} (the folder freeze_target made)")
    with zipfile.ZipFile(taff_fmu) as zf:
        xml = zf.read("modelDescription.xml")
    taff_guid = ET.fromstring(xml).get("guid", "")
    guid = _guid(taff_guid)
    new_xml = model_description(xml, guid=guid)
    binary = compile_shim(work_dir / f"{MODEL_IDENTIFIER}.so", guid=guid, work_dir=work_dir)
    part = work_dir / f"{out.name}.part"
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zout:
        zout.writestr("modelDescription.xml", new_xml)
        info = zipfile.ZipInfo(f"binaries/linux64/{MODEL_IDENTIFIER}.so", date_time=(1980, 1, 1, 0, 0, 0))
        info.external_attr = (stat.S_IFREG | 0o755) << 16
        info.compress_type = zipfile.ZIP_DEFLATED
        zout.writestr(info, binary.read_bytes())
        zout.writestr("documentation/taff_standalone.c", SOURCE.read_text(encoding="utf-8"))
        zout.writestr("documentation/" + HEADER_NAME, (work_dir / HEADER_NAME).read_text(encoding="utf-8"))
        files = _add_tree(zout, frozen_target, TARGET_DIR) if frozen_target is not None else 0
        if frozen_target is None:
            zout.writestr("resources/README.txt", "link-only standalone TAFF FMU: no target of its own; set the parameter "
                                                  "target_address to tcp://HOST:PORT of a running `taff target`.\n")
    problems = validate_fmu(part, require_fmutool=False)
    if problems:
        raise StandaloneBuildError("the standalone FMU does not validate:\n  " + "\n  ".join(problems))
    out.parent.mkdir(parents=True, exist_ok=True)
    os.replace(part, out)
    size = out.stat().st_size
    kind = f"with its target ({files} files from {frozen_target})" if frozen_target is not None else "link-only (no target)"
    log(f"built {out} {kind}: {size / 1e6:.1f} MB zipped, in {time.monotonic() - t0:.1f} s; passes fmpy validate"
        + (" and fmutool -check" if fmutool_available() else ""))
    if size > MAX_ZIPPED_BYTES:
        log(f"warning: {out} is {size / 1e6:.1f} MB zipped, above the {MAX_ZIPPED_BYTES / 1e6:.0f} MB an FMU carrying the flight software should stay under (docs/hosts.md)")
    return out


__all__ = ["ADDRESS_VARIABLE", "MODEL_IDENTIFIER", "StandaloneBuildError", "build_standalone", "compile_shim", "model_description"]
