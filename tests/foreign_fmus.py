"""FMUs that are not the project's, for the bring-your-own-FMU tests (``taff check-fmu``, ``--fmu``).

- :func:`build_hold` builds ``tests/foreign/hold_taff.py`` (a flight software that estimates
  nothing and never commands) with pythonfmu in a subprocess of its own, then mends its
  modelDescription.xml as any pythonfmu user must (:func:`mend_pythonfmu_xml`: the units of its
  Real variables, which pythonfmu 0.7 does not write, and NaN start values spelled as the FMI
  schema's xs:double wants them; ``taff check-fmu`` refuses the FMU as pythonfmu writes it);
- :func:`rewrite_model_description` copies an FMU with its modelDescription.xml edited (an FMU
  that does not conform: a variable removed, a type changed, Model Exchange only);
- :func:`replace_member` copies an FMU with one file of its archive replaced (a modified TAFF);
- :func:`corrupt` copies an FMU cut short (not a zip archive any more).

    python tests/foreign_fmus.py hold runs/hold.fmu     # the README's example FMU
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from xml.etree import ElementTree as ET

HOLD_SLAVE = Path(__file__).resolve().parent / "foreign" / "hold_taff.py"
BUILD_TIMEOUT_S = 300.0


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"_foreign_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mend_pythonfmu_xml(xml: bytes, units: dict[str, str]) -> bytes:
    """pythonfmu's modelDescription.xml with ``unit=`` on each Real variable named in ``units``,
    their UnitDefinitions (m, m/s, s) and a start ``nan`` written ``NaN`` (xs:double)."""
    root = ET.fromstring(xml)
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        if units.get(sv.get("name")):
            real.set("unit", units[sv.get("name")])
        if real.get("start", "").lower() == "nan":
            real.set("start", "NaN")
    base = {"m": {"m": "1"}, "m/s": {"m": "1", "s": "-1"}, "s": {"s": "1"}}
    definitions = ET.Element("UnitDefinitions")
    for name in sorted(set(units.values()) - {""}):
        ET.SubElement(ET.SubElement(definitions, "Unit", name=name), "BaseUnit", base[name])
    children = list(root)
    where = next(k for k, child in enumerate(children) if child.tag == "CoSimulation") + 1
    root.insert(where, definitions)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def replace_member(src: Path, dst: Path, name: str, data: bytes) -> Path:
    """A copy of the FMU ``src`` at ``dst`` with the archive member ``name`` holding ``data``."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item.filename, data if item.filename == name else zin.read(item.filename))
    return dst


def build_hold(dest: Path) -> Path:
    """Build the "hold" flight-software FMU into ``dest`` (pythonfmu in a subprocess; a few seconds)."""
    dest = Path(dest)
    with tempfile.TemporaryDirectory(prefix="hold-fmu-") as tmp:
        proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(HOLD_SLAVE), "-d", tmp],
                              capture_output=True, text=True, timeout=BUILD_TIMEOUT_S, cwd=tmp)
        built = Path(tmp) / "HoldTaff.fmu"
        if proc.returncode != 0 or not built.is_file():
            raise RuntimeError(f"pythonfmu build of {HOLD_SLAVE.name} failed: {proc.stderr or proc.stdout}")
        with zipfile.ZipFile(built) as zf:
            xml = zf.read("modelDescription.xml")
        units = {name: unit for name, type_, *_rest in _load(HOLD_SLAVE).VARIABLES for unit in [_rest[2]] if type_ == "Real"}
        return replace_member(built, dest, "modelDescription.xml", mend_pythonfmu_xml(xml, units))


def rewrite_model_description(src: Path, dst: Path, edit: Callable[[ET.Element], None]) -> Path:
    """A copy of the FMU ``src`` at ``dst`` whose modelDescription.xml ``edit`` changed in place."""
    with zipfile.ZipFile(src) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    edit(root)
    return replace_member(Path(src), Path(dst), "modelDescription.xml", ET.tostring(root, encoding="UTF-8", xml_declaration=True))


def corrupt(src: Path, dst: Path) -> Path:
    """A copy of ``src`` cut to half its length: not a readable zip archive."""
    data = Path(src).read_bytes()
    Path(dst).write_bytes(data[: len(data) // 2])
    return Path(dst)


def variable(root: ET.Element, name: str) -> ET.Element:
    """The ScalarVariable ``name`` of a modelDescription root."""
    return next(sv for sv in root.iter("ScalarVariable") if sv.get("name") == name)


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "hold":
        sys.exit("usage: python tests/foreign_fmus.py hold OUT.fmu")
    print(build_hold(Path(sys.argv[2])))
