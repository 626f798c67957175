"""The run-time hooks on the wires between the units: the faults the master applies step by step."""

from __future__ import annotations

from typing import Any

from fmu_support.state_format import INT, NUMBER, STR, Attrs, DictOf, Named, SetOf, Tuple
from master.experiment.faults import NAN_VALUES, RTN, WHO, AXES, Fault

NAV_FIELDS = {who: tuple(f"{who}_nav_{q}_ecef_{a}" for q in ("r", "v") for a in AXES) for who in WHO}
APRIORI_SOURCES = {who: (f"{who}_ground_man_count", f"{who}_ground_man_epoch", *(f"{who}_ground_man_dv_cmd_rtn_{c}" for c in RTN)) for who in WHO}
COMMAND_OUTPUTS = ("cmd_id", "cmd_epoch", *(f"cmd_dv_rtn_{c}" for c in RTN))


class FaultInjector:
    """The faults the master applies on the wires between the units, step by step.

    The co-simulation calls three hooks for every unit, whatever the faults:
    :meth:`input_changes` (inputs to set before its step: telecommands on taff),
    :meth:`inputs` (the source outputs it reads: a command the thrusters never receive or
    receive scaled, a withheld a-priori announcement) and :meth:`outputs` (what it produced,
    corrupted in place: NaN or frozen solutions, so the record shows what TAFF saw).
    All decisions depend only on the time and the values seen, so a resumed run repeats them.
    """

    def __init__(self, faults: tuple[Fault, ...], *, telecommands_before: dict[str, Any]):
        self.faults = faults
        self._nav = [f for f in faults if f.kind in ("nan_solution", "stuck_solution")]
        self._thruster = [f for f in faults if f.kind in ("thruster_failure", "thruster_scale")]
        self._unannounced = [f for f in faults if f.kind == "unannounced_maneuver"]
        self._tc = sorted((f for f in faults if f.kind == "telecommand"), key=lambda f: f.start_s)
        self._tc_before = dict(telecommands_before)
        self._tc_events = sorted([(f.start_s, 1, i) for i, f in enumerate(self._tc)] + [(f.end_s, 0, i) for i, f in enumerate(self._tc)])
        self._tc_next = 0
        self._last_nav: dict[str, float] = {}
        self._frozen: dict[int, dict[str, float]] = {}
        self._cmd_decision: dict[int, float] = {}
        self._cmd_forwarded: dict[str, float] = {}
        self._apriori_forwarded: dict[str, dict[str, float]] = {}
        self._withheld: set[tuple[str, int]] = set()
        self.commands_dropped = 0
        self.commands_scaled = 0
        self.announcements_withheld = 0
        # per unit: (source unit, view method) of the wires into it, output corruption, input changes
        self._views = {unit: (src, view) for unit, src, view, active in (
            ("orbit", "taff", "command_view", self._thruster), ("taff", "orbit", "apriori_view", self._unannounced)) if active}
        self._corrupt = {"gnss": "nav"} if self._nav else {}
        self._changes = {"taff": "telecommand_changes"} if self._tc else {}

    # -- the hooks, one call per unit and step -------------------------------------------------
    def input_changes(self, unit: str, t_s: float) -> dict[str, Any]:
        """Inputs of ``unit`` to set before its update at ``t_s`` (empty when none)."""
        method = self._changes.get(unit)
        return getattr(self, method)(t_s) if method else {}

    def inputs(self, unit: str, latest: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
        """The outputs of every unit as ``unit`` reads them: ``latest``, or a view of it."""
        hook = self._views.get(unit)
        if hook is None:
            return latest
        src, view = hook
        return {**latest, src: getattr(self, view)(latest[src])}

    def outputs(self, unit: str, t_s: float, values: dict[str, float]) -> None:
        """Corrupt the outputs ``unit`` produced for ``t_s``, in place."""
        method = self._corrupt.get(unit)
        if method:
            getattr(self, method)(t_s, values)

    # -- gnss -> taff --------------------------------------------------------------------
    def nav(self, t_s: float, gnss: dict[str, float]) -> None:
        """Corrupt the solutions of time ``t_s`` in place (NaN/inf, held values)."""
        good = dict(gnss)
        for i, f in enumerate(self._nav):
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

    # -- taff -> orbit -------------------------------------------------------------------
    def command_view(self, taff: dict[str, float]) -> dict[str, float]:
        """The command the thrusters receive: dropped or scaled when its epoch is in a fault window."""
        cmd_id = int(taff["cmd_id"])
        if cmd_id not in self._cmd_decision and cmd_id != 0:
            scale = 1.0
            for f in self._thruster:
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

    # -- orbit -> taff (a-priori ground maneuvers) ---------------------------------------
    def apriori_view(self, orbit: dict[str, float]) -> dict[str, float]:
        """The orbit outputs TAFF reads: a withheld announcement keeps the last one passed on."""
        view = dict(orbit)
        for who in WHO:
            names = APRIORI_SOURCES[who]
            count = int(orbit[names[0]])
            if count > 0 and any(f.target == who and f.active(float(orbit[names[1]])) for f in self._unannounced):
                if (who, count) not in self._withheld:
                    self._withheld.add((who, count))
                    self.announcements_withheld += 1
                view.update(self._apriori_forwarded.get(who, {n: 0 for n in names}))
            else:
                self._apriori_forwarded[who] = {n: orbit[n] for n in names}
        return view

    # -- master -> taff (telecommands) ---------------------------------------------------
    def telecommand_changes(self, t_s: float) -> dict[str, Any]:
        """The taff inputs to set before the update at ``t_s`` (empty when none)."""
        changes: dict[str, Any] = {}
        while self._tc_next < len(self._tc_events) and self._tc_events[self._tc_next][0] <= t_s:
            _, starting, i = self._tc_events[self._tc_next]
            f = self._tc[i]
            if starting:
                changes.update(f.telecommands)
            else:
                changes.update({k: self._tc_before[k] for k in f.telecommands})
            self._tc_next += 1
        return changes


INJECTOR_STATE = Attrs(FaultInjector, {
    "_tc_next": INT,
    "_last_nav": Named(NUMBER),
    "_frozen": DictOf(INT, Named(NUMBER)),
    "_cmd_decision": DictOf(INT, NUMBER),
    "_cmd_forwarded": Named(NUMBER),
    "_apriori_forwarded": Named(Named(NUMBER)),
    "_withheld": SetOf(Tuple(STR, INT)),
    "commands_dropped": INT,
    "commands_scaled": INT,
    "announcements_withheld": INT,
}, fixed=("faults", "_nav", "_thruster", "_unannounced", "_tc", "_tc_before", "_tc_events", "_views", "_corrupt", "_changes"))
"""What a :class:`FaultInjector` decided and saw so far (its part of a checkpoint, as JSON); the
rest is the plan's faults, rebuilt on resumption."""
