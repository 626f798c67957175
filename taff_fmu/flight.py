"""The TAFF flight software's single entry point, called every 10 s (Sec. II.F, Fig. 4).

``TaffFlightSoftware.step`` takes the two ECEF navigation solutions (the leader's over the
ISL), the telecommands and any a-priori ground maneuvers, and returns the estimate, the
state machines, the safety monitor and at most one new maneuver command.  It never raises:
bad input is flagged in ``FlightOutput.flags``, the filter propagates through it, and no
maneuver is started from an unconverged or invalid estimate.  The second burn of an in-plane
pair completes a maneuver already started and is always commanded at its epoch, flagged when
it had to do without a fresh, usable estimate (``SECOND_FROM_PREDICTION``, ``SECOND_PLANNED``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from . import events as ev
from .drift import DriftEstimator
from .frames import (
    argument_of_latitude_rad,
    hill_frame,
    inclination_rad,
    inertial_velocity_from_ecef,
    mean_motion_rad_s,
    orbit_averaged_semimajor_axis_m,
    relative_state_in_hill_frame,
    semimajor_axis_m,
    Vector3,
)
from .interface import INTERFACE, Flag
from .observer import KnownManeuver, ObserverConfig, RelativeNavigationFilter
from .safety import min_rn_separation_m
from .state_machine import (
    ControlContext,
    InPlaneStateMachine,
    ManeuverCommand,
    OutOfPlaneStateMachine,
    StepEvents,
)
from .telecommands import Telecommands, telecommand_problems

R_MIN_M, R_MAX_M = 6.3e6, 8.0e6
V_MIN_M_S, V_MAX_M_S = 6.0e3, 9.0e3
MAX_SEPARATION_M = 50_000.0


@dataclass(frozen=True)
class NavSolution:
    """One GNSS navigation solution in ECEF: position (m), velocity (m/s), and the receiver's valid flag."""

    r_ecef_m: tuple[float, float, float]
    v_ecef_m_s: tuple[float, float, float]
    valid: bool

    @classmethod
    def missing(cls) -> "NavSolution":
        nan3 = (math.nan, math.nan, math.nan)
        return cls(nan3, nan3, False)


@dataclass(frozen=True)
class AprioriManeuver:
    """A ground (absolute) maneuver announced a priori: satellite, sequence number, epoch (s), RTN dv (m/s)."""

    by_leader: bool
    count: int
    epoch_s: float
    dv_rtn_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class ControllerConfig:
    """Limits of the controller."""

    max_dv_m_s: float = INTERFACE["max_dv"].default
    """No command larger than this is issued (m/s)."""
    drift_estimate_gain: float = DriftEstimator.gain
    """Gain of the cycle-to-cycle update of the on-board Da drift estimate (taff_fmu/drift.py)."""
    drift_reference_span_orbits: float = DriftEstimator.reference_span_orbits
    """Plans spanning this many orbits or more update the drift estimate with the full gain."""


@dataclass
class FlightOutput:
    """Everything the flight software reports at one update (the FMU outputs of taff_fmu/interface.py)."""

    t_s: float = 0.0
    roe_est_m: np.ndarray = field(default_factory=lambda: np.full(6, math.nan))
    roe_sigma_m: np.ndarray = field(default_factory=lambda: np.full(6, math.nan))
    fsm_inplane_state: int = 0
    fsm_outofplane_state: int = 0
    filter_converged: bool = False
    cmd_id: int = 0
    cmd_epoch_s: float = 0.0
    cmd_dv_rtn_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    new_command: ManeuverCommand | None = None
    min_rn_separation_m: float = math.nan
    safety_alarm: bool = False
    flags: int = 0
    tc_refused_count: int = 0
    tc_last_refusal: str = ""
    da_rate_m_s: float = 0.0


def _plausible_values(nav: NavSolution) -> tuple[float, float, float, float, float, float] | None:
    """The six floats (r m, v m/s) of a flagged-valid solution when finite and of a low-Earth orbit's size, else None."""
    try:
        rx, ry, rz = map(float, nav.r_ecef_m)
        vx, vy, vz = map(float, nav.v_ecef_m_s)
    except (TypeError, ValueError):
        return None
    # a sum of finite values that is not finite holds a value far beyond the bounds below
    if not math.isfinite(rx + ry + rz + vx + vy + vz):
        return None
    if R_MIN_M <= math.hypot(rx, ry, rz) <= R_MAX_M and V_MIN_M_S <= math.hypot(vx, vy, vz) <= V_MAX_M_S:
        return (rx, ry, rz, vx, vy, vz)
    return None


_FILTER_REINITIALIZED = int(Flag.FILTER_REINITIALIZED)
"""The bit as a plain int, tested at every update."""


_WHY_NOT_USABLE = {int(Flag.CHASER_MISSING): "no valid solution", int(Flag.LEADER_MISSING): "no valid solution",
                   int(Flag.CHASER_INVALID_VALUES): "implausible values", int(Flag.LEADER_INVALID_VALUES): "implausible values",
                   int(Flag.CHASER_STALE): "solution frozen (repeated bit for bit)", int(Flag.LEADER_STALE): "solution frozen (repeated bit for bit)",
                   int(Flag.INCONSISTENT_PAIR): f"more than {MAX_SEPARATION_M / 1e3:g} km from the chaser's"}
"""Why a solution is not used, by its flag (the gap events' reason)."""


def telecommand_changes(old: Telecommands, new: Telecommands) -> str:
    """The telecommands ``new`` changes from ``old``, as ``name=value`` (a NaN equal to a NaN)."""
    changed = []
    for f in fields(Telecommands):
        a, b = getattr(old, f.name), getattr(new, f.name)
        if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            changed.append(f"{f.name}={b!r}")
    return ", ".join(changed) or "none"


Geometry = tuple[float, float, float, float]
"""The chaser's orbit at an update: (u rad, i rad, n rad/s, the orbit-averaged a m)."""
Relative = tuple[Vector3, Vector3]
"""The relative state in the chaser's Hill frame: (dr_rtn m, dv_rtn m/s), Eqs. (45)-(46)."""


class TaffFlightSoftware:
    """The TAFF component: observer, guidance, control, state machines and safety monitor."""

    def __init__(self, observer_config: ObserverConfig | None = None, controller_config: ControllerConfig | None = None, telecommands: Telecommands | None = None):
        self.filter = RelativeNavigationFilter(observer_config or ObserverConfig())
        self.controller_config = controller_config or ControllerConfig()
        self.tc = telecommands or Telecommands()
        if telecommand_problems(self.tc):
            raise ValueError(f"initial telecommands refused: {telecommand_problems(self.tc)}")
        cfg = self.controller_config
        self.inplane = InPlaneStateMachine(drift=DriftEstimator(gain=cfg.drift_estimate_gain, reference_span_orbits=cfg.drift_reference_span_orbits))
        self.outofplane = OutOfPlaneStateMachine()
        self.out = FlightOutput()
        self._last_t_s = -math.inf
        self._last_seen_tc = self.tc
        self._known_apriori: set[tuple[bool, int]] = set()
        self._last_solution: dict[str, tuple | None] = {"chaser": None, "leader": None}
        self._a_mean_m = math.nan
        self._t_geometry_s = -math.inf
        self.watch = ev.Watch()
        self.events: list[ev.Event] = []
        """The events raised at the last update (:mod:`taff_fmu.events`), in order."""

    def _raise(self, kind: ev.EventType, *args) -> None:
        """An event of this update (its time: the update's)."""
        self.events.append(ev.Event(self._last_t_s, kind, args))

    # -- the entry point ------------------------------------------------------------------
    def step(
        self,
        t_s: float,
        *,
        chaser: NavSolution,
        leader: NavSolution,
        tc: Telecommands | None = None,
        apriori: tuple[AprioriManeuver, ...] = (),
    ) -> FlightOutput:
        """One 10 s update.  Never raises; see the module docstring."""
        flags = 0
        self.events = []
        try:
            if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)) or t_s <= self._last_t_s:
                out = self.snapshot()
                out.flags = int(Flag.TIME_INVALID)
                out.new_command = None
                self.out = out
                t = float(t_s) if isinstance(t_s, (int, float)) else math.nan
                self.events.append(ev.Event(t, ev.TIME_INVALID, (t,)))
                return out
            self._last_t_s = float(t_s)
            flags |= self._accept_telecommands(tc)
            flags |= self._accept_apriori(apriori)
            nav_flags, fresh = self._navigate(float(t_s), chaser, leader)
            flags |= nav_flags
            flags |= self._control(float(t_s), fresh, filter_reset=bool(nav_flags & _FILTER_REINITIALIZED))
        except Exception as exc:  # noqa: BLE001 - flight software must never raise
            flags |= Flag.INTERNAL_ERROR
            self.out.new_command = None
            self.out.tc_last_refusal = f"internal error: {type(exc).__name__}: {exc}"
            self._raise(ev.INTERNAL_ERROR, f"{type(exc).__name__}: {exc}")
        self.out.flags = int(flags)
        return self.out

    # -- telecommands and a-priori information -------------------------------------------
    def _accept_telecommands(self, tc: Telecommands | None) -> Flag | int:
        if tc is None or tc is self._last_seen_tc or tc == self._last_seen_tc:
            return 0
        self._last_seen_tc = tc
        problems = telecommand_problems(tc)
        if problems:
            self.out.tc_refused_count += 1
            self.out.tc_last_refusal = "; ".join(problems)
            self._raise(ev.TELECOMMANDS_REFUSED, self.out.tc_last_refusal)
            return Flag.TELECOMMAND_REFUSED
        self._raise(ev.TELECOMMANDS_ACCEPTED, telecommand_changes(self.tc, tc))
        self.tc = tc
        return 0

    def _accept_apriori(self, apriori: tuple[AprioriManeuver, ...]) -> Flag | int:
        flags = 0
        cfg = self.filter.config
        for m in apriori:
            key = (bool(m.by_leader), int(m.count))
            if key in self._known_apriori or m.count <= 0:
                continue
            dv = np.asarray(m.dv_rtn_m_s, dtype=float)
            who = "leader" if m.by_leader else "chaser"
            if not (math.isfinite(m.epoch_s) and dv.shape == (3,) and np.all(np.isfinite(dv)) and np.linalg.norm(dv) < 10.0):
                flags |= Flag.APRIORI_INVALID
                if key not in self.watch.refused_announcements:
                    self.watch.refused_announcements.add(key)
                    self._raise(ev.GROUND_MANEUVER_REFUSED, who, key[1])
                continue
            self._known_apriori.add(key)
            self._raise(ev.GROUND_MANEUVER_ANNOUNCED, who, key[1], float(m.epoch_s), *map(float, dv))
            self.filter.add_maneuver(
                KnownManeuver(float(m.epoch_s), tuple(float(v) for v in dv), bool(m.by_leader), cfg.maneuver_magnitude_sigma, 0.0)
            )
        return flags

    # -- navigation ------------------------------------------------------------------------
    def _solution_flag(self, who: str, nav: NavSolution, missing: Flag, invalid: Flag, stale: Flag) -> tuple[Flag | int, tuple[float, ...] | None]:
        """Why one solution cannot be used (0 when it can), and its six floats when it can: flagged
        invalid, implausible, or frozen."""
        if not nav.valid:
            return missing, None
        values = _plausible_values(nav)
        if values is None:
            return invalid, None
        if self._stale(who, values):
            return stale, None
        return 0, values

    def _navigate(self, t_s: float, chaser: NavSolution, leader: NavSolution) -> tuple[Flag | int, bool]:
        """Input checks, geometry, filter initialisation, time and measurement updates.

        Returns the flags and whether a measurement was accepted at this update.
        """
        chaser_flag, chaser_values = self._solution_flag("chaser", chaser, Flag.CHASER_MISSING, Flag.CHASER_INVALID_VALUES, Flag.CHASER_STALE)
        leader_flag, leader_values = self._solution_flag("leader", leader, Flag.LEADER_MISSING, Flag.LEADER_INVALID_VALUES, Flag.LEADER_STALE)
        flags = chaser_flag | leader_flag
        geometry = relative = None
        pair_flag = 0
        if chaser_values is not None:
            pair_flag, geometry, relative = self._geometry(t_s, chaser_values, leader_values)
            flags |= pair_flag
        self._watch_gaps(t_s, chaser_flag, leader_flag or pair_flag)
        return self._filter_update(t_s, flags, geometry, relative)

    def _watch_gaps(self, t_s: float, chaser_flag: int, leader_flag: int) -> None:
        """The navigation gap (the chaser's solution) and the ISL gap (the leader's) begun or ended at this update."""
        w = self.watch
        if not (chaser_flag or leader_flag) and math.isnan(w.nav_gap_since_s) and math.isnan(w.isl_gap_since_s):
            return  # no gap, none in progress: the common update
        w.nav_gap_since_s = ev.watch_gap(w.nav_gap_since_s, t_s, _WHY_NOT_USABLE.get(int(chaser_flag), ""), ev.NAV_GAP_BEGAN, ev.NAV_GAP_ENDED,
                                         self._raise)
        w.isl_gap_since_s = ev.watch_gap(w.isl_gap_since_s, t_s, _WHY_NOT_USABLE.get(int(leader_flag), ""), ev.ISL_GAP_BEGAN, ev.ISL_GAP_ENDED,
                                         self._raise)

    def _geometry(self, t_s: float, chaser_values: tuple[float, ...], leader_values: tuple[float, ...] | None) -> tuple[Flag | int, Geometry, Relative | None]:
        """From the chaser's solution: the geometry (u, i, n, the orbit-averaged a) and, with the leader's,
        the relative state in the Hill frame; ``(flags, geometry, relative)``, relative None when the
        pair is inconsistent (or the leader's solution missing)."""
        flags = 0
        relative = None
        r_c, v_c = chaser_values[:3], chaser_values[3:]
        v_inertial = inertial_velocity_from_ecef(r_c, v_c)
        rows = hill_frame(r_c, v_inertial)
        a_osc = semimajor_axis_m(r_c, v_inertial)
        if leader_values is not None:
            r_l = leader_values[:3]
            if math.dist(r_l, r_c) > MAX_SEPARATION_M:
                flags = Flag.INCONSISTENT_PAIR
            else:
                relative = relative_state_in_hill_frame(
                    rows, n_rad_s=mean_motion_rad_s(a_osc), chaser_r_ecef_m=r_c, chaser_v_ecef_m_s=v_c, leader_r_ecef_m=r_l, leader_v_ecef_m_s=leader_values[3:]
                )
        e_n = rows[2]
        self._a_mean_m = orbit_averaged_semimajor_axis_m(self._a_mean_m, a_osc, t_s - self._t_geometry_s)
        self._t_geometry_s = t_s
        return flags, (argument_of_latitude_rad(r_c, e_n), inclination_rad(e_n), mean_motion_rad_s(self._a_mean_m), self._a_mean_m), relative

    def _filter_update(self, t_s: float, flags: Flag | int, geometry: Geometry | None, relative: Relative | None) -> tuple[Flag | int, bool]:
        """Filter initialisation (or its loss after too long a propagation), time and measurement updates."""
        f = self.filter
        if f.initialized and t_s - f.t_s > f.config.max_propagation_s:
            f.initialized = False
            flags |= Flag.FILTER_REINITIALIZED
            self._raise(ev.FILTER_REINITIALIZED, f"more than {f.config.max_propagation_s:g} s since its last update: restarts from the next "
                        "consistent pair of solutions")
        if not f.initialized:
            if relative is not None and geometry is not None:
                u, inc, n, a = geometry
                f.initialize(t_s=t_s, dr_rtn_m=relative[0], dv_rtn_m_s=relative[1], u_rad=u, i_rad=inc, n_rad_s=n, a_m=a)
                self.watch.rejecting_since_s = math.nan
                self._raise(ev.FILTER_STARTED)
            return flags, False
        if geometry is not None:
            u, inc, n, a = geometry
            f.time_update(t_s, u_rad=u, i_rad=inc, n_rad_s=n, a_m=a)
        else:
            f.time_update(t_s)
        fresh = False
        if relative is not None:
            accepted, rejected = f.measurement_update(relative[0], u_rad=f.u_rad, i_rad=f.i_rad)
            fresh = accepted == 3
            if rejected:
                flags |= Flag.MEASUREMENT_REJECTED
                f.offer_raw_solution(relative[0], relative[1])
            if (f.rejected_epochs > 0) is math.isnan(self.watch.rejecting_since_s):  # a run begins or ends
                self._watch_rejections(t_s)
        if f.needs_reinitialization:  # (this epoch had no accepted full measurement: fresh is False)
            flags |= self._reinitialize_if_confirmed()
        return flags, fresh

    def _reinitialize_if_confirmed(self) -> Flag:
        """After ``max_rejected_epochs`` epochs with rejections: restart from the raw solutions only
        when ``reinit_confirmation_epochs`` consecutive ones agree under the dynamics
        (``RelativeNavigationFilter.offer_raw_solution``); until then keep the propagated state, flag
        ``REINIT_UNCONFIRMED`` and command nothing (the estimate is not usable while rejecting)."""
        f = self.filter
        if f.confirmation.count >= f.config.reinit_confirmation_epochs:
            self._raise(ev.FILTER_REINITIALIZED, f"measurements rejected for {f.rejected_epochs} epochs; the raw solutions agree over "
                        f"{f.confirmation.count} epochs: restarted from them")
            f.reinitialize_from_confirmation()
            self.watch.rejecting_since_s = math.nan
            return Flag.FILTER_REINITIALIZED
        if f.rejected_epochs == f.config.max_rejected_epochs:
            self._raise(ev.REINIT_UNCONFIRMED, f.rejected_epochs)
        return Flag.REINIT_UNCONFIRMED

    def _watch_rejections(self, t_s: float) -> None:
        """A rejection run (epochs with a measurement rejected by the innovation gate) begins at this update,
        or the one in progress ends (called only then, by :meth:`_filter_update`)."""
        w = self.watch
        if math.isnan(w.rejecting_since_s):
            w.rejecting_since_s = t_s
            self._raise(ev.MEASUREMENTS_REJECTED)
        else:
            self._raise(ev.MEASUREMENTS_ACCEPTED, t_s - w.rejecting_since_s)
            w.rejecting_since_s = math.nan

    def _stale(self, who: str, values: tuple[float, ...]) -> bool:
        """A plausible solution (its six floats) bit-identical to the previous plausible one of the same receiver.

        A working receiver's solution moves (about 76 km in 10 s) and carries fresh noise, so an
        exact repeat is a frozen output (a stuck receiver or a stale ISL buffer): used as missing.
        """
        stale = values == self._last_solution[who]
        self._last_solution[who] = values
        return stale

    # -- control ---------------------------------------------------------------------------
    def _control_context(self, t_s: float, *, usable: bool, fresh: bool, alarm: bool, filter_reset: bool) -> ControlContext:
        # positional, in ControlContext's field order (t_s, estimate_usable, fresh_measurement, filt, tc,
        # safety_alarm, max_dv_m_s, filter_reset): formed at every update
        return ControlContext(t_s, usable, fresh, self.filter, self.tc, alarm, self.controller_config.max_dv_m_s, filter_reset)

    def _issue(self, command: ManeuverCommand) -> None:
        """A new command: fed back to the filter (Eq. 24, own maneuver) and put on the outputs."""
        f, out = self.filter, self.out
        cfg = f.config
        f.add_maneuver(KnownManeuver(command.epoch_s, command.dv_rtn_m_s, False, cfg.maneuver_magnitude_sigma, cfg.maneuver_direction_sigma_rad, own=True))
        out.cmd_id += 1
        out.cmd_epoch_s = command.epoch_s
        out.cmd_dv_rtn_m_s = command.dv_rtn_m_s
        out.new_command = command
        self._raise(ev.COMMAND_ISSUED, out.cmd_id, command.source, command.epoch_s, *command.dv_rtn_m_s)

    def _control(self, t_s: float, fresh_measurement: bool, *, filter_reset: bool = False) -> Flag:
        f = self.filter
        out = self.out
        out.t_s = t_s
        out.new_command = None
        if not f.initialized:
            # no estimate: nothing starts, but a pair in progress is still completed (planned M2), and a
            # return's closing trim is commanded (the opposite of the return trim)
            events = StepEvents(t_s=t_s, raised=self.events)
            if self.inplane.protected:
                ctx = self._control_context(t_s, usable=False, fresh=False, alarm=False, filter_reset=True)
                command = self.inplane.step(ctx, events, other_busy=self.outofplane.busy)
                if command is not None:
                    self._issue(command)
            out.filter_converged = False
            out.fsm_inplane_state = int(self.inplane.state)
            out.fsm_outofplane_state = int(self.outofplane.state)
            return events.flags
        variances = f.variances_m2()
        usable = f.converged(variances)
        separation = min_rn_separation_m(f.x_m)
        alarm = separation < self.tc.safety_threshold_m
        if alarm != out.safety_alarm:
            self._raise(*((ev.SAFETY_ALARM_RAISED, separation, self.tc.safety_threshold_m) if alarm else (ev.SAFETY_ALARM_CLEARED, separation)))
        ctx = self._control_context(t_s, usable=usable, fresh=fresh_measurement, alarm=alarm, filter_reset=filter_reset)
        events = StepEvents(t_s=t_s, raised=self.events)
        command = self.inplane.step(ctx, events, other_busy=self.outofplane.busy)
        if command is None:
            command = self.outofplane.step(ctx, events, other_busy=self.inplane.busy)
        if command is not None:
            self._issue(command)
        out.roe_est_m = f.x_m.copy()
        out.roe_sigma_m = np.sqrt(variances)
        out.filter_converged = usable
        out.fsm_inplane_state = int(self.inplane.state)
        out.fsm_outofplane_state = int(self.outofplane.state)
        out.min_rn_separation_m = separation
        out.safety_alarm = alarm
        out.da_rate_m_s = self.inplane.da_drift_rate_m_s
        return events.flags

    def snapshot(self) -> FlightOutput:
        """A copy of the last output (the live one is updated in place at every step)."""
        o = self.out
        return FlightOutput(**{k: getattr(o, k) for k in o.__dataclass_fields__})
