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
- :class:`DataState`: the whole FMU state (the registered variables and the unit's internal
  state: a filter's covariance, state machines, random generators) in the data-only format of
  :mod:`fmu_support.state_format`, as the unit declares it in its ``STATE`` layout.  A state that
  cannot be taken, read or applied is refused without raising (:class:`FmuState`);
- :class:`ValueTables`: ``fmi2Get*`` / ``fmi2Set*`` served from tables prepared once per list
  of value references, instead of pythonfmu's loop of one lambda, one ``isinstance`` and one
  conversion per variable and call.

Imports pythonfmu (present wherever an FMU runs); the interface itself does not.
"""

from __future__ import annotations

from operator import itemgetter
from typing import Any, Callable

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from fmu_support.interface import BOOLEAN, INTEGER, PARAMETER, REAL, STRING, Interface
from fmu_support.state_format import BOOL, FLOAT, INT, STR, Keys, StateLayout, StateRefused, interface_variables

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


_VARIABLE_SPEC = {REAL: FLOAT, INTEGER: INT, BOOLEAN: BOOL, STRING: STR}


def state_layout(interface: Interface, internal: Keys) -> StateLayout:
    """The FMU state of a unit: every variable of ``interface`` by its type, and ``internal``
    (one spec per slave attribute beside the variables)."""
    return StateLayout(interface.unit, interface_variables(interface, types=_VARIABLE_SPEC), internal)


class FmuState:
    """What pythonfmu holds as one ``fmi2FMUstate``: the state's bytes in the data-only format
    (taken at fmi2GetFMUstate: a copy that later steps cannot change), its checked tree once
    read, or why it was refused.

    ``refused`` is the one channel from a slave's state calls to their status: pythonfmu 0.7 turns
    a Python exception in them into fmi2Fatal and drops the instance, so these calls never raise.
    The FMU's native loader (master/fmutools/native/fmi2_loader.c) answers fmi2Error for a state whose
    ``refused`` is not empty after fmi2GetFMUstate, fmi2DeSerializeFMUstate and fmi2SetFMUstate.
    """

    __slots__ = ("data", "tree", "refused")

    def __init__(self, data: bytes = b"", tree: dict | None = None, refused: str = ""):
        self.data, self.tree, self.refused = data, tree, refused


class DataState:
    """Mixin before ``Fmi2Slave``: get/set/serialize the FMU state in the data-only format.

    A subclass sets ``STATE`` (:func:`state_layout`: its interface and the slave attributes of
    its internal state) and overrides :meth:`_fresh` for an attribute whose state is restored into
    an object built from the parameters (its model).  Setting a state is a transaction: the
    state's variables are set, fresh objects built and given the state's values, and on any
    failure the slave's attributes are put back as they were (nothing of theirs was changed in
    place): a refused state leaves the instance as it was, logged (fmi2Error, the line naming what
    is wrong), and it can go on stepping or be freed.
    """

    STATE: StateLayout

    def _fresh(self, name: str) -> Any:
        """A new object for the internal attribute ``name`` to restore its state into, built from
        the parameters just set (a unit's model); None when the state makes the value whole."""
        return None

    def _internal_values(self) -> dict[str, Any]:
        """The live values of the internal state, by the names of ``STATE.internal``."""
        return {name: getattr(self, name) for name in self.STATE.internal.fields}

    def _restore_internal(self, tree: dict[str, Any]) -> None:
        """The internal attributes from their checked tree (the variables are already set)."""
        values = {name: spec.restore(None if tree[name] is None else self._fresh(name), tree[name], f"internal.{name}")
                  for name, spec in self.STATE.internal.fields.items()}
        self.__dict__.update(values)

    # -- pythonfmu's state entry points ----------------------------------------------------------
    def _variable_values(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.STATE.variables.fields}

    def _state_refused(self, what: str, why: str) -> None:
        self.log(f"{self.STATE.unit}: {what}: {why}", Fmi2Status.error)

    def _get_fmu_state(self):
        try:
            return FmuState(self.STATE.encode(self._variable_values(), self._internal_values()))
        except Exception as exc:  # never raise through FMI (FmuState)
            reason = f"{type(exc).__name__}: {exc}"
            self._state_refused("fmi2GetFMUstate failed", reason)
            return FmuState(refused=reason)

    def _set_fmu_state(self, state):
        if not isinstance(state, FmuState):
            self._state_refused("FMU state refused", f"{type(state).__name__} is not a state of this FMU")
            return
        if state.refused:
            self._state_refused("FMU state refused", state.refused)
            return
        kept = dict(self.__dict__)
        try:
            tree = state.tree if state.tree is not None else self.STATE.decode(state.data)
            self.__dict__.update(self.STATE.variables.restore(None, tree["variables"], "variables"))
            self._restore_internal(tree["internal"])
        except Exception as exc:  # never raise through FMI: the instance as it was
            self.__dict__.clear()
            self.__dict__.update(kept)
            state.refused = f"{type(exc).__name__}: {exc}" if not isinstance(exc, StateRefused) else str(exc)
            self._state_refused("FMU state refused", state.refused)
            return

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return state.data if isinstance(state, FmuState) else b""

    @classmethod
    def _fmu_state_from_bytes(cls, data) -> FmuState:
        try:
            data = bytes(data)
            return FmuState(data, cls.STATE.decode(data))
        except StateRefused as exc:
            return FmuState(refused=str(exc))
        except Exception as exc:  # never raise through FMI (FmuState)
            return FmuState(refused=f"unreadable state: {type(exc).__name__}: {exc}")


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

__all__ = ["DataState", "FmuState", "GuardedLifecycle", "ValueTables", "register_interface", "state_layout"]
