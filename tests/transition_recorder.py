"""The transitions the state machines take, recorded: every change of a machine's phase as
(source phase, method that set it, target phase), for the check that each is a declared row of
taff_fmu/transitions.py (tests/conftest.py records the closed-loop taff tests' loops)."""

from __future__ import annotations

import sys

from taff_fmu.state_machine import InPlaneStateMachine, OutOfPlaneStateMachine
from taff_fmu.transitions import INPLANE_TRANSITIONS, OUTOFPLANE_TRANSITIONS, declared

MACHINES = {InPlaneStateMachine: INPLANE_TRANSITIONS, OutOfPlaneStateMachine: OUTOFPLANE_TRANSITIONS}


class TransitionRecorder:
    """While installed, each machine's ``phase`` assignments by the machine's own module are recorded by
    machine class (not its construction, not a test's own assignment, not a restored state or a copy,
    which bypass ``__setattr__``)."""

    def __init__(self) -> None:
        self.taken: dict[type, set[tuple[str, str, str]]] = {cls: set() for cls in MACHINES}

    def install(self) -> None:
        for cls in MACHINES:
            cls.__setattr__ = self._recording(cls)

    def uninstall(self) -> None:
        for cls in MACHINES:
            del cls.__setattr__

    def _recording(self, cls: type):
        taken = self.taken[cls]

        def __setattr__(obj, name, value):
            caller = sys._getframe(1)
            if name == "phase" and "phase" in obj.__dict__ and caller.f_globals.get("__name__") == cls.__module__:
                taken.add((type(obj.phase).__name__, caller.f_code.co_name, type(value).__name__))
            object.__setattr__(obj, name, value)
        return __setattr__

    def undeclared(self) -> dict[str, list[tuple[str, str, str]]]:
        """The transitions taken that no row declares, by machine."""
        out = {cls.__name__: sorted(self.taken[cls] - declared(rows)) for cls, rows in MACHINES.items()}
        return {name: t for name, t in out.items() if t}

    def __enter__(self) -> TransitionRecorder:
        self.install()
        return self

    def __exit__(self, *exc) -> None:
        self.uninstall()
