"""The FMI value exchange: fmu_support.slave.ValueTables against pythonfmu's own get/set, and the
master's FmuUnit.set_changed.

pythonfmu 0.7's C layer turns each item of the list a slave's ``get_real`` / ``get_integer`` /
``get_boolean`` returns into the FMI value with ``PyFloat_AsDouble``, ``PyLong_AsLong`` and
``PyObject_IsTrue`` (PySlaveInstance.cpp); the same C functions are called here through
``ctypes.pythonapi``, so "the same FMI values" below is what the master receives, bit for bit.
"""

from __future__ import annotations

import ctypes
import struct
from types import SimpleNamespace

import pytest
from pythonfmu import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

from master.engine.fmi import FmuUnit, Port, UnitError

pytestmark = pytest.mark.fmu

_AS_DOUBLE = ctypes.pythonapi.PyFloat_AsDouble
_AS_DOUBLE.restype, _AS_DOUBLE.argtypes = ctypes.c_double, (ctypes.py_object,)
_AS_LONG = ctypes.pythonapi.PyLong_AsLong
_AS_LONG.restype, _AS_LONG.argtypes = ctypes.c_long, (ctypes.py_object,)
_IS_TRUE = ctypes.pythonapi.PyObject_IsTrue
_IS_TRUE.restype, _IS_TRUE.argtypes = ctypes.c_int, (ctypes.py_object,)

_KINDS = (Real, Integer, Boolean)


def _fmi(kind, items: list) -> list:
    """What pythonfmu's C layer makes of a returned list (the FMI values, Reals as their bytes)."""
    assert type(items) is list, "the C layer reads the result with PyList_GetItem"
    if kind is Real:
        return [struct.pack("<d", _AS_DOUBLE(x)) for x in items]
    if kind is Integer:
        assert all(isinstance(x, int) for x in items), "PyLong_AsLong refuses a float"
        return [_AS_LONG(x) for x in items]
    return [_IS_TRUE(x) for x in items]


def _vrs(slave, kind, causality: str | None = None) -> list[int]:
    return [vr for vr, v in slave.vars.items() if isinstance(v, kind) and (causality is None or v.causality.name == causality)]


def _gnss():
    from gnss_fmu.gnss_slave import Gnss
    from tests.test_gnss_model import _set_truth, circular_truth

    s = Gnss(instance_name="gnss")
    s.setup_experiment(0.0)
    _set_truth(s, circular_truth(0.0))
    s.exit_initialization_mode()
    for k in range(3):
        _set_truth(s, circular_truth(10.0 * (k + 1)))
        assert s.do_step(10.0 * k, 10.0)
    return s


def _taff():
    from taff_fmu.taff_slave import Taff

    s = Taff(instance_name="taff")
    s.exit_initialization_mode()
    assert s.do_step(0.0, 10.0)  # NaN navigation (the inputs' defaults): flags set, nothing commanded
    return s


def _orbit():
    from orbit_fmu.orbit_slave import Orbit

    s = Orbit(instance_name="orbit")
    s.exit_initialization_mode()
    assert s.init_error == ""
    assert s.do_step(0.0, 10.0)
    return s


@pytest.mark.parametrize("make", [_gnss, _taff, _orbit], ids=["gnss", "taff", "orbit"])
def test_tables_give_pythonfmus_values(make):
    slave = make()
    for kind in _KINDS:
        name = f"get_{kind.__name__.lower()}"
        tables, own = getattr(slave, name), getattr(Fmi2Slave, name)
        lists = [_vrs(slave, kind), _vrs(slave, kind, "output"), _vrs(slave, kind, "input"), list(reversed(_vrs(slave, kind)))]
        lists += [[vr] for vr in _vrs(slave, kind)]
        for vrs in lists:
            for _ in range(2):  # the first call prepares the table, the second uses it
                assert _fmi(kind, tables(vrs)) == _fmi(kind, own(slave, vrs)), (kind.__name__, vrs)


def test_tables_set_what_pythonfmu_sets():
    a, b = _taff(), _taff()
    for kind, value in ((Real, lambda i: 0.5 + i), (Integer, lambda i: i), (Boolean, lambda i: i % 2 == 0)):
        vrs = [vr for vr in _vrs(a, kind) if a.vars[vr].setter is not None]
        values = [value(i) for i in range(len(vrs))]
        getattr(a, f"set_{kind.__name__.lower()}")(vrs, values)
        getattr(Fmi2Slave, f"set_{kind.__name__.lower()}")(b, vrs, values)
        for vr in vrs:
            name = a.vars[vr].name
            assert type(getattr(a, name)) is type(getattr(b, name)) and getattr(a, name) == getattr(b, name), name
    assert _fmi(Real, a.get_real(_vrs(a, Real))) == _fmi(Real, b.get_real(_vrs(b, Real)))


def test_tables_refuse_a_reference_of_another_type_as_pythonfmu_does():
    s = _taff()
    integer = _vrs(s, Integer)[0]
    with pytest.raises(TypeError):
        s.get_real([integer])
    with pytest.raises(TypeError):
        s.set_real([_vrs(s, Real)[0], integer], [1.0, 2.0])
    with pytest.raises(TypeError):
        s.get_boolean([integer])


def test_tables_see_values_written_after_they_were_prepared():
    s = _taff()
    vrs = _vrs(s, Real, "output")
    before = s.get_real(vrs)
    s.__dict__[s.vars[vrs[0]].name] = -0.0
    after = s.get_real(vrs)
    assert struct.pack("<d", after[0]) == struct.pack("<d", -0.0) and after[1:] == before[1:]


# ----------------------------------------------------------------------------- the master's side
def _stub_unit(statuses: list[int]):
    """An FmuUnit without an FMU: its port's fmi2SetReal records the values and answers ``statuses``."""
    calls: list[list[float]] = []

    def set_real(_component, _vr, n, values):
        calls.append(values[:n])
        return statuses.pop(0) if statuses else 0

    unit = SimpleNamespace(name="stub", time_s=0.0, messages=[], fmu=SimpleNamespace(component=1))
    unit.failed = lambda fname, status, variables=(): FmuUnit.failed(unit, fname, status, variables)
    port = Port(("a", "b"), [0, 1], "Real", {"fmi2GetReal": None, "fmi2SetReal": set_real})
    return unit, port, calls


def test_set_changed_sets_only_changed_bits():
    unit, port, calls = _stub_unit([])
    for values in ([1.0, 2.0], [1.0, 2.0], [1.0, 3.0], [-0.0, 3.0], [0.0, 3.0], [0.0, 3.0], [float("nan"), 3.0], [float("nan"), 3.0]):
        FmuUnit.set_changed(unit, port, values)
    # unchanged: not set again; -0.0 and 0.0 differ in their bits; a NaN's bits equal themselves
    assert [[struct.pack("<d", x) for x in c] for c in calls] == [[struct.pack("<d", x) for x in v] for v in (
        [1.0, 2.0], [1.0, 3.0], [-0.0, 3.0], [0.0, 3.0], [float("nan"), 3.0])]
    port.sent = None  # what FmuUnit does after a state restore or a set by name
    FmuUnit.set_changed(unit, port, [float("nan"), 3.0])
    assert len(calls) == 6


def test_set_changed_retries_after_a_failed_set():
    unit, port, calls = _stub_unit([3])
    with pytest.raises(UnitError, match="fmi2SetReal"):
        FmuUnit.set_changed(unit, port, [1.0, 2.0])
    FmuUnit.set_changed(unit, port, [1.0, 2.0])
    assert len(calls) == 2
