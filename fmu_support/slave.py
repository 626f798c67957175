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
  ``_INTERNAL_STATE``, they are pickled with the variables (get/set state and serialisation).

Imports pythonfmu (present wherever an FMU runs); the interface itself does not.
"""

from __future__ import annotations

import pickle
from typing import Any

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


__all__ = ["GuardedLifecycle", "PickledInternalState", "register_interface"]
