"""The in-plane machine's data: its phases, each a frozen value carrying its own data, and the records
the phases share (the cycle's schedule, the Du plan in force, the latches of what was answered).

A phase's class attribute ``code`` is the :class:`~taff_fmu.interface.InPlaneState` it reports
(``fsm_inplane_state``); ``busy`` says whether the out-of-plane machine must wait.  Three phases
report 3-5 (a pair, whatever its :class:`PairKind`), three report 6 (a trim, a return check, a
return's closing trim).  docs/taff.md has the phases and their transitions
(:data:`taff_fmu.transitions.INPLANE_TRANSITIONS`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import NamedTuple

from .interface import InPlaneState


class PairKind(enum.IntEnum):
    """What a pair of along-track burns is for."""

    REGULAR = 0
    """The control cycle's pair (Eqs. 29, 43)."""
    REACTION = 1
    """The answer to a ground maneuver's Da deviation: M1 takes Da back to the plan's (Eq. 44), M2 re-aims Du (Eq. 19)."""
    CLOSING = 2
    """After a reaction pair: De back to the plan's, Du back on the regular line (Eqs. 29, 43)."""


class ClosingSlot(NamedTuple):
    """The pair that closes a reaction and the regular plan it returns to."""

    t1_s: float
    """Epoch of the closing pair's M1 (s)."""
    u1_rad: float
    """Its argument of latitude (rad)."""
    du_target_m: float
    """The regular plan's Du^t (m)."""
    t_end_s: float
    """The regular plan's end (s)."""
    t_next_cycle_s: float
    """The start of the regular cycle after it (s)."""


@dataclass(frozen=True)
class Pair:
    """A pair of along-track burns, planned (state 3) or in progress (states 4-5)."""

    kind: PairKind
    t1_s: float
    """Epoch of the first maneuver (s)."""
    t2_s: float
    """Epoch of the second maneuver (s)."""
    u1_rad: float
    """Argument of latitude of the first maneuver (rad); the second is at u1 + pi."""
    da_target_m: float = math.nan
    """Da^t the second maneuver aims at (Eq. 43; a reaction's Eq. 19) (m), from M1 on."""
    dv2_planned_m_s: float = math.nan
    """Along-track size of M2 planned with M1, Eq. (29): the fallback when Eq. (44) cannot be used (m/s)."""
    filter_lost: bool = False
    """The filter was re-initialised (or not initialised) since M1."""
    second_moved: bool = False
    """M2's slot was moved by whole orbits since M1 (an exclusion window, or updates missed)."""
    closing: ClosingSlot | None = None
    """A reaction pair from M1 on, and a closing pair: the closing slot (None: the cycle restarts after a reaction)."""


@dataclass(frozen=True)
class DuPlan:
    """The Du plan in force: the target at its end and the drift it assumed (for the drift estimate)."""

    du_target_m: float = math.nan
    t_start_s: float = math.nan
    t_end_s: float = math.nan
    other_m: float = 0.0
    j2_m: float = 0.0
    da_m: float = math.nan
    """The Da the plan expects: where its last burn put it (Eq. 44 target, trim, reaction M1) (m); NaN: Da^n."""
    from_reaction: bool = False
    """The plan comes from a reaction or closing pair: its Du residual does not teach the drift estimator."""
    ade_m: tuple[float, float] | None = None
    """a De the plan left after its last regular pair (m), at ``ade_t_s``; J2 turns it at phi_dot (Eq. 17)."""
    ade_t_s: float = math.nan

    def with_span(self, du_target_m: float, t_start_s: float, t_end_s: float, other_m: float, j2_m: float) -> DuPlan:
        """This plan with another target, span and assumed drifts (its Da, origin and De kept)."""
        return replace(self, du_target_m=du_target_m, t_start_s=t_start_s, t_end_s=t_end_s, other_m=other_m, j2_m=j2_m)


@dataclass(frozen=True)
class Cycle:
    """The schedule that outlives a phase."""

    t_next_cycle_s: float = -math.inf
    """Start of the next control cycle (state 1 -> 2) (s)."""
    trims_left: int = 0
    """Trims still to come in this period."""
    m1_earliest_s: float = -math.inf
    """After a reaction pair: the regular first maneuver not before this epoch (the reaction's horizon
    end, less a quarter orbit); -inf once a plan (state 2) or a closing pair has used it."""


@dataclass(frozen=True)
class Latches:
    """What was already answered."""

    reaction_handled_s: float = -math.inf
    """Epoch of the last ground maneuver (or start of the filter) answered by a pair (reaction or regular)."""
    external_handled_s: float = -math.inf
    """Epoch of the last ground maneuver a trim was brought forward for."""
    advanced_for_s: float = -math.inf
    """Epoch of the last announced ground maneuver a cycle was brought forward for."""


# -- the phases ------------------------------------------------------------------------------------
def phase(code: enum.IntEnum, *, busy: bool):
    """A phase class: a frozen dataclass of its data, with class attributes ``code`` (the output) and
    ``busy`` (the other machine waits while it is active)."""
    def make(cls: type) -> type:
        cls.code, cls.busy = code, busy
        return dataclass(frozen=True)(cls)
    return make


@phase(InPlaneState.OFF, busy=False)
class Off:
    """State 0: in-plane control disabled, or the estimate not usable."""


@phase(InPlaneState.WAIT_CYCLE, busy=False)
class WaitCycle:
    """State 1: waiting for the next control cycle."""


@phase(InPlaneState.PLAN, busy=False)
class Plan:
    """State 2: the cycle's pair is to be planned (when the out-of-plane machine is idle)."""


@phase(InPlaneState.FIRST_PENDING, busy=True)
class FirstPending:
    """State 3: the pair is planned, its first maneuver not yet commanded."""

    pair: Pair


@phase(InPlaneState.SECOND_PENDING, busy=True)
class SecondPending:
    """State 4: M1 commanded, M2 to be commanded whatever happens (protected)."""

    pair: Pair


@phase(InPlaneState.COMPLETE, busy=True)
class Complete:
    """State 5: M2 commanded, waiting for its epoch."""

    pair: Pair


@phase(InPlaneState.TRIM_PENDING, busy=True)
class TrimPending:
    """State 6: a mid-period trim (or a trim one orbit after a ground maneuver) is pending."""

    t_trim_s: float


@phase(InPlaneState.TRIM_PENDING, busy=True)
class ReturnCheck:
    """State 6: Du's offset from the regular line is checked at ``t_check_s`` (half an orbit after M2)."""

    t_check_s: float
    t2_s: float
    """Epoch of the pair's M2: the start of the regular line (s)."""
    resume_trim_s: float = math.nan
    """The regular trim the check gives way to when no return is needed (s); NaN: none."""


@phase(InPlaneState.TRIM_PENDING, busy=True)
class ReturnClosing:
    """State 6: a return's closing trim, commanded whatever the estimate and the telecommands (protected)."""

    t_close_s: float
    return_dv_t_m_s: float
    """Along-track size of the return's first trim (m/s): its opposite is the closing trim's fallback."""


Phase = Off | WaitCycle | Plan | FirstPending | SecondPending | Complete | TrimPending | ReturnCheck | ReturnClosing
PHASES: tuple[type, ...] = (Off, WaitCycle, Plan, FirstPending, SecondPending, Complete, TrimPending, ReturnCheck, ReturnClosing)
"""Every phase class, in the order of their codes."""


def trim_epoch_s(phase: Phase) -> float:
    """The epoch of the state-6 burn (or check) a phase waits for (s); NaN for another phase."""
    match phase:
        case TrimPending(t_trim_s=t):
            return t
        case ReturnCheck(t_check_s=t):
            return t
        case ReturnClosing(t_close_s=t):
            return t
    return math.nan
