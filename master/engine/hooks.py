"""The run-time hooks on the wires: what each unit reads and what its outputs become, step by step.

The faults on the wires live here, in the master (the units stay unaware of the test); the
ones the sensor unit models itself are its parameters (:func:`master.experiment.faults.gnss_parameters`).
Each unit has one hooks object, built once per run by :func:`unit_hooks` from the plan's faults,
with three explicit methods that :meth:`master.engine.cosim.CoSimulation.step` calls in order:

- :meth:`UnitHooks.before_step` (``t_s``: the time the update reaches): the taff unit's
  telecommand schedule moves on; the telecommands in force are the outputs of the ``ground``
  source of the connection table (:data:`master.experiment.connections.GROUND`), wired into the
  taff unit's ``tc_*`` inputs like any other row;
- :meth:`UnitHooks.inputs` (the latest outputs of every source, as the unit reads them): a
  command the thrusters never receive or receive scaled (orbit), a withheld a-priori
  announcement and the ground's telecommands (taff);
- :meth:`UnitHooks.outputs` (what the unit produced, corrupted in place): NaN or frozen
  navigation solutions (gnss), so that the record shows what TAFF saw; the taff unit's replies
  late or lost on the link (``link_latency``, ``link_drop``), so that the record shows what the
  master got.

A unit without a fault on its wires gets a :class:`UnitHooks`: it reads ``latest`` as it is.
All decisions depend only on the time and the values seen, so a resumed run repeats them; what
a hooks object decided and saw so far is its part of a checkpoint (:data:`HOOKS_STATE`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from fmu_support.interface import AXES, RTN, WHO
from fmu_support.state_format import INT, NUMBER, STR, Attrs, ByClass, DictOf, Keys, Named, SetOf, Tuple
from master.experiment.connections import GROUND
from master.experiment.faults import NAN_VALUES, Fault

NAV_FIELDS = {who: tuple(f"{who}_nav_{q}_ecef_{a}" for q in ("r", "v") for a in AXES) for who in WHO}
APRIORI_SOURCES = {who: (f"{who}_ground_man_count", f"{who}_ground_man_epoch", *(f"{who}_ground_man_dv_cmd_rtn_{c}" for c in RTN)) for who in WHO}
COMMAND_OUTPUTS = ("cmd_id", "cmd_epoch", *(f"cmd_dv_rtn_{c}" for c in RTN))

Latest = Mapping[str, Mapping[str, Any]]


class UnitHooks:
    """A unit with no fault on its wires: the hooks every unit has, each doing nothing."""

    def before_step(self, t_s: float) -> None:
        """Before the unit's update that reaches ``t_s`` (s)."""

    def inputs(self, latest: Latest) -> Latest:
        """The outputs of every source as the unit reads them (here: ``latest`` itself)."""
        return latest

    def outputs(self, t_s: float, values: dict[str, Any]) -> None:
        """The unit's outputs for ``t_s``, edited in place (here: left alone)."""


class ThrusterHooks(UnitHooks):
    """orbit: the command the thrusters receive, dropped or scaled when its epoch is in the window
    of a ``thruster_failure`` / ``thruster_scale`` fault (each command judged once, by its epoch)."""

    def __init__(self, faults: tuple[Fault, ...]):
        self.faults = faults
        self._cmd_decision: dict[int, float] = {}
        self._cmd_forwarded: dict[str, float] = {}
        self.commands_dropped = 0
        self.commands_scaled = 0

    def inputs(self, latest: Latest) -> Latest:
        return {**latest, "taff": self.command_view(latest["taff"])}

    def command_view(self, taff: Mapping[str, float]) -> dict[str, float]:
        """The command the thrusters receive: dropped or scaled when its epoch is in a fault window."""
        cmd_id = int(taff["cmd_id"])
        if cmd_id not in self._cmd_decision and cmd_id != 0:
            scale = 1.0
            for f in self.faults:
                if f.active(float(taff["cmd_epoch"])):
                    scale = f.scale
            self._cmd_decision[cmd_id] = scale
            if scale == 0.0:
                self.commands_dropped += 1
            elif scale != 1.0:
                self.commands_scaled += 1
        scale = self._cmd_decision.get(cmd_id, 1.0)
        if scale == 0.0:  # never reaches the thrusters: the orbit unit keeps seeing the last one passed on
            return {**taff, **self._cmd_forwarded} if self._cmd_forwarded else {**taff, "cmd_id": 0}
        view = dict(taff)
        if scale != 1.0:
            for c in RTN:
                view[f"cmd_dv_rtn_{c}"] = scale * taff[f"cmd_dv_rtn_{c}"]
        self._cmd_forwarded = {k: view[k] for k in COMMAND_OUTPUTS}
        return view


class NavHooks(UnitHooks):
    """gnss: the solutions of a ``nan_solution`` (NaN/inf, still flagged valid) or
    ``stuck_solution`` fault (the last solution before the window, held and still valid)."""

    def __init__(self, faults: tuple[Fault, ...]):
        self.faults = faults
        self._last_nav: dict[str, float] = {}
        self._frozen: dict[int, dict[str, float]] = {}

    def outputs(self, t_s: float, values: dict[str, Any]) -> None:
        self.nav(t_s, values)

    def nav(self, t_s: float, gnss: dict[str, float]) -> None:
        """Corrupt the solutions of time ``t_s`` in place (NaN/inf, held values)."""
        good = dict(gnss)
        for i, f in enumerate(self.faults):
            if not f.active(t_s):
                continue
            whos = WHO if f.target == "both" else (f.target,)
            if f.kind == "nan_solution":
                for who in whos:
                    for name in NAV_FIELDS[who]:
                        gnss[name] = NAN_VALUES[f.value]
                    gnss[f"{who}_nav_valid"] = 1  # fmi2Boolean as pulled: an int
            else:  # stuck_solution: the last solution before the window, held and still valid
                if i not in self._frozen:
                    self._frozen[i] = {n: self._last_nav.get(n, good[n]) for who in whos for n in (*NAV_FIELDS[who], f"{who}_nav_valid")}
                gnss.update(self._frozen[i])
        self._last_nav = good


class TaffHooks(UnitHooks):
    """taff: the ground's telecommands (a ``telecommand`` fault's set at its ``start_s``, the
    previous values set back at its ``end_s``), the a-priori reports, one withheld for good
    when an ``unannounced_maneuver`` fault's window holds its epoch, and the link's replies.

    The link, in simulated time (so a run is reproducible): the reply of the update reaching t
    arrives at t, or ``ceil(delay_s / h)`` steps later when a ``link_latency`` fault is active at
    t, or never under a ``link_drop`` fault; at each update the master holds the newest reply
    (by the time it was sent) that has arrived.  A maneuver command persists in every later reply
    (``cmd_id`` and its epoch), so a late or lost reply delays it to the next one that arrives."""

    def __init__(self, unannounced: tuple[Fault, ...], telecommand: tuple[Fault, ...], *, telecommands_before: Mapping[str, Any],
                 link: tuple[Fault, ...] = (), step_s: float = 10.0):
        self.link = link
        self.step_s = step_s
        self._link_pending: dict[int, dict[str, float]] = {}
        """Replies on their way, by the step (update time / h) they arrive at."""
        self._link_sent = {}
        """The send time of each pending reply, by its arrival step."""
        self._link_held: dict[str, float] = {}
        self._link_held_sent = -1.0
        self.replies_late = self.replies_lost = 0
        self.unannounced = unannounced
        self.telecommand = tuple(sorted(telecommand, key=lambda f: f.start_s))
        self._tc_before = dict(telecommands_before)
        self._tc_events = tuple(sorted([(f.start_s, 1, i) for i, f in enumerate(self.telecommand)]
                                       + [(f.end_s, 0, i) for i, f in enumerate(self.telecommand)]))
        self._tc_next = 0
        self.telecommands = {k: self._tc_before[k] for k in ground_outputs(self.telecommand)}
        """The ground's outputs: the telecommands in force, of the names the faults change."""
        self._apriori_forwarded: dict[str, dict[str, float]] = {}
        self._withheld: set[tuple[str, int]] = set()
        self.announcements_withheld = 0

    def before_step(self, t_s: float) -> None:
        self.telecommands.update(self.telecommand_changes(t_s))

    def inputs(self, latest: Latest) -> Latest:
        view = {**latest, GROUND: self.telecommands} if self.telecommand else dict(latest)
        if self.unannounced:
            view["orbit"] = self.apriori_view(latest["orbit"])
        return view

    def apriori_view(self, orbit: Mapping[str, float]) -> dict[str, float]:
        """The orbit outputs TAFF reads: a withheld announcement keeps the last one passed on."""
        view = dict(orbit)
        for who in WHO:
            names = APRIORI_SOURCES[who]
            count = int(orbit[names[0]])
            if count > 0 and any(f.target == who and f.active(float(orbit[names[1]])) for f in self.unannounced):
                if (who, count) not in self._withheld:
                    self._withheld.add((who, count))
                    self.announcements_withheld += 1
                view.update(self._apriori_forwarded.get(who, {n: 0 for n in names}))
            else:
                self._apriori_forwarded[who] = {n: orbit[n] for n in names}
        return view

    def outputs(self, t_s: float, values: dict[str, Any]) -> None:
        if self.link:
            self.link_view(t_s, values)

    def _arrival_step(self, t_s: float) -> int | None:
        """The step the reply sent at ``t_s`` arrives at (None: lost)."""
        k = round(t_s / self.step_s)
        for f in self.link:
            if f.active(t_s):
                if f.kind == "link_drop":
                    return None
                k = max(k, round(t_s / self.step_s) + math.ceil(f.delay_s / self.step_s - 1e-9))
        return k

    def link_view(self, t_s: float, values: dict[str, Any]) -> None:
        """The reply the master holds at ``t_s`` in place of the one just sent (edited in place)."""
        k_now = round(t_s / self.step_s)
        arrive = self._arrival_step(t_s)
        if arrive is None:
            self.replies_lost += 1
        elif arrive > k_now:
            self.replies_late += 1
            self._link_pending[arrive] = dict(values)
            self._link_sent[arrive] = t_s
        else:
            self._link_held, self._link_held_sent = dict(values), t_s
        for k in sorted(k for k in self._link_pending if k <= k_now):
            sent, reply = self._link_sent.pop(k), self._link_pending.pop(k)
            if sent > self._link_held_sent:
                self._link_held, self._link_held_sent = reply, sent
        if self._link_held:
            values.update(self._link_held)

    def telecommand_changes(self, t_s: float) -> dict[str, Any]:
        """The telecommands that change at the update reaching ``t_s`` (empty when none)."""
        changes: dict[str, Any] = {}
        while self._tc_next < len(self._tc_events) and self._tc_events[self._tc_next][0] <= t_s:
            _, starting, i = self._tc_events[self._tc_next]
            f = self.telecommand[i]
            if starting:
                changes.update(f.telecommands)
            else:
                changes.update({k: self._tc_before[k] for k in f.telecommands})
            self._tc_next += 1
        return changes


def ground_outputs(faults: tuple[Fault, ...]) -> tuple[str, ...]:
    """The telecommands the ground source feeds: every ``tc_*`` name a ``telecommand`` fault sets, in order."""
    return tuple(dict.fromkeys(k for f in faults if f.kind == "telecommand" for k in f.telecommands))


def unit_hooks(faults: tuple[Fault, ...], *, telecommands_before: Mapping[str, Any]) -> dict[str, UnitHooks]:
    """One hooks object per unit for a run of these faults (they keep state: one set per run)."""

    def of(*kinds: str) -> tuple[Fault, ...]:
        return tuple(f for f in faults if f.kind in kinds)

    thruster, nav = of("thruster_failure", "thruster_scale"), of("nan_solution", "stuck_solution")
    unannounced, telecommand, link = of("unannounced_maneuver"), of("telecommand"), of("link_latency", "link_drop")
    return {
        "orbit": ThrusterHooks(thruster) if thruster else UnitHooks(),
        "gnss": NavHooks(nav) if nav else UnitHooks(),
        "taff": (TaffHooks(unannounced, telecommand, telecommands_before=telecommands_before, link=link)
                 if unannounced or telecommand or link else UnitHooks()),
    }


_NO_FAULT = Attrs(UnitHooks, {})
HOOKS_STATE = Keys({
    "orbit": ByClass(_NO_FAULT, Attrs(ThrusterHooks, {
        "_cmd_decision": DictOf(INT, NUMBER), "_cmd_forwarded": Named(NUMBER), "commands_dropped": INT, "commands_scaled": INT,
    }, fixed=("faults",))),
    "gnss": ByClass(_NO_FAULT, Attrs(NavHooks, {"_last_nav": Named(NUMBER), "_frozen": DictOf(INT, Named(NUMBER))}, fixed=("faults",))),
    "taff": ByClass(_NO_FAULT, Attrs(TaffHooks, {
        "_tc_next": INT, "telecommands": Named(NUMBER), "_apriori_forwarded": Named(Named(NUMBER)),
        "_withheld": SetOf(Tuple(STR, INT)), "announcements_withheld": INT,
        "_link_pending": DictOf(INT, Named(NUMBER)), "_link_sent": DictOf(INT, NUMBER), "_link_held": Named(NUMBER),
        "_link_held_sent": NUMBER, "replies_late": INT, "replies_lost": INT,
    }, fixed=("unannounced", "telecommand", "_tc_before", "_tc_events", "link", "step_s"))),
})
"""What each unit's hooks decided and saw so far (their part of a checkpoint, as JSON); the rest
is the plan's faults, rebuilt on resumption."""

__all__ = ["HOOKS_STATE", "NavHooks", "TaffHooks", "ThrusterHooks", "UnitHooks", "ground_outputs", "unit_hooks"]
