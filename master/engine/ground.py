"""The ground segment's maneuver plan as TAFF receives it: uploaded a lead time before execution.

The orbit unit executes the ground plan (``ground_man_first``, ``ground_man_interval``,
``ground_man_dv``: +T on both satellites) and reports each maneuver once executed
(``<who>_ground_man_*``).  In the mission the plan is known beforehand: it is uploaded by
telecommand at a ground contact, or exchanged over the ISL (the paper, Sec. II.F).  With the
scenario key ``[ground] announce_lead_s`` > 0 the master gives TAFF's a-priori inputs
(``apriori_<who>_man_*``) the plan's next maneuver from ``announce_lead_s`` before its epoch,
with its commanded impulse (Eq. 24: the execution error stays unknown), instead of the
report; 0 keeps the report (the a-priori information after the fact).

:class:`GroundAnnouncer` is a pure function of time: nothing to checkpoint.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from fmu_support.interface import RTN, WHO
from orbit_fmu.thrusters import ground_plan_epoch_s


@dataclass(frozen=True)
class GroundAnnouncer:
    """The ground plan announced ``lead_s`` ahead: per satellite the latest maneuver announced by a time."""

    first_s: float
    """Epoch of the plan's first maneuver (s)."""
    interval_s: float
    """Interval between maneuvers (s); <= 0: no plan."""
    dv_m_s: float
    """Commanded +T impulse of each maneuver, both satellites (m/s); <= 0: no plan."""
    lead_s: float
    """How long before its epoch a maneuver reaches TAFF (s), > 0."""

    def announced_ordinal(self, t_s: float) -> int:
        """Number of the latest maneuver announced by ``t_s`` (epoch - lead <= t_s), 0 if none."""
        if self.interval_s <= 0.0 or self.dv_m_s <= 0.0 or t_s < self.first_s - self.lead_s:
            return 0
        k = int(math.floor((t_s + self.lead_s - self.first_s) / self.interval_s)) + 1
        # the floor above and the epoch's own formula may disagree by a rounding at the boundary
        while k > 1 and ground_plan_epoch_s(first_s=self.first_s, interval_s=self.interval_s, ordinal=k) - self.lead_s > t_s:
            k -= 1
        return k

    def view(self, t_s: float, orbit: Mapping[str, Any]) -> dict[str, Any]:
        """The orbit unit's outputs as TAFF's a-priori inputs read them at ``t_s``: the report rows
        (``<who>_ground_man_count``, ``_epoch``, ``_dv_cmd_rtn_*``) replaced by the announcement."""
        view = dict(orbit)
        k = self.announced_ordinal(t_s)
        epoch = ground_plan_epoch_s(first_s=self.first_s, interval_s=self.interval_s, ordinal=k) if k else 0.0
        for who in WHO:
            view[f"{who}_ground_man_count"] = k
            view[f"{who}_ground_man_epoch"] = epoch
            for c, dv in zip(RTN, (0.0, self.dv_m_s if k else 0.0, 0.0)):
                view[f"{who}_ground_man_dv_cmd_rtn_{c}"] = dv
        return view


__all__ = ["GroundAnnouncer"]


def ground_announcer(plan) -> GroundAnnouncer | None:
    """The ground plan of ``plan`` (a :class:`~master.experiment.plan.RunPlan`) announced ahead to
    TAFF, or None: the orbit unit's after-the-fact report (``announce_lead_s`` = 0, or a foreign
    taff unit without the a-priori inputs)."""
    lead = plan.scenario.announce_lead_s
    if lead <= 0.0 or not any(c.dst.startswith("apriori_") for c in plan.connections()):
        return None
    return GroundAnnouncer(first_s=float(plan.parameter("orbit", "ground_man_first")),
                           interval_s=float(plan.parameter("orbit", "ground_man_interval")),
                           dv_m_s=float(plan.parameter("orbit", "ground_man_dv")), lead_s=lead)
