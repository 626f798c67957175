"""pythonfmu slave ``Orbit``: the thin FMI 2.0 co-simulation shell of the orbit unit.

Variables: :data:`orbit_fmu.interface.INTERFACE` (docs/interfaces.md, docs/orbit.md).
``do_step`` copies the command inputs in, calls :meth:`orbit_fmu.model.OrbitModel.update`, and
copies the outputs out (one ``dict.update`` of the dict it returns into the slave's attributes);
the values cross FMI through :class:`fmu_support.slave.ValueTables`.  Lifecycle (:class:`fmu_support.slave.GuardedLifecycle`): it never
raises; a bad parameter or an internal failure is logged and every ``do_step`` answers False,
which pythonfmu reports as fmi2Discard.
"""

from __future__ import annotations

import pickle

from pythonfmu import Fmi2Slave

from fmu_support.slave import GuardedLifecycle, ValueTables, register_interface
from orbit_fmu.config import OrbitConfig
from orbit_fmu.interface import INTERFACE
from orbit_fmu.model import Command, OrbitModel


class Orbit(GuardedLifecycle, ValueTables, Fmi2Slave):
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
    # pythonfmu's default state holds the registered variables only; the model's integrator,
    # burns and random generators are added (OrbitModel.snapshot: the propagation is replayed
    # from exact segment start states, bit for bit).
    def _get_fmu_state(self):
        model = None if self._model is None else self._model.snapshot()
        return {"variables": super()._get_fmu_state(), "model": model, "init_error": self._init_error}

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state["variables"])
        self._init_error = state["init_error"]
        if state["model"] is None:
            self._model = None
            return
        if self._model is None:
            self._model = OrbitModel(self._config())
        self._model.restore(state["model"])

    _fmu_state_to_bytes = staticmethod(pickle.dumps)
    _fmu_state_from_bytes = staticmethod(pickle.loads)
