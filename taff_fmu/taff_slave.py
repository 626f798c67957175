"""FMI 2.0 co-simulation adapter of the TAFF flight software (``fmus/taff.fmu``).

A thin shell over :class:`taff_fmu.flight.TaffFlightSoftware`: ``do_step`` copies the inputs
in, calls the flight software once (the 10 s update), and copies the outputs out (one
``dict.update`` into the slave's attributes); the values cross FMI through
:class:`fmu_support.slave.ValueTables`.

Timing: at ``do_step(t, h)`` the inputs hold the navigation solutions of ``t + h`` (the master
steps orbit, gnss, then taff); the outputs are the flight software's answer at ``t + h``.
A new maneuver command increments ``cmd_id``; its epoch is always at least the lead time in
the future, so the orbit unit executes it in a later step (no algebraic loop).  The events the
flight software raised at the update go to the FMI logger, one line each, under the log category
``taffEvents`` (:mod:`taff_fmu.events`).

Lifecycle (:class:`fmu_support.slave.GuardedLifecycle`): no method raises into the FMI layer;
a parameter outside its interface range is logged at exit of initialization mode and every
``do_step`` then returns False (fmi2Discard); the flight software itself never raises.
Variables: :data:`taff_fmu.interface.INTERFACE` (docs/interfaces.md); equations and state
machines: docs/taff.md.
"""

from __future__ import annotations

from operator import itemgetter

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from fmu_support.slave import DataState, GuardedLifecycle, ValueTables, register_interface, state_layout
from taff_fmu.events import FMI_STATUS, LOG_CATEGORY, LOG_CATEGORY_DESCRIPTION, event_line
from taff_fmu.flight import AprioriManeuver, ControllerConfig, NavSolution, TaffFlightSoftware
from taff_fmu.interface import INTERFACE, RTN, TELECOMMANDS, WHO, nav_names
from taff_fmu.observer import ObserverConfig
from taff_fmu.roe import ROE_NAMES
from taff_fmu.state import INTERNAL
from taff_fmu.telecommands import Telecommands

_TC_INPUTS = tuple(v.name for v in TELECOMMANDS)
_TC_GATHER = itemgetter(*_TC_INPUTS)
_NAV_GATHER = {who: (itemgetter(*nav_names(who, "r")), itemgetter(*nav_names(who, "v")), f"{who}_nav_valid") for who in WHO}
"""Per satellite: the gathers of its navigation position and velocity, the name of its valid flag."""
_APRIORI = {who: (f"apriori_{who}_man_count", f"apriori_{who}_man_epoch", tuple(f"apriori_{who}_man_dv_rtn_{c}" for c in RTN))
            for who in WHO}
"""Per satellite: the names of its a-priori maneuver inputs (count, epoch, RTN increment)."""
_OUTPUTS = (*(f"roe_est_{c}" for c in ROE_NAMES), *(f"roe_sigma_{c}" for c in ROE_NAMES), "cmd_epoch",
            *(f"cmd_dv_rtn_{c}" for c in RTN), "min_rn_separation", "da_drift_rate_est", "fsm_inplane_state",
            "fsm_outofplane_state", "cmd_id", "nav_flags", "tc_refused_count", "filter_converged", "safety_alarm")
"""The outputs in the order :meth:`Taff._write` gives their values."""


class Taff(GuardedLifecycle, DataState, ValueTables, Fmi2Slave):
    """TAFF flight software: navigation solutions and telecommands in; estimate, state machines,
    safety monitor and maneuver commands out (D'Amico et al., Sec. II)."""

    author = "TAFF co-simulation project"
    description = "TanDEM-X Autonomous Formation Flying GNC: EKF of relative orbit elements, guidance, impulsive control, FSMs, passive-safety monitor"

    INTERFACE = INTERFACE
    log_categories = {**Fmi2Slave.log_categories, LOG_CATEGORY: LOG_CATEGORY_DESCRIPTION}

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
        model = self._model
        out = model.step(t_s + h_s, chaser=self._nav("chaser"), leader=self._nav("leader"), tc=self._telecommands(), apriori=self._apriori())
        self._write(out)
        for event in model.events:
            self.log(event_line(event), Fmi2Status(FMI_STATUS[event.type.severity]), LOG_CATEGORY)

    # ------------------------------------------------------------------ copy in / out
    def _nav(self, who: str) -> NavSolution:
        d = self.__dict__
        r, v, valid = _NAV_GATHER[who]
        return NavSolution(r(d), v(d), bool(d[valid]))

    def _telecommands(self) -> Telecommands | None:
        """The telecommand inputs as one set (:meth:`Telecommands.from_inputs`), or None when
        unchanged since the last step.  A value out of range is passed on as it is and refused
        by the flight software."""
        raw = _TC_GATHER(self.__dict__)
        if raw == self._last_tc_inputs:
            return None
        self._last_tc_inputs = raw
        return Telecommands.from_inputs(dict(zip(_TC_INPUTS, raw)))

    def _apriori(self) -> tuple[AprioriManeuver, ...]:
        d = self.__dict__
        return tuple(
            AprioriManeuver(by_leader=who == "leader", count=int(d[count]), epoch_s=float(d[epoch]),
                            dv_rtn_m_s=tuple(float(d[n]) for n in dv))
            for who, (count, epoch, dv) in _APRIORI.items()
            if d[count] > 0
        )

    def _write(self, out) -> None:
        """The flight software's outputs into the slave's attributes, in one update (order: ``_OUTPUTS``)."""
        self.__dict__.update(zip(_OUTPUTS, (
            *out.roe_est_m.tolist(), *out.roe_sigma_m.tolist(),
            float(out.cmd_epoch_s), *map(float, out.cmd_dv_rtn_m_s), float(out.min_rn_separation_m),
            float(out.da_rate_m_s), int(out.fsm_inplane_state), int(out.fsm_outofplane_state), int(out.cmd_id),
            int(out.flags), int(out.tc_refused_count), bool(out.filter_converged), bool(out.safety_alarm))))

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate): the variables and the flight
    # software behind them (filter, state machines, ...) in the data-only format, as
    # taff_fmu/state.py declares them (fmu_support.slave.DataState).
    STATE = state_layout(INTERFACE, INTERNAL)

    def _fresh(self, name: str) -> TaffFlightSoftware | None:
        return self._build() if name == "_model" else None
