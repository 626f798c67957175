"""Events placed between the two burns of a steady-state in-plane pair, on the synthetic truth.

The closed loop of ``synthetic.run_flight`` (J2 truth, noise-free relative positions: what is
measured is the state machine's logic, not the filter's noise) is run with in-plane control
at N orbits until the first burn M1 of a pair is commanded; the loop is then copied and each
copy is given one event between M1 and M2:

| event | what happens |
|---|---|
| ``none`` | nothing (the reference) |
| ``ground`` | a 5 cm/s along-track ground maneuver of both satellites a quarter orbit after M1, announced to TAFF after M1 was commanded (a late upload; announced earlier, the pair would not have been planned across it); executed exactly on both, so the relative orbit is untouched, but the filter adds its 2 % execution uncertainty to the covariance: sigma_Da stays above the 1.5 m convergence limit for about a third of an orbit |
| ``isl_outage`` | no leader solution for 15 min ending 60 s before M2's epoch: no fresh data in M2's whole command window |
| ``outlier`` | a 1 km radial jump of the leader's solution at the first update of M2's command window (t_M2 - lead), rejected by the gate |
| ``disable`` | ``tc_inplane_enabled`` set to false a quarter orbit after M1 |
| ``exclusion`` | an exclusion window of +-5 min around M2's epoch set by telecommand a quarter orbit after M1 |

Started at Da = 0, De and Di nominal and Du at its target Du^t (Eq. 38), so the first pair is
already a steady-state one.  ``python tests/pair_events.py`` prints the peak of
|Du - Du^n| of each event over the pair's control period and the next pair's half orbit.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace

import numpy as np

from synthetic import LEADER_DEFAULT, run_flight, secular_formation
from taff_fmu.constants import GM_EARTH_M3_S2
from taff_fmu.dynamics import eccentricity_phase_rate_rad_s
from taff_fmu.flight import AprioriManeuver, NavSolution, TaffFlightSoftware
from taff_fmu.guidance import control_period_s, plan_cycle, rotation_2d
from taff_fmu.roe import DU
from taff_fmu.telecommands import Telecommands

NOMINAL_ROE_M = (0.0, -150.0, -259.0, 0.0, 500.0, 65.0)
"""The paper's TanDEM-X formation (the telecommand default)."""
GROUND_DV_M_S = 0.05
"""The paper's ground maneuver: 5 cm/s along-track on both satellites (Sec. III.B)."""
OUTAGE_S, OUTAGE_END_BEFORE_M2_S = 900.0, 60.0
OUTLIER_JUMP_M = 1000.0
EXCLUSION_HALF_WIDTH_S = 300.0
LEADER_E = 0.0
"""A circular leader: the flight software's model (Eqs. 8, 50) is first order in e, and with the
paper's e = 0.001 its Da estimate moves by ~3 cm while the covariance is inflated after a
ground maneuver -- 5 m of Du at the end of an N = 15 period (137 m of Du per m of Da), a filter
effect that would hide the state machine's (docs/taff.md has both figures)."""
FIRST_BURN_EXPECTED_ORBITS = 1.6
"""M1 comes about this long after the start (convergence, then the wait for u_M1)."""
EVENTS = ("none", "ground", "isl_outage", "outlier", "disable", "exclusion")


@dataclass
class PairRun:
    """The loop copied when M1 was commanded, and what it needs to go on."""

    n_orbits: int
    fsw: TaffFlightSoftware
    truth: object
    rng: np.random.Generator
    step: int
    """Index of the next 10 s update."""
    t1_s: float
    t2_s: float
    tc: Telecommands
    records: list = field(default_factory=list)

    @property
    def orbit_s(self) -> float:
        return 2.0 * math.pi / self.fsw.filter.n_rad_s

    @property
    def period_s(self) -> float:
        return control_period_s(self.n_orbits, self.fsw.filter.n_rad_s)


def promised_window_m(fsw: TaffFlightSoftware) -> float:
    """Half-width of the Du band the guidance promises about Du^n: |Du^t - Du^n| (Eqs. 34-38, 43),
    from the guidance functions with the filter's orbit and the telecommands in force (m)."""
    f, tc = fsw.filter, fsw.tc
    g = plan_cycle(
        roe_nominal_m=np.asarray(tc.roe_nominal_m, dtype=float),
        n_orbits=tc.control_period_orbits,
        n_rad_s=f.n_rad_s,
        a_m=f.a_m,
        i_rad=f.i_rad,
        da_rate_m_s=fsw.inplane.da_drift_rate_m_s,
        compensate_drift=tc.drift_compensation,
    )
    return abs(g.adu_target_m - tc.roe_nominal_m[DU])


def start_at_first_burn(
    n_orbits: int, *, nominal_roe_m=NOMINAL_ROE_M, mean_anomaly_rad: float = 0.3, max_orbits: float = 6.0, apriori=(), ground_impulse_s: float | None = None
) -> PairRun:
    """Run the loop from a steady state until the first M1 is commanded; return it there.

    ``apriori`` is announced from the start; ``ground_impulse_s`` executes the paper's ground
    maneuver (exactly, both satellites) at that epoch.
    """
    tc = Telecommands(inplane_enabled=True, control_period_orbits=n_orbits, roe_nominal_m=tuple(nominal_roe_m))
    a, i = LEADER_DEFAULT["a"], LEADER_DEFAULT["i"]
    n = math.sqrt(GM_EARTH_M3_S2 / a**3)
    nominal = np.asarray(nominal_roe_m, dtype=float)
    g = plan_cycle(roe_nominal_m=nominal, n_orbits=n_orbits, n_rad_s=n, a_m=a, i_rad=i)
    # De at the end of its window (De^t = R(dphi_T / 2) De^n, Eq. 22) when M1 comes, so that the
    # first pair corrects the full chord of the steady state
    phi_dot = eccentricity_phase_rate_rad_s(n_rad_s=n, a_m=a, i_rad=i)
    dphi = phi_dot * control_period_s(n_orbits, n)
    de0 = rotation_2d(0.5 * dphi - phi_dot * FIRST_BURN_EXPECTED_ORBITS * 2.0 * math.pi / n) @ nominal[1:3]
    roe0 = (0.0, *de0, *nominal[3:5], g.adu_target_m)
    truth = secular_formation(roe0_m=roe0, mean_anomaly_rad=mean_anomaly_rad, leader_e=LEADER_E)
    if ground_impulse_s is not None:
        for sat in (0, 1):
            truth.impulse(ground_impulse_s, sat, (0.0, GROUND_DV_M_S, 0.0))
    fsw = TaffFlightSoftware(telecommands=tc)
    rng = np.random.default_rng(11)
    records = []
    for k in range(1, int(max_orbits * 569)):
        records += run_flight(fsw, truth, steps=1, rng=rng, sigma_rtn_m=np.zeros(3), tc=tc, start_step=k, apriori=apriori)
        c = records[-1][1].new_command
        if c is not None and c.source == "inplane-1":
            return PairRun(n_orbits, fsw, truth, rng, k + 1, c.epoch_s, fsw.inplane.t2_s, tc, records)
    raise RuntimeError("no first burn commanded")


def fork(run: PairRun) -> PairRun:
    """An independent copy of the loop (flight software, truth, noise generator)."""
    return PairRun(run.n_orbits, copy.deepcopy(run.fsw), copy.deepcopy(run.truth), copy.deepcopy(run.rng), run.step, run.t1_s, run.t2_s, run.tc, list(run.records))


def advance(run: PairRun, until_s: float, *, tc: Telecommands | None = None, corrupt=None, apriori=()) -> None:
    """Close the loop up to ``until_s`` (noise-free relative positions)."""
    steps = int(round(until_s / 10.0)) - run.step + 1
    if steps <= 0:
        return
    run.records += run_flight(
        run.fsw, run.truth, steps=steps, rng=run.rng, sigma_rtn_m=np.zeros(3), tc=tc or run.tc, corrupt=corrupt, start_step=run.step, apriori=apriori
    )
    run.step += steps


def play(base: PairRun, event: str) -> PairRun:
    """One event between M1 and M2 on a copy of ``base``, run over the pair's period and the next pair."""
    run = fork(base)
    quarter = run.t1_s + 0.25 * run.orbit_s
    end = run.t1_s + run.period_s + 0.5 * run.orbit_s + 600.0
    lead = run.tc.cmd_lead_time_s
    if event == "none":
        advance(run, end)
    elif event == "ground":
        epoch = quarter
        dv = (0.0, GROUND_DV_M_S, 0.0)
        for sat in (0, 1):
            run.truth.impulse(epoch, sat, dv)
        announced = (AprioriManeuver(True, 1, epoch, dv), AprioriManeuver(False, 1, epoch, dv))
        advance(run, end, apriori=announced)
    elif event == "isl_outage":
        t_end = run.t2_s - OUTAGE_END_BEFORE_M2_S
        t_start = t_end - OUTAGE_S

        def corrupt(k, chaser, leader):
            return (chaser, NavSolution.missing()) if t_start <= 10.0 * k < t_end else (chaser, leader)

        advance(run, end, corrupt=corrupt)
    elif event == "outlier":
        k_out = math.ceil((run.t2_s - lead) / 10.0)

        def corrupt(k, chaser, leader):
            if k != k_out:
                return chaser, leader
            r = np.asarray(leader.r_ecef_m)
            return chaser, NavSolution(tuple(r + OUTLIER_JUMP_M * r / np.linalg.norm(r)), leader.v_ecef_m_s, leader.valid)

        advance(run, end, corrupt=corrupt)
    elif event == "disable":
        advance(run, quarter)
        advance(run, end, tc=replace(run.tc, inplane_enabled=False))
    elif event == "exclusion":
        advance(run, quarter)
        window = replace(run.tc, exclusion_start_s=run.t2_s - EXCLUSION_HALF_WIDTH_S, exclusion_end_s=run.t2_s + EXCLUSION_HALF_WIDTH_S)
        advance(run, end, tc=window)
    else:
        raise ValueError(f"unknown event {event!r}")
    return run


def commands(run: PairRun) -> list:
    """Every command of the run, in order."""
    return [o.new_command for _, o, _ in run.records if o.new_command is not None]


def orphaned_first_burns(run: PairRun) -> int:
    """First burns not followed by a second before the next first burn or the end of the run
    (a first burn still waiting for its second at the end is not counted)."""
    sources = [c.source for c in commands(run)]
    orphans = 0
    for k, s in enumerate(sources):
        if s != "inplane-1":
            continue
        rest = sources[k + 1 :]
        nxt = next((r for r in rest if r in ("inplane-1", "inplane-2")), None)
        if nxt == "inplane-1" or (nxt is None and run.fsw.inplane.state != 4):
            orphans += 1
    return orphans


def peak_du_error_m(run: PairRun) -> float:
    """max |Du - Du^n| of the truth from M1 of the disturbed pair to the run's end (m)."""
    du_n = NOMINAL_ROE_M[DU]
    return max(abs(x[DU] - du_n) for t, _, x in run.records if t >= run.t1_s)


def main() -> None:
    for n_orbits in (3, 15):
        base = start_at_first_burn(n_orbits)
        promised = promised_window_m(base.fsw)
        print(f"N = {n_orbits}: promised |Du^t - Du^n| = {promised:.2f} m (bound {1.05 * promised + 1.0:.2f} m)")
        for event in EVENTS:
            run = play(base, event)
            print(f"  {event:10s} peak |Du - Du^n| = {peak_du_error_m(run):7.2f} m, first burns without their second: {orphaned_first_burns(run)}, "
                  f"commands: {' '.join(c.source for c in commands(run))}")


if __name__ == "__main__":
    main()
