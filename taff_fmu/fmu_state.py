"""Whole FMU state for a pythonfmu slave whose model lives in plain Python attributes.

pythonfmu's default FMU state holds the registered variables only; a filter's covariance, a
state machine or a random generator behind them would be silently lost.  Mix this class in
before ``Fmi2Slave`` and list the attributes in ``_INTERNAL_STATE``: they are pickled with the
variables (get/set state and its serialisation).  Standard library only, so the flight
software's FMU stays self-contained; the gnss slave uses it too.
"""

from __future__ import annotations

import pickle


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
