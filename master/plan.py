"""The run plan: what a scenario (and its faults) makes each unit receive, in one place.

``RunPlan.from_scenario(scenario)`` gives

- :attr:`RunPlan.start_values`: per unit, the values the master sets before initialisation
  (the scenario's keys; the orbit and gnss seeds derived from the scenario seed unless given;
  the orbit epoch copied to the gnss unit; the sensor faults as gnss parameters; the initial telecommands, with an exclusion-window
  fault's window, on taff).  Keys the scenario leaves out take the FMU's default and are not set;
- :attr:`RunPlan.telecommands`: every ``tc_*`` input in force at t = 0 (defaults included),
  from which the nominal formation and the control period are read;
- :meth:`RunPlan.wire_faults`: the hooks of the faults on the wires, one per unit;
- :meth:`RunPlan.fingerprint`: what a resumed run (the checkpoint) and a resumed campaign
  must share with the original;
- :meth:`RunPlan.to_toml`: the scenario as a file the loader reads back, faults included.
- :attr:`RunPlan.foreign`: the FMUs a scenario's ``[units]`` (``taff run --fmu``) puts in the
  units' places, each checked against its unit's interface (:func:`master.fmu_check.check_fmu`,
  :class:`~master.fmu_check.UnitRefused` when one cannot run); for such a unit the start values
  hold only what the FMU has, plus the interface defaults its own start values differ from, the
  connection table loses the inputs it lacks (not fed), and :meth:`RunPlan.fmu_paths` gives its
  file instead of the project's build.

The master (:mod:`master.cosim`), ``export-ssp``, the checkpoint, ``montecarlo`` and ``faults``
all take what they give the units from here.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from master.build import ensure_built
from master.connections import UNIT_ORDER, Connection, connections
from master.faults import FaultInjector, gnss_parameters, initial_telecommands
from master.fmu_check import FmuCheck, UnitRefused, check_fmu
from master.ground import GroundAnnouncer
from master.scenario import Scenario
from master.schema import INT_MAX, INTERFACES, STEP_S
from orbit_fmu.interface import GM_EARTH_M3_S2

_ROE = ("da", "dex", "dey", "dix", "diy", "du")


def gnss_seed(scenario_seed: int) -> int:
    """The gnss unit's seed derived from the scenario seed (the orbit unit takes the seed itself)."""
    return (scenario_seed * 7919 + 1) % INT_MAX


def orbit_steps(leader_a_m: float) -> int:
    """Whole communication steps in one Keplerian orbit of semimajor axis ``leader_a_m`` (at least 1)."""
    return max(1, int(2.0 * math.pi * math.sqrt(leader_a_m**3 / GM_EARTH_M3_S2) // STEP_S))


@dataclass(frozen=True)
class RunPlan:
    """Scenario + faults -> what each unit gets (module docstring)."""

    scenario: Scenario
    start_values: Mapping[str, Mapping[str, Any]]
    telecommands: Mapping[str, Any]
    foreign: Mapping[str, FmuCheck] = field(default_factory=dict)
    """The checks of the FMUs run in a unit's place (the scenario's ``[units]``), by unit."""

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> "RunPlan":
        """The plan of a scenario; raises :class:`~master.fmu_check.UnitRefused` (one line per
        problem) when an FMU of its ``[units]`` cannot run in the testbed."""
        orbit = {**scenario.orbit}
        orbit.setdefault("seed", scenario.seed)
        gnss = {**scenario.gnss}
        gnss.setdefault("seed", gnss_seed(scenario.seed))
        if "epoch_utc" in scenario.orbit:  # the measurement model's constellation and Sun need the epoch
            gnss.setdefault("epoch_utc", scenario.orbit["epoch_utc"])
        if scenario.faults:
            gnss = gnss_parameters(scenario.faults, gnss)
        tcs = initial_telecommands(scenario.faults, scenario.telecommands)
        taff = {**scenario.taff, **tcs}
        defaults = {n: v for n, v in INTERFACES["taff"].defaults("input").items() if n.startswith("tc_")}
        start_values = {"orbit": orbit, "gnss": gnss, "taff": taff}
        foreign = {unit: check_fmu(unit, path, start_values=start_values[unit]) for unit, path in scenario.units.items()}
        refused = [f"{unit} unit, {check.path}: {problem}" for unit, check in foreign.items() for problem in check.problems]
        if refused:
            raise UnitRefused(refused)
        for unit, check in foreign.items():
            start_values[unit] = {**check.defaults_set, **{k: v for k, v in start_values[unit].items() if k in check.variables}}
        return cls(scenario=scenario, start_values=start_values, telecommands={**defaults, **tcs}, foreign=foreign)

    # -- what the scenario says, through the units' defaults ---------------------------------
    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def steps(self) -> int:
        return self.scenario.steps

    @property
    def orbit_steps(self) -> int:
        """Communication steps in one Keplerian orbit of the leader (the checkpoint interval)."""
        return orbit_steps(self.parameter("orbit", "leader_a"))

    @property
    def orbit_s(self) -> float:
        """One orbit on the step grid, s: control figures are taken after it, recovery within it."""
        return self.orbit_steps * STEP_S

    @property
    def control_period_orbits(self) -> int:
        return int(self.telecommands["tc_control_period_orbits"])

    @property
    def roe_nominal_m(self) -> tuple[float, ...]:
        """The nominal formation in force at t = 0 (Da, aDex, aDey, aDix, aDiy, aDu), m."""
        return tuple(float(self.telecommands[f"tc_roe_nominal_{c}"]) for c in _ROE)

    def parameter(self, unit: str, name: str) -> Any:
        """A unit's value of ``name``: the plan's start value, else the unit's default."""
        return self.start_values[unit].get(name, INTERFACES[unit][name].default)

    def connections(self) -> tuple[Connection, ...]:
        """The connection table of this run (a satellite's a-priori rows cut when not announced;
        the rows into an input a foreign FMU lacks cut: not fed)."""
        table = connections(announce_leader=self.scenario.announces("leader"), announce_chaser=self.scenario.announces("chaser"))
        return tuple(c for c in table if c.dst_unit not in self.foreign or c.dst in self.foreign[c.dst_unit].variables)

    def fmu_paths(self) -> dict[str, Path]:
        """The FMU of each unit: the foreign one, else the project's (built if stale)."""
        return {unit: self.foreign[unit].path if unit in self.foreign else ensure_built(unit) for unit in UNIT_ORDER}

    def checkpoint_blocker(self) -> str:
        """Why this run can write no checkpoint ("" when it can): a foreign FMU without state get/set."""
        return "; ".join(b for b in (c.checkpoint_blocker() for c in self.foreign.values()) if b)

    def ground_announcer(self) -> GroundAnnouncer | None:
        """The ground plan announced ahead to TAFF (master/ground.py), or None: the orbit unit's
        after-the-fact report (``announce_lead_s`` = 0, or a foreign taff unit without the
        a-priori inputs)."""
        lead = self.scenario.announce_lead_s
        if lead <= 0.0 or not any(c.dst.startswith("apriori_") for c in self.connections()):
            return None
        return GroundAnnouncer(first_s=float(self.parameter("orbit", "ground_man_first")), interval_s=float(self.parameter("orbit", "ground_man_interval")),
                               dv_m_s=float(self.parameter("orbit", "ground_man_dv")), lead_s=lead)

    def wire_faults(self) -> FaultInjector:
        """A fresh injector of this run's faults (its hooks keep state: one per run)."""
        return FaultInjector(self.scenario.faults, telecommands_before=dict(self.telecommands))

    def fingerprint(self) -> str:
        """What must not change between a run and its resumption: every unit's start values,
        the ground links, the faults and the foreign FMUs (the length may change)."""
        parts = [sorted(self.start_values[n].items()) for n in UNIT_ORDER]
        parts += [sorted(self.scenario.ground.items()), [sorted(f.to_table().items()) for f in self.scenario.faults]]
        if self.foreign:  # another FMU, another run (absent for the project's own: older checkpoints stay valid)
            parts.append(sorted((unit, check.sha256) for unit, check in self.foreign.items()))
        return hashlib.sha256(repr(parts).encode()).hexdigest()

    def to_toml(self, *, comment: str = "") -> str:
        """The scenario as a TOML file the loader reads back as the same scenario (faults included)."""
        return self.scenario.to_toml(comment=comment)


__all__ = ["RunPlan", "gnss_seed", "orbit_steps"]
