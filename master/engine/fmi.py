"""One FMU instance of the testbed, and the one place every FMI call goes through.

:class:`FmuUnit` wraps fmpy's ``FMU2Slave``: variables are addressed by name, values move
through pre-allocated ctypes arrays (:class:`Port`, whose fmi2Get*/fmi2Set* functions are
looked up once), and every call is checked as :meth:`FmuUnit.call` checks it: a status above
Warning becomes a :class:`UnitError` naming the unit, the FMI function, the simulation time,
the variables involved and the last messages the FMU logged.  Messages of the unit's event category (the flight software's
events) are kept apart, in :attr:`FmuUnit.events`, for the master to record.  :meth:`FmuUnit.close`
always terminates and frees the instance.
"""

from __future__ import annotations

import ctypes
import itertools
import shutil
import weakref
from collections import deque
from pathlib import Path
from typing import Any, Iterable, Mapping

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Boolean, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_CTYPE = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}
_calloc = ctypes.CDLL(None).calloc
_calloc.restype, _calloc.argtypes = ctypes.c_void_p, (ctypes.c_size_t, ctypes.c_size_t)
_free = ctypes.CDLL(None).free
_free.argtypes = (ctypes.c_void_p,)


_ENVIRONMENTS = itertools.count(1)
_LOGGING_UNITS: "weakref.WeakValueDictionary[int, FmuUnit]" = weakref.WeakValueDictionary()
"""Each instance's componentEnvironment -> its unit.  fmpy's logger proxy (which formats the
variadic message) keeps one Python logger for the process, the last one given to it; the
environment the FMU passes back says whose message it is."""


def _route_log(env, _instance, status, category, message) -> None:
    unit = _LOGGING_UNITS.get(env or 0)
    if unit is not None:
        unit._log(status, category, message)


def _text(message) -> str:
    return message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)


class UnitError(RuntimeError):
    """An FMU call failed: which unit, which call, at what simulation time, on which variables."""

    def __init__(self, unit: str, call: str, time_s: float, status: str, variables: Iterable[str] = (), messages: Iterable[str] = ()):
        self.unit, self.call, self.time_s, self.status = unit, call, time_s, status
        self.variables = tuple(variables)
        self.messages = tuple(messages)
        detail = f"; variables: {', '.join(self.variables)}" if self.variables else ""
        logged = f"; the unit logged: {' | '.join(self.messages)}" if self.messages else ""
        super().__init__(f"unit '{unit}' failed in {call} at t = {time_s:.1f} s: status {status}{detail}{logged}")


def port_type(unit: str, variables: Mapping[str, Any], names: tuple[str, ...], time_s: float) -> str:
    """The one FMI type of the variables ``names`` of a port (``variables``: the unit's, by name);
    an unknown name is a :class:`UnitError`, a mix of types a ValueError."""
    missing = [n for n in names if n not in variables]
    if missing:
        raise UnitError(unit, "port", time_s, "unknown variables", missing)
    kinds = {variables[n].type for n in names}
    if len(kinds) != 1:
        raise ValueError(f"{unit}: a port holds one type, got {kinds} for {names}")
    return kinds.pop()


class Port:
    """A fixed group of variables of one type, with its ctypes arrays allocated once and its
    FMI functions (``fmi2Get<kind>``, ``fmi2Set<kind>`` of ``functions``) looked up once."""

    def __init__(self, names: tuple[str, ...], vrs: list[int], kind: str, functions: Mapping[str, Any]):
        self.names = names
        self.kind = kind
        self.n = len(names)
        self.vr = (fmi2ValueReference * self.n)(*vrs)
        self.values = (_CTYPE[kind] * self.n)()
        self.get_name, self.set_name = f"fmi2Get{kind}", f"fmi2Set{kind}"
        self.get_fn, self.set_fn = functions[self.get_name], functions[self.set_name]
        self.sent: bytes | None = None
        """The bits of the values last set through :meth:`FmuUnit.set_changed` (None: unknown)."""


class FmuUnit:
    """One instance of an FMU, driven by name."""

    def __init__(self, name: str, path: Path, *, event_category: str | None = None):
        self.name = name
        self.event_category = event_category
        self.events: list[str] = []
        """The lines logged under ``event_category`` since the master last took them."""
        self.path = Path(path)
        self.md = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self._unzipdir = extract(str(self.path))
        self.messages: deque[str] = deque(maxlen=8)
        self.time_s = 0.0
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self._unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self._fn = self.fmu._functions
        self._ports: list[Port] = []
        self._instantiated = self._initialized = False
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(_route_log)
        self._env = next(_ENVIRONMENTS)
        self._callbacks.componentEnvironment = self._env
        _LOGGING_UNITS[self._env] = self
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # noqa: BLE001 - fall back to unformatted messages
            pass

    def _log(self, status, category, message) -> None:
        text = _text(message)
        if self.event_category is not None and _text(category) == self.event_category:
            self.events.append(text)
            return
        self.messages.append(f"[{STATUS_NAMES[status] if 0 <= status < 6 else status}] {text}")

    # -- the one call wrapper -------------------------------------------------------------
    def call(self, fname: str, *args: Any, variables: Iterable[str] = ()) -> None:
        status = self._fn[fname](self.fmu.component, *args)
        if status > 1:
            raise self.failed(fname, status, variables)

    def failed(self, fname: str, status: int, variables: Iterable[str] = ()) -> UnitError:
        """The error of a call of ``fname`` that answered ``status`` (above Warning)."""
        return UnitError(self.name, fname, self.time_s, STATUS_NAMES[status] if status < 6 else str(status), variables, list(self.messages))

    # -- lifecycle --------------------------------------------------------------------------
    def instantiate(self, *, start_time_s: float, stop_time_s: float) -> None:
        resources = (Path(self._unzipdir) / "resources").as_uri().encode()
        self.fmu.callbacks = self._callbacks
        self.fmu.component = self._fn["fmi2Instantiate"](self.name.encode(), 1, self.md.guid.encode(), resources, ctypes.byref(self._callbacks), 0, 1)
        if not self.fmu.component:
            raise UnitError(self.name, "fmi2Instantiate", start_time_s, "NULL", messages=list(self.messages))
        self._instantiated = True
        self.time_s = start_time_s
        self.call("fmi2SetupExperiment", 0, 0.0, start_time_s, 1, stop_time_s)
        self.call("fmi2EnterInitializationMode")

    def set_parameters(self, values: dict[str, Any]) -> None:
        """Set named start values (parameters or inputs) in initialization mode, typed by the FMU."""
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise UnitError(self.name, "set parameter", self.time_s, "unknown variable", [name])
            vr = (fmi2ValueReference * 1)(var.valueReference)
            if var.type == "String":
                self.call("fmi2SetString", vr, 1, (fmi2String * 1)(str(value).encode()), variables=[name])
            else:
                arr = (_CTYPE[var.type] * 1)(value if var.type == "Real" else int(value))
                self.call(f"fmi2Set{var.type}", vr, 1, arr, variables=[name])
        self._forget_sent()

    def exit_initialization(self) -> None:
        self.call("fmi2ExitInitializationMode")
        self._initialized = True

    def port(self, names: Iterable[str]) -> Port:
        names = tuple(names)
        kind = port_type(self.name, self.variables, names, self.time_s)
        port = Port(names, [self.variables[n].valueReference for n in names], kind, self._fn)
        self._ports.append(port)
        return port

    def _forget_sent(self) -> None:
        """The instance's inputs may differ from what the ports last set (a state restored, a value set by name)."""
        for port in self._ports:
            port.sent = None

    # -- the per-step exchange: the port's own function, checked as call() checks ----------
    def get(self, port: Port) -> list:
        status = port.get_fn(self.fmu.component, port.vr, port.n, port.values)
        if status > 1:
            raise self.failed(port.get_name, status, port.names)
        return port.values[:]

    def set(self, port: Port, values) -> None:
        port.values[:] = values
        status = port.set_fn(self.fmu.component, port.vr, port.n, port.values)
        if status > 1:
            raise self.failed(port.set_name, status, port.names)

    def set_changed(self, port: Port, values) -> None:
        """:meth:`set`, unless the values have the very bits of the port's last ``set_changed``:
        an FMU keeps an input's value until it is set again (FMI 2.0 co-simulation), so setting it
        again would move nothing.  Bits, not ``==``: -0.0 and 0.0 differ, a NaN equals itself."""
        port.values[:] = values
        bits = bytes(port.values)
        if bits == port.sent:
            return
        port.sent = None
        status = port.set_fn(self.fmu.component, port.vr, port.n, port.values)
        if status > 1:
            raise self.failed(port.set_name, status, port.names)
        port.sent = bits

    def get_state_bytes(self) -> bytes:
        """The instance's whole state, serialized (fmi2GetFMUstate, fmi2SerializeFMUstate)."""
        state = ctypes.c_void_p()
        self.call("fmi2GetFMUstate", ctypes.byref(state))
        try:
            size = ctypes.c_size_t()
            self.call("fmi2SerializedFMUstateSize", state, ctypes.byref(size))
            buf = ctypes.create_string_buffer(size.value)
            self.call("fmi2SerializeFMUstate", state, buf, size)
            return buf.raw
        finally:
            self._fn["fmi2FreeFMUstate"](self.fmu.component, ctypes.byref(state))

    def set_state_bytes(self, data: bytes) -> None:
        """Restore a state of :meth:`get_state_bytes` (fmi2DeSerializeFMUstate, fmi2SetFMUstate)."""
        state = ctypes.c_void_p()
        buf = ctypes.create_string_buffer(data, len(data))
        self._forget_sent()
        self.call("fmi2DeSerializeFMUstate", buf, ctypes.c_size_t(len(data)), ctypes.byref(state))
        try:
            self.call("fmi2SetFMUstate", state)
        finally:
            self._fn["fmi2FreeFMUstate"](self.fmu.component, ctypes.byref(state))

    def do_step(self, t_s: float, h_s: float) -> None:
        self.time_s = t_s
        self.call("fmi2DoStep", t_s, h_s, 1)
        self.time_s = t_s + h_s

    def close(self) -> None:
        """Terminate (if initialised) and free the instance, whatever state it is in."""
        try:
            if self._initialized:
                self._initialized = False
                try:
                    self._fn["fmi2Terminate"](self.fmu.component)
                except Exception:  # noqa: BLE001 - freeing must still happen
                    pass
            if self._instantiated:
                self._instantiated = False
                self._fn["fmi2FreeInstance"](self.fmu.component)
            self.fmu.freeLibrary()
        finally:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
