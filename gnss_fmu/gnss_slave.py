"""FMI 2.0 co-simulation adapter of the gnss unit (``fmus/gnss.fmu``): a thin shell over
:class:`gnss_fmu.model.GnssModel`.

Timing: at ``do_step(t, h)`` the inputs hold the orbit unit's truth at ``t + h`` (the master
steps orbit, then gnss, then taff); the outputs are the solutions at ``t + h``.  At exit of
initialization mode the model is built from the parameters and the solutions at the start
time are computed from the inputs then set.

No method raises into the FMI layer: pythonfmu 0.7.0 turns a Python exception into
fmi2Fatal without releasing the GIL state, and the host process later dies in garbage
collection (reproduced with fmpy).  So an invalid parameter is logged (fmi2Error, message
naming the parameter) at exit of initialization mode, the outputs stay NaN / invalid, and
every ``do_step`` then returns ``False`` (fmi2Error to the master); any internal failure
of a step likewise returns ``False``.
Variable names: docs/interfaces.md and docs/gnss.md.
"""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from gnss_fmu.config import GnssConfig
from gnss_fmu.measurement_config import MeasurementConfig, measurement_parameters
from gnss_fmu.model import GnssModel, TruthEcef
from taff_fmu.fmu_state import PickledInternalState

_WHO = ("leader", "chaser")
_AXES = ("x", "y", "z")

_REAL_PARAMETERS = MappingProxyType({
    # name: unit ; defaults and meaning in gnss_fmu.config.GnssConfig
    "pos_sigma_rel_rtn_r": "m", "pos_sigma_rel_rtn_t": "m", "pos_sigma_rel_rtn_n": "m",
    "pos_bias_rel_rtn_r": "m", "pos_bias_rel_rtn_t": "m", "pos_bias_rel_rtn_n": "m",
    "vel_sigma_rtn_r": "m/s", "vel_sigma_rtn_t": "m/s", "vel_sigma_rtn_n": "m/s",
    "gm_tau": "s", "white_fraction": "1", "rx_correlation": "1", "isl_max_range": "m",
    "leader_outlier_rtn_r": "m", "leader_outlier_rtn_t": "m", "leader_outlier_rtn_n": "m",
    "chaser_outlier_rtn_r": "m", "chaser_outlier_rtn_t": "m", "chaser_outlier_rtn_n": "m",
})
_STRING_PARAMETERS = ("isl_outages", "leader_rx_outages", "chaser_rx_outages",
                      "leader_outlier_windows", "chaser_outlier_windows")

# ---- measurement-level receiver model (issue 15): its parameters and outputs, all in this block.
# The parameters come from gnss_fmu.measurement_config (name, type, unit, range, meaning).
_MEASUREMENT_PARAMETERS = measurement_parameters()
_MODEL_PARAMETER = "model"                  # String: "statistical" (default) | "measurement"
_MEASUREMENT_INTEGER_OUTPUTS = ("leader_sats_used", "chaser_sats_used", "shared_sats")
_MEASUREMENT_REAL_OUTPUTS = {"leader_pdop": "1", "chaser_pdop": "1"}
_MEASUREMENT_OUTPUT_DOC = {
    "leader_sats_used": "satellites tracked for the leader receiver's fix (0 in an outage)",
    "chaser_sats_used": "satellites tracked for the chaser receiver's fix (0 in an outage)",
    "shared_sats": "satellites used by both valid fixes",
    "leader_pdop": "PDOP of the leader receiver's satellites (NaN below 4)",
    "chaser_pdop": "PDOP of the chaser receiver's satellites (NaN below 4)",
}
# ----


def _names(who: str, quantity: str) -> tuple[str, str, str]:
    return tuple(f"{who}_{quantity}_ecef_{a}" for a in _AXES)


def _units() -> dict[str, str]:
    units = dict(_REAL_PARAMETERS)
    for who in _WHO:
        for q, u in (("r", "m"), ("v", "m/s"), ("nav_r", "m"), ("nav_v", "m/s")):
            units.update({n: u for n in _names(who, q)})
    units["isl_range"] = "m"
    units.update({p.name: p.unit for p in _MEASUREMENT_PARAMETERS if p.kind is float})
    units.update(_MEASUREMENT_REAL_OUTPUTS)
    return units


def _dependencies() -> dict[str, list[str]]:
    own = {who: list(_names(who, "r") + _names(who, "v")) for who in _WHO}
    chaser_r = list(_names("chaser", "r"))
    leader_deps = own["leader"] + chaser_r          # ISL range gate uses the chaser's position
    deps = {}
    for n in _names("leader", "nav_r") + _names("leader", "nav_v") + ("leader_nav_valid",):
        deps[n] = list(leader_deps)
    for n in _names("chaser", "nav_r") + _names("chaser", "nav_v") + ("chaser_nav_valid",):
        deps[n] = list(own["chaser"])
    deps["isl_range"] = list(_names("leader", "r")) + chaser_r
    for who in _WHO:
        deps[f"{who}_sats_used"] = list(own[who])
        deps[f"{who}_pdop"] = list(own[who])
    deps["shared_sats"] = own["leader"] + own["chaser"]
    return deps


class Gnss(PickledInternalState, Fmi2Slave):
    """GNSS receivers of leader (TSX) and chaser (TDX) and the ISL: ECEF truth in, navigation solutions out."""

    author = "TAFF co-simulation project"
    description = ("GNSS navigation solutions of leader and chaser (statistical: Gauss-Markov + white "
                   "errors tuned to the paper's Table 2 GPS row; or measurement level: GPS constellation, "
                   "pseudoranges, least-squares fixes); the leader's through the ISL")

    FMU_UNITS = _units()
    FMU_DEPENDENCIES = _dependencies()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = GnssConfig()
        self.seed = defaults.seed
        self.register_variable(Integer("seed", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="seed of the receivers' random streams"))
        for name in _REAL_PARAMETERS:
            setattr(self, name, float(getattr(defaults, name)))
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for name in _STRING_PARAMETERS:
            setattr(self, name, getattr(defaults, name))
            self.register_variable(String(name, causality=Fmi2Causality.parameter,
                                          variability=Fmi2Variability.fixed,
                                          description="windows 't0-t1,t2-t3', s since epoch"))
        for who in _WHO:
            for name in _names(who, "r") + _names(who, "v"):
                setattr(self, name, 0.0)
                self.register_variable(Real(name, causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous))
        for who in _WHO:
            for name in _names(who, "nav_r") + _names(who, "nav_v"):
                setattr(self, name, math.nan)
                self.register_variable(Real(name, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous))
            setattr(self, f"{who}_nav_valid", False)
            self.register_variable(Boolean(f"{who}_nav_valid", causality=Fmi2Causality.output,
                                           variability=Fmi2Variability.discrete))
        self.isl_range = math.nan
        self.register_variable(Real("isl_range", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    description="true leader-chaser separation"))
        self._register_measurement_model(defaults)
        self._model = None
        self._start_time = 0.0
        self._init_error = ""

    def _register_measurement_model(self, defaults: GnssConfig) -> None:
        """The parameters and outputs of the measurement-level receiver model (issue 15)."""
        setattr(self, _MODEL_PARAMETER, defaults.model)
        self.register_variable(String(_MODEL_PARAMETER, causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="receiver model: statistical or measurement"))
        kinds = {float: Real, int: Integer, str: String}
        for p in _MEASUREMENT_PARAMETERS:
            setattr(self, p.name, p.default)
            self.register_variable(kinds[p.kind](p.name, causality=Fmi2Causality.parameter,
                                                 variability=Fmi2Variability.fixed, description=p.doc))
        for name in _MEASUREMENT_INTEGER_OUTPUTS:
            setattr(self, name, 0)
            self.register_variable(Integer(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                           description=_MEASUREMENT_OUTPUT_DOC[name]))
        for name in _MEASUREMENT_REAL_OUTPUTS:
            setattr(self, name, math.nan)
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                        description=_MEASUREMENT_OUTPUT_DOC[name]))

    def _measurement_config(self) -> MeasurementConfig:
        cast = {float: float, int: int, str: str}
        return MeasurementConfig(**{p.name: cast[p.kind](getattr(self, p.name)) for p in _MEASUREMENT_PARAMETERS})

    # ------------------------------------------------------------------ lifecycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def exit_initialization_mode(self):
        try:
            params = {name: getattr(self, name) for name in _REAL_PARAMETERS}
            params.update({name: getattr(self, name) for name in _STRING_PARAMETERS})
            self._model = GnssModel(GnssConfig(seed=int(self.seed), model=str(getattr(self, _MODEL_PARAMETER)),
                                               measurement=self._measurement_config(), **params))
            self._compute(self._start_time)
        except Exception as exc:  # never raise through FMI (see module docstring)
            self._model = None
            self._init_error = f"{type(exc).__name__}: {exc}"
            self.log(self._init_error, status=Fmi2Status.error)

    def do_step(self, current_time, step_size):
        try:
            if self._model is None:
                self.log(f"gnss: not initialised ({self._init_error or 'exit_initialization_mode not called'})",
                         status=Fmi2Status.error)
                return False
            self._compute(current_time + step_size)
            return True
        except Exception as exc:  # never raise through FMI: report failure to the master
            self.log(f"gnss: do_step({current_time!r}, {step_size!r}) failed: {type(exc).__name__}: {exc}",
                     status=Fmi2Status.error)
            return False

    @property
    def init_error(self) -> str:
        """Why the model could not be built at exit of initialization mode ("" if it was)."""
        return self._init_error

    # ------------------------------------------------------------------ copy in / out
    def _read(self, who: str, quantity: str) -> np.ndarray:
        return np.array([getattr(self, n) for n in _names(who, quantity)], dtype=float)

    def _write(self, who: str, quantity: str, values: np.ndarray) -> None:
        for n, x in zip(_names(who, quantity), values):
            setattr(self, n, float(x))

    def _compute(self, t_s: float) -> None:
        truth = TruthEcef(self._read("leader", "r"), self._read("leader", "v"),
                          self._read("chaser", "r"), self._read("chaser", "v"))
        out = self._model.update(t_s, truth)
        self._write("leader", "nav_r", out.leader_nav_r_ecef_m)
        self._write("leader", "nav_v", out.leader_nav_v_ecef_m_s)
        self._write("chaser", "nav_r", out.chaser_nav_r_ecef_m)
        self._write("chaser", "nav_v", out.chaser_nav_v_ecef_m_s)
        self.leader_nav_valid = bool(out.leader_nav_valid)
        self.chaser_nav_valid = bool(out.chaser_nav_valid)
        self.isl_range = float(out.isl_range_m)
        self.leader_sats_used = int(out.leader_sats_used)
        self.chaser_sats_used = int(out.chaser_sats_used)
        self.shared_sats = int(out.shared_sats)
        self.leader_pdop = float(out.leader_pdop)
        self.chaser_pdop = float(out.chaser_pdop)

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate): the model behind the variables
    # (filter, state machines, random generators, ...) is pickled with them (taff_fmu.fmu_state).
    _INTERNAL_STATE = ("_model", "_start_time", "_init_error")
