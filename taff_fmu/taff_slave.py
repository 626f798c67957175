"""FMI 2.0 co-simulation adapter of the TAFF flight software (``fmus/taff.fmu``).

A thin shell over :class:`taff_fmu.flight.TaffFlightSoftware`: ``do_step`` copies the inputs
in, calls the flight software once (the 10 s update), and copies the outputs out.

Timing: at ``do_step(t, h)`` the inputs hold the navigation solutions of ``t + h`` (the master
steps orbit, gnss, then taff); the outputs are the flight software's answer at ``t + h``.
A new maneuver command increments ``cmd_id``; its epoch is always at least the lead time in
the future, so the orbit unit executes it in a later step (no algebraic loop).

No method raises into the FMI layer (pythonfmu 0.7 turns an exception into fmi2Fatal and the
host may not survive it): a bad parameter is logged at exit of initialization mode and every
``do_step`` then returns False (fmi2Discard); the flight software itself never raises.
Variable names: docs/interfaces.md; equations and state machines: docs/taff.md.
"""

from __future__ import annotations

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from taff_fmu.fmu_state import PickledInternalState
from taff_fmu.flight import AprioriManeuver, ControllerConfig, NavSolution, TaffFlightSoftware
from taff_fmu.observer import ObserverConfig
from taff_fmu.roe import ROE_NAMES
from taff_fmu.telecommands import Telecommands

_WHO = ("leader", "chaser")
_AXES = ("x", "y", "z")
_RTN = ("r", "t", "n")


def _nav_names(who: str, quantity: str) -> tuple[str, ...]:
    return tuple(f"{who}_nav_{quantity}_ecef_{a}" for a in _AXES)


_NAV_INPUTS = tuple(n for who in _WHO for q in ("r", "v") for n in _nav_names(who, q)) + tuple(f"{who}_nav_valid" for who in _WHO)
_TC_REAL = {
    **{f"tc_roe_nominal_{c}": "m" for c in ROE_NAMES},
    "tc_exclusion_start": "s",
    "tc_exclusion_end": "s",
    "tc_cmd_lead_time": "s",
    "tc_oop_tolerance": "m",
    "tc_safety_threshold": "m",
}
_TC_BOOL = ("tc_inplane_enabled", "tc_outofplane_enabled", "tc_drift_compensation", "tc_midcycle_trim", "tc_paper_du_law")
_TC_INT = ("tc_control_period_orbits",)
_APRIORI_REAL = {f"apriori_{who}_man_{q}": u for who in _WHO for q, u in (("epoch", "s"), *((f"dv_rtn_{c}", "m/s") for c in _RTN))}
_APRIORI_INT = tuple(f"apriori_{who}_man_count" for who in _WHO)
_PARAMETERS = {
    **{f"meas_sigma_{c}": "m" for c in _RTN},
    **{f"process_noise_{c}": "m2/s" for c in ROE_NAMES},
    "gate_sigma": "1",
    "max_dv": "m/s",
}
_REAL_OUTPUTS = {
    **{f"roe_est_{c}": "m" for c in ROE_NAMES},
    **{f"roe_sigma_{c}": "m" for c in ROE_NAMES},
    "cmd_epoch": "s",
    **{f"cmd_dv_rtn_{c}": "m/s" for c in _RTN},
    "min_rn_separation": "m",
    "da_drift_rate_est": "m/s",
}
_INT_OUTPUTS = ("fsm_inplane_state", "fsm_outofplane_state", "cmd_id", "nav_flags", "tc_refused_count")
_BOOL_OUTPUTS = ("filter_converged", "safety_alarm")
_INPUTS = _NAV_INPUTS + tuple(_TC_REAL) + _TC_BOOL + _TC_INT + tuple(_APRIORI_REAL) + _APRIORI_INT
_OUTPUTS = tuple(_REAL_OUTPUTS) + _INT_OUTPUTS + _BOOL_OUTPUTS


def _units() -> dict[str, str]:
    units = {n: ("m" if "_r_" in n else "m/s") for n in _NAV_INPUTS if not n.endswith("valid")}
    units.update(_TC_REAL)
    units.update(_APRIORI_REAL)
    units.update(_PARAMETERS)
    units.update(_REAL_OUTPUTS)
    return units


class Taff(PickledInternalState, Fmi2Slave):
    """TAFF flight software: navigation solutions and telecommands in; estimate, state machines,
    safety monitor and maneuver commands out (D'Amico et al., Sec. II)."""

    author = "TAFF co-simulation project"
    description = "TanDEM-X Autonomous Formation Flying GNC: EKF of relative orbit elements, guidance, impulsive control, FSMs, passive-safety monitor"

    FMU_UNITS = _units()
    FMU_DEPENDENCIES = {name: list(_INPUTS) for name in _OUTPUTS}  # direct feedthrough within a step

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        obs, ctl, tc = ObserverConfig(), ControllerConfig(), Telecommands()
        param_defaults = {
            **{f"meas_sigma_{c}": s for c, s in zip(_RTN, obs.measurement_sigma_rtn_m)},
            **{f"process_noise_{c}": q for c, q in zip(ROE_NAMES, obs.process_noise_m2_s)},
            "gate_sigma": obs.gate_sigma,
            "max_dv": ctl.max_dv_m_s,
        }
        for name, value in param_defaults.items():
            setattr(self, name, float(value))
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in _NAV_INPUTS:
            if name.endswith("valid"):
                setattr(self, name, False)
                self.register_variable(Boolean(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
            else:
                setattr(self, name, math.nan)
                self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        tc_defaults = {
            **{f"tc_roe_nominal_{c}": v for c, v in zip(ROE_NAMES, tc.roe_nominal_m)},
            "tc_exclusion_start": -1.0,
            "tc_exclusion_end": -1.0,
            "tc_cmd_lead_time": tc.cmd_lead_time_s,
            "tc_oop_tolerance": tc.oop_tolerance_m,
            "tc_safety_threshold": tc.safety_threshold_m,
        }
        for name in _TC_REAL:
            setattr(self, name, float(tc_defaults[name]))
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _TC_BOOL:
            setattr(self, name, bool(getattr(tc, name[3:])))
            self.register_variable(Boolean(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.tc_control_period_orbits = tc.control_period_orbits
        self.register_variable(Integer("tc_control_period_orbits", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _APRIORI_REAL:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _APRIORI_INT:
            setattr(self, name, 0)
            self.register_variable(Integer(name, causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _REAL_OUTPUTS:
            setattr(self, name, math.nan if name.startswith("roe") or name == "min_rn_separation" else 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for name in _INT_OUTPUTS:
            setattr(self, name, 0)
            self.register_variable(Integer(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for name in _BOOL_OUTPUTS:
            setattr(self, name, False)
            self.register_variable(Boolean(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        self._fsw: TaffFlightSoftware | None = None
        self._last_tc_inputs: tuple | None = None
        self._init_error = ""

    # ------------------------------------------------------------------ lifecycle
    def exit_initialization_mode(self):
        try:
            observer = ObserverConfig(
                measurement_sigma_rtn_m=tuple(float(getattr(self, f"meas_sigma_{c}")) for c in _RTN),
                process_noise_m2_s=tuple(float(getattr(self, f"process_noise_{c}")) for c in ROE_NAMES),
                gate_sigma=float(self.gate_sigma),
            )
            if not (math.isfinite(self.max_dv) and self.max_dv > 0.0):
                raise ValueError(f"max_dv must be > 0 m/s, got {self.max_dv}")
            self._fsw = TaffFlightSoftware(observer, ControllerConfig(max_dv_m_s=float(self.max_dv)))
        except Exception as exc:  # never raise through FMI (see module docstring)
            self._fsw = None
            self._init_error = f"taff: bad parameter: {type(exc).__name__}: {exc}"
            self.log(self._init_error, status=Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self._fsw is None:
            self.log(self._init_error or "taff: not initialised", status=Fmi2Status.error)
            return False
        try:
            out = self._fsw.step(current_time + step_size, chaser=self._nav("chaser"), leader=self._nav("leader"), tc=self._telecommands(), apriori=self._apriori())
        except Exception as exc:  # the flight software does not raise; this guards the adapter itself
            self.log(f"taff: do_step({current_time!r}) failed: {type(exc).__name__}: {exc}", status=Fmi2Status.error)
            return False
        self._write(out)
        return True

    # ------------------------------------------------------------------ copy in / out
    def _nav(self, who: str) -> NavSolution:
        return NavSolution(
            tuple(getattr(self, n) for n in _nav_names(who, "r")),
            tuple(getattr(self, n) for n in _nav_names(who, "v")),
            bool(getattr(self, f"{who}_nav_valid")),
        )

    def _telecommands(self) -> Telecommands | None:
        """The telecommand inputs as one set, or None when unchanged since the last step.

        An exclusion window with end < 0 s means none.  A value that is not an exact integer
        number of orbits is passed on as it is and refused by the flight software.
        """
        raw = tuple(getattr(self, n) for n in (*_TC_REAL, *_TC_BOOL, *_TC_INT))
        if raw == self._last_tc_inputs:
            return None
        self._last_tc_inputs = raw
        start, end = float(self.tc_exclusion_start), float(self.tc_exclusion_end)
        if end < 0.0:
            start = end = math.nan
        return Telecommands(
            inplane_enabled=bool(self.tc_inplane_enabled),
            outofplane_enabled=bool(self.tc_outofplane_enabled),
            roe_nominal_m=tuple(float(getattr(self, f"tc_roe_nominal_{c}")) for c in ROE_NAMES),
            control_period_orbits=int(self.tc_control_period_orbits),
            exclusion_start_s=start,
            exclusion_end_s=end,
            cmd_lead_time_s=float(self.tc_cmd_lead_time),
            oop_tolerance_m=float(self.tc_oop_tolerance),
            safety_threshold_m=float(self.tc_safety_threshold),
            drift_compensation=bool(self.tc_drift_compensation),
            midcycle_trim=bool(self.tc_midcycle_trim),
            paper_du_law=bool(self.tc_paper_du_law),
        )

    def _apriori(self) -> tuple[AprioriManeuver, ...]:
        return tuple(
            AprioriManeuver(
                by_leader=who == "leader",
                count=int(getattr(self, f"apriori_{who}_man_count")),
                epoch_s=float(getattr(self, f"apriori_{who}_man_epoch")),
                dv_rtn_m_s=tuple(float(getattr(self, f"apriori_{who}_man_dv_rtn_{c}")) for c in _RTN),
            )
            for who in _WHO
            if getattr(self, f"apriori_{who}_man_count") > 0
        )

    def _write(self, out) -> None:
        for k, c in enumerate(ROE_NAMES):
            setattr(self, f"roe_est_{c}", float(out.roe_est_m[k]))
            setattr(self, f"roe_sigma_{c}", float(out.roe_sigma_m[k]))
        self.cmd_epoch = float(out.cmd_epoch_s)
        for k, c in enumerate(_RTN):
            setattr(self, f"cmd_dv_rtn_{c}", float(out.cmd_dv_rtn_m_s[k]))
        self.min_rn_separation = float(out.min_rn_separation_m)
        self.da_drift_rate_est = float(out.da_rate_m_s)
        self.fsm_inplane_state = int(out.fsm_inplane_state)
        self.fsm_outofplane_state = int(out.fsm_outofplane_state)
        self.cmd_id = int(out.cmd_id)
        self.nav_flags = int(out.flags)
        self.tc_refused_count = int(out.tc_refused_count)
        self.filter_converged = bool(out.filter_converged)
        self.safety_alarm = bool(out.safety_alarm)

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate): the model behind the variables
    # (filter, state machines, random generators, ...) is pickled with them (taff_fmu.fmu_state).
    _INTERNAL_STATE = ("_fsw", "_last_tc_inputs", "_init_error")
