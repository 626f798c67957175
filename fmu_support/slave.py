"""The parts of a pythonfmu slave that every unit writes the same way.

- :func:`register_interface`: one attribute (its default) and one ``register_variable`` per
  :class:`~fmu_support.interface.Var` of the unit's interface, in the interface's order;
- :class:`GuardedLifecycle`: "never raise through FMI".  pythonfmu 0.7 turns a Python exception
  into fmi2Fatal without releasing the GIL state, and the host process later dies in garbage
  collection (reproduced with fmpy).  So at exit of initialization mode the parameters are
  checked against the interface and the unit's model is built; a refused parameter or a failed
  build is logged (fmi2Error, the message naming the parameter) and every ``do_step`` then
  returns False, which pythonfmu reports as **fmi2Discard**; a step that fails inside the model
  is logged and returns False likewise;
- :class:`PickledInternalState`: pythonfmu's default FMU state holds the registered variables
  only; a filter's covariance, a state machine or a random generator behind them would be
  silently lost.  Mixed in before ``Fmi2Slave`` with the attributes listed in
  ``_INTERNAL_STATE``, they are pickled with the variables (get/set state and serialisation);
- :class:`ValueTables`: ``fmi2Get*`` / ``fmi2Set*`` served from tables prepared once per list
  of value references, instead of pythonfmu's loop of one lambda, one ``isinstance`` and one
  conversion per variable and call.

Imports pythonfmu (present wherever an FMU runs); the interface itself does not.
"""

from __future__ import annotations

import pickle
from operator import itemgetter
from typing import Any, Callable

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from fmu_support.interface import BOOLEAN, INTEGER, PARAMETER, REAL, STRING, Interface

_VARIABLE_CLASS = {REAL: Real, INTEGER: Integer, BOOLEAN: Boolean, STRING: String}


def register_interface(slave: Any, interface: Interface) -> None:
    """Give ``slave`` one attribute per variable (its default) and register it, in order."""
    for v in interface:
        setattr(slave, v.name, v.py_type(v.default))
        slave.register_variable(_VARIABLE_CLASS[v.type](
            v.name, causality=Fmi2Causality[v.causality], variability=Fmi2Variability[v.variability],
            description=v.description or None))


class GuardedLifecycle:
    """Mixin before ``Fmi2Slave``: checked parameters, a model built once, steps that never raise.

    A subclass sets ``INTERFACE`` and implements ``_build()`` (returns the model, raises on a
    parameter the model refuses) and ``_step(t_s, h_s)`` (raises on failure).  The model is
    ``self._model`` (None until built or after a failure), the reason ``self._init_error``.
    """

    INTERFACE: Interface
    _model: Any = None
    _init_error: str = ""

    def parameter_values(self) -> dict[str, Any]:
        """The current values of every parameter, typed as the interface declares them."""
        return {v.name: v.py_type(getattr(self, v.name)) for v in self.INTERFACE.of(PARAMETER)}

    def exit_initialization_mode(self):
        unit = self.INTERFACE.unit
        try:
            refused = self.INTERFACE.problems(self.parameter_values())
            if refused:
                raise ValueError("; ".join(f"parameter {name!r} {why}" for name, why in refused))
            self._model = self._build()
            self._init_error = ""
        except Exception as exc:  # never raise through FMI (module docstring)
            self._model = None
            self._init_error = f"{unit}: initialization failed: {type(exc).__name__}: {exc}"
            self.log(self._init_error, Fmi2Status.error)

    def do_step(self, current_time, step_size):
        unit = self.INTERFACE.unit
        if self._model is None:
            self.log(self._init_error or f"{unit}: do_step before initialization", Fmi2Status.error)
            return False
        try:
            self._step(float(current_time), float(step_size))
        except Exception as exc:  # never raise through FMI: report failure to the master
            self.log(f"{unit}: do_step({current_time!r}, {step_size!r}) failed: {type(exc).__name__}: {exc}", Fmi2Status.error)
            return False
        return True

    @property
    def init_error(self) -> str:
        """Why the model could not be built at exit of initialization mode ("" if it was)."""
        return self._init_error

    def _build(self) -> Any:  # pragma: no cover - each unit implements it
        raise NotImplementedError

    def _step(self, t_s: float, h_s: float) -> None:  # pragma: no cover - each unit implements it
        raise NotImplementedError


class PickledInternalState:
    """get/set/serialise FMU state = registered variables + the attributes in ``_INTERNAL_STATE``."""

    _INTERNAL_STATE: tuple[str, ...] = ()

    def _get_fmu_state(self):
        return {"variables": super()._get_fmu_state(), "internal": pickle.dumps({n: getattr(self, n) for n in self._INTERNAL_STATE})}

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state["variables"])
        for name, value in pickle.loads(state["internal"]).items():
            setattr(self, name, value)

    _fmu_state_to_bytes = staticmethod(pickle.dumps)
    _fmu_state_from_bytes = staticmethod(pickle.loads)


def _get_entry(kind: type, table_name: str) -> Callable:
    """``ValueTables.get_<kind>``: the prepared gather of a list of references (its table in the
    instance attribute ``table_name``), prepared at the first call with that list."""
    def get(self, vrs):
        table = self.__dict__[table_name]
        try:
            return table[tuple(vrs)]()
        except KeyError:
            return self._getter(kind, table, tuple(vrs))()
    get.__name__ = get.__qualname__ = f"get_{kind.__name__.lower()}"
    return get


def _set_entry(kind: type, table_name: str) -> Callable:
    """``ValueTables.set_<kind>``: the values into the attributes of a list of references (its
    names in the instance attribute ``table_name``), the list checked at its first call."""
    def set_(self, vrs, values):
        table = self.__dict__[table_name]
        names = table.get(tuple(vrs))
        if names is None:
            self._setter(kind, table, vrs, values)
        else:
            self.__dict__.update(zip(names, values))
    set_.__name__ = set_.__qualname__ = f"set_{kind.__name__.lower()}"
    return set_


class ValueTables:
    """Mixin before ``Fmi2Slave``: its ``get_*`` / ``set_*`` (Real, Integer, Boolean) by prepared tables.

    The values stay where pythonfmu's own getters find them: one instance attribute per variable
    (:func:`register_interface`), so the slave's code, pythonfmu's FMU state, the start values of
    the modelDescription and the tests see the same attributes.  What changes is the way there.
    pythonfmu 0.7 answers ``fmi2GetReal(vr[0..n])`` by a Python loop over the references: a dict
    look-up, an ``isinstance``, a lambda calling ``getattr`` and a ``float()`` per variable; a
    master asks for the same lists of references at every step.  Here the first call with a list
    checks it as pythonfmu does (every reference of the asked type, settable for a set) and keeps
    an ``operator.itemgetter`` over the instance's ``__dict__`` for it; every later call is one
    look-up of the list and one C-level gather (a set: one ``dict.update``).

    The same bits as pythonfmu's: its C layer turns each item of the returned list into the FMI
    value with ``PyFloat_AsDouble`` (Real), ``PyLong_AsLong`` (Integer) and ``PyObject_IsTrue``
    (Boolean).  ``PyFloat_AsDouble(x)`` is ``float(x)`` for a float, a numpy float, an int or a
    bool, so a Real is returned as it is stored; so is a Boolean (``PyObject_IsTrue`` is
    ``bool()``).  An Integer keeps pythonfmu's ``int()``: ``PyLong_AsLong`` refuses a float.
    Values set by the master arrive as pythonfmu builds them (Python float, int, bool) and are
    stored as its setters stored them.  A variable that is not a plain instance attribute (a
    dotted, nested name or a class-level descriptor) keeps pythonfmu's own path.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._get_real: dict[tuple[int, ...], Callable[[], list]] = {}
        self._get_integer: dict[tuple[int, ...], Callable[[], list]] = {}
        self._get_boolean: dict[tuple[int, ...], Callable[[], list]] = {}
        self._set_real: dict[tuple[int, ...], tuple[str, ...] | None] = {}
        self._set_integer: dict[tuple[int, ...], tuple[str, ...] | None] = {}
        self._set_boolean: dict[tuple[int, ...], tuple[str, ...] | None] = {}

    # -- the tables, prepared at the first call with a list of references ------------------
    def _plain_names(self, kind: type, vrs: tuple[int, ...], *, settable: bool) -> tuple[str, ...] | None:
        """The attribute names of ``vrs`` (raising as pythonfmu does on a reference of another
        type), or None when one of them is not a plain instance attribute."""
        names = []
        for vr in vrs:
            var = self.vars[vr]
            if not isinstance(var, kind):
                raise TypeError(f"Variable with valueReference={vr} is not of type {kind.__name__}!")
            if settable and var.setter is None:
                raise TypeError(f"Variable with valueReference={vr} ({var.name}) cannot be set")
            if "." in var.name or var.name not in self.__dict__ or hasattr(type(self), var.name):
                return None
            names.append(var.name)
        return tuple(names)

    def _getter(self, kind: type, table: dict, vrs: tuple[int, ...]) -> Callable[[], list]:
        """The gather of ``vrs`` (entered in ``table``): a list of the stored values, the
        Integers through ``int()``."""
        names = self._plain_names(kind, vrs, settable=False)
        d = self.__dict__
        if names is None:
            base = getattr(super(), f"get_{kind.__name__.lower()}")
            getter = lambda: base(list(vrs))  # noqa: E731 - pythonfmu's own path
        elif len(names) == 1:
            one = itemgetter(names[0])
            getter = (lambda: [int(one(d))]) if kind is Integer else (lambda: [one(d)])  # noqa: E731
        elif names:
            gather = itemgetter(*names)
            getter = (lambda: list(map(int, gather(d)))) if kind is Integer else (lambda: list(gather(d)))  # noqa: E731
        else:
            getter = list
        table[vrs] = getter
        return getter

    def _setter(self, kind: type, table: dict, vrs, values) -> None:
        """Set ``vrs`` to ``values`` and enter their attribute names in ``table`` (None: pythonfmu's path)."""
        key = tuple(vrs)
        names = table[key] = self._plain_names(kind, key, settable=True)
        if names is None:
            getattr(super(), f"set_{kind.__name__.lower()}")(vrs, values)
        else:
            self.__dict__.update(zip(names, values))

    # -- pythonfmu's entry points (called by its C layer at every fmi2Get*/fmi2Set*) --------
    # One body for the three types of each (_get_entry, _set_entry below); a KeyError (a list not
    # seen yet, or an attribute gone) prepares the table anew.
    get_real = _get_entry(Real, "_get_real")
    get_integer = _get_entry(Integer, "_get_integer")
    get_boolean = _get_entry(Boolean, "_get_boolean")
    set_real = _set_entry(Real, "_set_real")
    set_integer = _set_entry(Integer, "_set_integer")
    set_boolean = _set_entry(Boolean, "_set_boolean")

__all__ = ["GuardedLifecycle", "PickledInternalState", "ValueTables", "register_interface"]
