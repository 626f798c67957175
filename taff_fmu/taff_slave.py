"""FMI 2.0 co-simulation adapter of the TAFF flight software (``fmus/taff.fmu``).

A thin shell over :class:`taff_fmu.flight.TaffFlightSoftware`: ``do_step`` copies the inputs
in, calls the flight software once (the 10 s update), and copies the outputs out.

Timing: at ``do_step(t, h)`` the inputs hold the navigation solutions of ``t + h`` (the master
steps orbit, gnss, then taff); the outputs are the flight software's answer at ``t + h``.
A new maneuver command increments ``cmd_id``; its epoch is always at least the lead time in
the future, so the orbit unit executes it in a later step (no algebraic loop).

Lifecycle (:class:`fmu_support.slave.GuardedLifecycle`): no method raises into the FMI layer;
a parameter outside its interface range is logged at exit of initialization mode and every
``do_step`` then returns False (fmi2Discard); the flight software itself never raises.
Variables: :data:`taff_fmu.interface.INTERFACE` (docs/interfaces.md); equations and state
machines: docs/taff.md.
"""

from __future__ import annotations

from pythonfmu import Fmi2Slave

from fmu_support.slave import GuardedLifecycle, PickledInternalState, register_interface
from taff_fmu.flight import AprioriManeuver, ControllerConfig, NavSolution, TaffFlightSoftware
from taff_fmu.interface import INTERFACE, RTN, TELECOMMANDS, WHO, nav_names
from taff_fmu.observer import ObserverConfig
from taff_fmu.roe import ROE_NAMES
from taff_fmu.telecommands import Telecommands

_TC_INPUTS = tuple(v.name for v in TELECOMMANDS)


class Taff(GuardedLifecycle, PickledInternalState, Fmi2Slave):
    """TAFF flight software: navigation solutions and telecommands in; estimate, state machines,
    safety monitor and maneuver commands out (D'Amico et al., Sec. II)."""

    author = "TAFF co-simulation project"
    description = "TanDEM-X Autonomous Formation Flying GNC: EKF of relative orbit elements, guidance, impulsive control, FSMs, passive-safety monitor"

    INTERFACE = INTERFACE

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_interface(self, INTERFACE)
        self._model: TaffFlightSoftware | None = None
        self._last_tc_inputs: tuple | None = None
        self._init_error = ""

    # ------------------------------------------------------------------ lifecycle
    def _build(self) -> TaffFlightSoftware:
        observer = ObserverConfig(
            measurement_sigma_rtn_m=tuple(float(getattr(self, f"meas_sigma_{c}")) for c in RTN),
            process_noise_m2_s=tuple(float(getattr(self, f"process_noise_{c}")) for c in ROE_NAMES),
            gate_sigma=float(self.gate_sigma),
        )
        return TaffFlightSoftware(observer, ControllerConfig(max_dv_m_s=float(self.max_dv)))

    def _step(self, t_s: float, h_s: float) -> None:
        out = self._model.step(t_s + h_s, chaser=self._nav("chaser"), leader=self._nav("leader"), tc=self._telecommands(), apriori=self._apriori())
        self._write(out)

    # ------------------------------------------------------------------ copy in / out
    def _nav(self, who: str) -> NavSolution:
        return NavSolution(
            tuple(getattr(self, n) for n in nav_names(who, "r")),
            tuple(getattr(self, n) for n in nav_names(who, "v")),
            bool(getattr(self, f"{who}_nav_valid")),
        )

    def _telecommands(self) -> Telecommands | None:
        """The telecommand inputs as one set (:meth:`Telecommands.from_inputs`), or None when
        unchanged since the last step.  A value out of range is passed on as it is and refused
        by the flight software."""
        raw = tuple(getattr(self, n) for n in _TC_INPUTS)
        if raw == self._last_tc_inputs:
            return None
        self._last_tc_inputs = raw
        return Telecommands.from_inputs(dict(zip(_TC_INPUTS, raw)))

    def _apriori(self) -> tuple[AprioriManeuver, ...]:
        return tuple(
            AprioriManeuver(
                by_leader=who == "leader",
                count=int(getattr(self, f"apriori_{who}_man_count")),
                epoch_s=float(getattr(self, f"apriori_{who}_man_epoch")),
                dv_rtn_m_s=tuple(float(getattr(self, f"apriori_{who}_man_dv_rtn_{c}")) for c in RTN),
            )
            for who in WHO
            if getattr(self, f"apriori_{who}_man_count") > 0
        )

    def _write(self, out) -> None:
        for k, c in enumerate(ROE_NAMES):
            setattr(self, f"roe_est_{c}", float(out.roe_est_m[k]))
            setattr(self, f"roe_sigma_{c}", float(out.roe_sigma_m[k]))
        self.cmd_epoch = float(out.cmd_epoch_s)
        for k, c in enumerate(RTN):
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
    # (filter, state machines, random generators, ...) is pickled with them (fmu_support.slave).
    _INTERNAL_STATE = ("_model", "_last_tc_inputs", "_init_error")
