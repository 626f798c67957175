"""pythonfmu slave ``Orbit``: the thin FMI 2.0 co-simulation shell of the orbit unit.

Variables and units: docs/interfaces.md and docs/orbit.md. ``do_step`` copies the
command inputs in, calls :meth:`orbit_fmu.model.OrbitModel.update`, and copies the
outputs out; it never raises (an internal failure is logged and reported as False).
"""

from __future__ import annotations

import pickle
import traceback

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from orbit_fmu.config import OrbitConfig, SpacecraftConfig
from orbit_fmu.model import REPORT_OUTPUTS_INT, REPORT_OUTPUTS_REAL, STATE_OUTPUTS, Command, OrbitModel

_SC_FIELDS = (("mass", "kg"), ("drag_area", "m2"), ("cd", "1"), ("srp_area", "m2"), ("cr", "1"))

_CONFIG_REAL_PARAMETERS = {
    "leader_a": "m", "leader_e": "1", "leader_i_deg": "deg", "leader_raan_deg": "deg",
    "leader_argp_deg": "deg", "leader_mean_anomaly_deg": "deg",
    "roe0_da": "m", "roe0_dex": "m", "roe0_dey": "m", "roe0_dix": "m", "roe0_diy": "m", "roe0_du": "m",
    "thrust_n": "N", "thrust_mag_sigma": "1", "thrust_dir_sigma_deg": "deg", "max_dv": "m/s",
    "ground_thrust_n": "N", "ground_mag_sigma": "1", "ground_man_dv": "m/s",
    "ground_man_first": "s", "ground_man_interval": "s",
}
"""Real parameters that are fields of OrbitConfig itself, with their units."""
_SC_REAL_PARAMETERS = {f"{who}_{name}": unit for who in ("leader", "chaser") for name, unit in _SC_FIELDS}
"""Real parameters of the SpacecraftConfig of each satellite."""
_REAL_PARAMETERS = {**_CONFIG_REAL_PARAMETERS, **_SC_REAL_PARAMETERS}
_INT_PARAMETERS = ("gravity_degree", "seed")
_BOOL_PARAMETERS = ("drag_enabled", "srp_enabled", "third_body_enabled", "relativity_enabled")
_REAL_INPUTS = {"cmd_epoch": "s", "cmd_dv_rtn_r": "m/s", "cmd_dv_rtn_t": "m/s", "cmd_dv_rtn_n": "m/s"}


def _output_unit(name: str) -> str:
    if name.endswith("_epoch"):
        return "s"
    if "_r_e" in name:
        return "m"
    return "m/s"


class Orbit(Fmi2Slave):
    """Truth orbits of leader (TSX) and chaser (TDX) in GCRF/ITRF, thrusters, ground plan."""

    author = "TAFF co-simulation project"
    description = ("Orbit dynamics of leader and chaser on brahe (EGM2008, NRLMSISE-00, SRP, "
                   "Sun/Moon, relativity), finite burns of TAFF commands and ground maneuvers")

    FMU_UNITS = {
        **_REAL_PARAMETERS,
        **_REAL_INPUTS,
        **{name: _output_unit(name) for name in STATE_OUTPUTS + REPORT_OUTPUTS_REAL},
    }
    FMU_DEPENDENCIES = {name: [] for name in STATE_OUTPUTS + REPORT_OUTPUTS_REAL + REPORT_OUTPUTS_INT}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = OrbitConfig()
        self.epoch_utc = defaults.epoch_utc
        for name in _REAL_PARAMETERS:
            setattr(self, name, float(self._default(defaults, name)))
        for name in _INT_PARAMETERS:
            setattr(self, name, int(getattr(defaults, name)))
        for name in _BOOL_PARAMETERS:
            setattr(self, name, bool(getattr(defaults, name)))
        self.cmd_id = 0
        for name in _REAL_INPUTS:
            setattr(self, name, 0.0)
        for name in STATE_OUTPUTS + REPORT_OUTPUTS_REAL:
            setattr(self, name, 0.0)
        for name in REPORT_OUTPUTS_INT:
            setattr(self, name, 0)
        self._model = None
        self._init_error = None

        par, fixed = Fmi2Causality.parameter, Fmi2Variability.fixed
        self.register_variable(String("epoch_utc", causality=par, variability=fixed))
        for name in _REAL_PARAMETERS:
            self.register_variable(Real(name, causality=par, variability=fixed))
        for name in _INT_PARAMETERS:
            self.register_variable(Integer(name, causality=par, variability=fixed))
        for name in _BOOL_PARAMETERS:
            self.register_variable(Boolean(name, causality=par, variability=fixed))
        self.register_variable(Integer("cmd_id", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _REAL_INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in STATE_OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        for name in REPORT_OUTPUTS_REAL:
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for name in REPORT_OUTPUTS_INT:
            self.register_variable(Integer(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))

    @staticmethod
    def _default(defaults: OrbitConfig, name: str):
        if name in _SC_REAL_PARAMETERS:
            who, field = name.split("_", 1)
            return getattr(getattr(defaults, who), field)
        return getattr(defaults, name)

    def _config(self) -> OrbitConfig:
        sc = {
            who: SpacecraftConfig(**{f: float(getattr(self, f"{who}_{f}")) for f, _ in _SC_FIELDS})
            for who in ("leader", "chaser")
        }
        kwargs = {name: float(getattr(self, name)) for name in _CONFIG_REAL_PARAMETERS}
        kwargs.update({name: int(getattr(self, name)) for name in _INT_PARAMETERS})
        kwargs.update({name: bool(getattr(self, name)) for name in _BOOL_PARAMETERS})
        return OrbitConfig(epoch_utc=str(self.epoch_utc), leader=sc["leader"], chaser=sc["chaser"], **kwargs)

    def _copy_outputs(self, out: dict) -> None:
        for name, value in out.items():
            setattr(self, name, value)

    def exit_initialization_mode(self):
        # An exception here takes pythonfmu 0.7 / fmpy down at process exit (segfault seen
        # in freeInstance), so a bad parameter is logged here and every later do_step
        # returns False (fmi2Error) with the same message.
        try:
            self._model = OrbitModel(self._config())
            self._init_error = None
        except Exception as exc:
            self._model = None
            self._init_error = f"orbit: initialization failed: {exc}"
            self.log(self._init_error, Fmi2Status.error)
            return
        self._copy_outputs(self._model.out)

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self._model is None:
                self.log(self._init_error or "orbit: do_step before initialization", Fmi2Status.error)
                return False
            cmd = Command(cmd_id=int(self.cmd_id), cmd_epoch=float(self.cmd_epoch),
                          cmd_dv_rtn=(float(self.cmd_dv_rtn_r), float(self.cmd_dv_rtn_t),
                                      float(self.cmd_dv_rtn_n)))
            out = self._model.update(float(current_time), float(current_time) + float(step_size), cmd)
            self._copy_outputs(out)
            return True
        except Exception:
            self.log(f"orbit: do_step failed at t={current_time}: {traceback.format_exc()}", Fmi2Status.error)
            return False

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
