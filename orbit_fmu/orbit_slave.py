"""pythonfmu slave ``Orbit``: the thin FMI 2.0 co-simulation shell of the orbit unit.

Variables: :data:`orbit_fmu.interface.INTERFACE` (docs/interfaces.md, docs/orbit.md).
``do_step`` copies the command inputs in, calls :meth:`orbit_fmu.model.OrbitModel.update`, and
copies the outputs out (one ``dict.update`` of the dict it returns into the slave's attributes);
the values cross FMI through :class:`fmu_support.slave.ValueTables`.  Lifecycle (:class:`fmu_support.slave.GuardedLifecycle`): it never
raises; a bad parameter or an internal failure is logged and every ``do_step`` answers False,
which pythonfmu reports as fmi2Discard.
"""

from __future__ import annotations

from typing import Any

from pythonfmu import Fmi2Slave

from fmu_support.slave import DataState, GuardedLifecycle, ValueTables, register_interface, state_layout
from orbit_fmu.config import OrbitConfig
from orbit_fmu.interface import INTERFACE
from orbit_fmu.model import Command, OrbitModel
from orbit_fmu.state import INTERNAL


class Orbit(GuardedLifecycle, DataState, ValueTables, Fmi2Slave):
    """Truth orbits of leader (TSX) and chaser (TDX) in GCRF/ITRF, thrusters, ground plan."""

    author = "TAFF co-simulation project"
    description = ("Orbit dynamics of leader and chaser on brahe (EGM2008, NRLMSISE-00, SRP, "
                   "Sun/Moon, relativity), finite burns of TAFF commands and ground maneuvers")

    INTERFACE = INTERFACE

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_interface(self, INTERFACE)
        self._model = None
        self._init_error = ""

    def _config(self) -> OrbitConfig:
        return OrbitConfig.from_fmu_values(self.parameter_values())

    def _build(self) -> OrbitModel:
        model = OrbitModel(self._config())
        self._copy_outputs(model.out)
        return model

    def _copy_outputs(self, out: dict) -> None:
        """The model's outputs (keys: output names) into the slave's attributes, in one update."""
        self.__dict__.update(out)

    def _step(self, t_s: float, h_s: float) -> None:
        cmd = Command(cmd_id=int(self.cmd_id), cmd_epoch=float(self.cmd_epoch),
                      cmd_dv_rtn=(float(self.cmd_dv_rtn_r), float(self.cmd_dv_rtn_t), float(self.cmd_dv_rtn_n)))
        self._copy_outputs(self._model.update(t_s, t_s + h_s, cmd))

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate) --------------------------
    # The variables and the model's snapshot in the data-only format, as orbit_fmu/state.py
    # declares them (fmu_support.slave.DataState): the integrator, burns and random generators
    # (OrbitModel.snapshot: the propagation is replayed from exact segment start states, bit for bit).
    STATE = state_layout(INTERFACE, INTERNAL)

    def _internal_values(self) -> dict[str, Any]:
        return {"_model": None if self._model is None else self._model.snapshot(), "_init_error": self._init_error}

    def _restore_internal(self, tree: dict[str, Any]) -> None:
        model = None
        if tree["_model"] is not None:
            model = OrbitModel(self._config())
            model.restore(INTERNAL.fields["_model"].restore(None, tree["_model"], "internal._model"))
        self._model, self._init_error = model, tree["_init_error"]
