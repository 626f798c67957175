"""``taff faults``: run every scenario of ``scenarios/faults/`` and tabulate what TAFF did.

One row per fault entry: the fault, what the unit did (its flags and actions in the window and
the orbit after it), the peak control error during the fault and in the orbit after it (beside
the fault-free run's over the same span), the time to recover, the maneuvers commanded from an
invalid or unconverged estimate and the first burns of in-plane pairs left without their second
(both must be 0), and the check of the behaviour docs/faults.md promises for the kind.

Definitions (also in docs/faults.md):

- control error: |ctrl_err| (3-D, m), true relative position minus the nominal formation's;
- recovered: from the first update at or after the fault's end from which, for 600 s without a
  break, the filter is converged and the estimate is within 5x the convergence limits of the
  truth (Da 7.5 m, a|De| 20 m, a|Di| 20 m, aDu 40 m: a gross-error detector, the nominal
  errors stay below half of it); the time to recover is counted from the fault's end;
- commanded while invalid: a new ``cmd_id`` at an update that is not converged or whose input
  was missing, invalid, inconsistent, rejected or out of time (``BAD_INPUT`` flags), other than
  the second burn of a pair in progress, which is always commanded and flagged then
  (``SECOND_FROM_PREDICTION`` / ``SECOND_PLANNED``);
- first burns without their second: a command that put the in-plane machine in SECOND_PENDING
  (4) after which the machine left that state without commanding the second burn (-> 5); a pair
  still pending at the end of the run is not counted.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmu_support.interface import ROE
from master.engine.cosim import run_scenario
from master.fmutools.build import UNITS, project_fmus
from master.experiment.faults import Fault
from master.experiment.plan import RunPlan
from master.experiment.scenario import SCENARIO_DIR, Scenario, load_scenario
from taff_fmu.interface import Flag, InPlaneState

FAULT_DIR = SCENARIO_DIR / "faults"
HOLD_S = 600.0
RECOVERY_LIMITS_M = (7.5, 20.0, 20.0, 40.0)
BAD_INPUT = (Flag.CHASER_MISSING | Flag.LEADER_MISSING | Flag.CHASER_INVALID_VALUES | Flag.LEADER_INVALID_VALUES
             | Flag.INCONSISTENT_PAIR | Flag.MEASUREMENT_REJECTED | Flag.TIME_INVALID | Flag.INTERNAL_ERROR
             | Flag.CHASER_STALE | Flag.LEADER_STALE)
SECOND_BURN_FLAGS = Flag.SECOND_FROM_PREDICTION | Flag.SECOND_PLANNED
"""Flags of a second burn commanded without a fresh, usable estimate (completing a pair)."""
SHOWN_FLAGS = tuple(f for f in Flag if f.value)
LATE_MARGIN_S = 120.0
"""A command that reaches the master this long before its epoch is in time for its burn (s): more
than half the longest burn TAFF commands (max_dv 0.05 m/s at 40 mN, 1340 kg: 1675 s is refused
as too long; an in-plane burn of a few mm/s lasts about 100 s)."""


@dataclass
class FaultRow:
    scenario: str
    fault: Fault
    did: str
    peak_during_m: float
    peak_after_m: float
    peak_nominal_m: float
    recover_s: float
    commands_in_window: int
    commands_invalid: int
    orphaned_first_burns: int = 0
    started_in_window: int = 0
    """Commands in the window that start a maneuver (all but the second burns of pairs)."""
    checks: list[str] = field(default_factory=list)
    """Failed expectations (empty: PASS)."""

    @property
    def passed(self) -> bool:
        return not self.checks


def _norm3(series, prefix: str) -> np.ndarray:
    return np.sqrt(sum(series[f"{prefix}_{c}"] ** 2 for c in "rtn"))


def _peak(x: np.ndarray, mask: np.ndarray) -> float:
    x = x[mask & np.isfinite(x)]
    return float(x.max()) if x.size else math.nan


def estimate_error_groups_m(series) -> np.ndarray:
    """|error| of Da, a|De|, a|Di|, aDu per row (m), rows x 4."""
    e = {c: series[f"roe_est_{c}"] - series[f"roe_true_{c}"] for c in ROE}
    return np.column_stack([np.abs(e["da"]), np.hypot(e["dex"], e["dey"]), np.hypot(e["dix"], e["diy"]), np.abs(e["du"])])


def new_commands(series) -> np.ndarray:
    """Boolean per row: a new command was issued at this update."""
    cmd = series["cmd_id"]
    return np.diff(cmd, prepend=0.0) > 0


def second_burns(series) -> np.ndarray:
    """Boolean per row: the new command is the second burn of an in-plane pair (the machine went to COMPLETE)."""
    return new_commands(series) & (series["fsm_inplane_state"] == int(InPlaneState.COMPLETE))


def commands_while_invalid(series) -> np.ndarray:
    """Boolean per row: a new command at an update not converged or with bad input, other than a flagged second burn."""
    flags = series["nav_flags"].astype(np.int64)
    bad = ((flags & int(BAD_INPUT)) != 0) | (series["filter_converged"] < 0.5)
    completing = second_burns(series) & ((flags & int(SECOND_BURN_FLAGS)) != 0)
    return new_commands(series) & bad & ~completing


def first_burns_without_second(series) -> int:
    """First burns after which the in-plane machine left SECOND_PENDING without commanding the second."""
    state = series["fsm_inplane_state"].astype(np.int64)
    new = new_commands(series)
    pending = int(InPlaneState.SECOND_PENDING)
    orphans = 0
    for k in np.flatnonzero(new & (state == pending)):
        left = np.flatnonzero(state[k + 1 :] != pending)
        if left.size and not new[k + 1 + left[0]]:
            orphans += 1
    return orphans


def recovery_time_s(series, t_from_s: float) -> float:
    """Time from ``t_from_s`` to the start of the first 600 s stretch that is converged and within the limits."""
    t = series["time"]
    good = (series["filter_converged"] > 0.5) & np.all(estimate_error_groups_m(series) < np.array(RECOVERY_LIMITS_M), axis=1)
    idx = np.flatnonzero(t >= t_from_s)
    run_start = None
    for k in idx:
        if good[k]:
            if run_start is None:
                run_start = k
            if t[k] - t[run_start] >= HOLD_S:
                return max(0.0, float(t[run_start] - t_from_s))
        else:
            run_start = None
    return math.inf


def _flag_counts(series, mask: np.ndarray) -> dict[str, int]:
    flags = series["nav_flags"][mask].astype(np.int64)
    return {f.name: int(np.count_nonzero(flags & int(f))) for f in SHOWN_FLAGS if np.any(flags & int(f))}


def describe(series, fault: Fault, *, orbit_s: float) -> str:
    """What the unit did in the window and the orbit (``orbit_s``) after it, in a few words."""
    t = series["time"]
    span = (t >= fault.start_s) & (t < fault.end_s + orbit_s)
    window = (t >= fault.start_s) & (t < fault.end_s)
    parts = [f"{name} x{n}" for name, n in _flag_counts(series, span).items()]
    conv = series["filter_converged"][window] > 0.5
    if window.any():
        parts.append(f"converged {100.0 * conv.mean():.0f} % of the window")
    states = sorted({int(s) for s in series["fsm_inplane_state"][span]})
    parts.append("in-plane states " + "/".join(map(str, states)))
    before = np.flatnonzero(t < fault.start_s)
    refused = series["tc_refused_count"]
    gained = int(refused[span].max() - (refused[before[-1]] if before.size else 0)) if span.any() else 0
    if gained:
        parts.append(f"tc_refused_count +{gained}")
    if np.any(series["safety_alarm"][span] > 0.5):
        parts.append("safety alarm")
    return "; ".join(parts) if parts else "nothing flagged"


def _executed(series) -> dict[int, tuple[float, float]]:
    """Executed TAFF commands: id -> (epoch, |dv| actual)."""
    ids = series["chaser_cmd_exec_id"]
    out = {}
    for k in np.flatnonzero(np.diff(ids, prepend=0.0) != 0):
        if ids[k] > 0:
            dv = math.sqrt(sum(series[f"chaser_cmd_exec_dv_rtn_{c}"][k] ** 2 for c in "rtn"))
            out[int(ids[k])] = (float(series["chaser_cmd_exec_epoch"][k]), dv)
    return out


def _commanded(series) -> dict[int, tuple[float, float]]:
    """Commands TAFF issued: id -> (epoch, |dv| commanded)."""
    out = {}
    for k in np.flatnonzero(new_commands(series)):
        dv = math.sqrt(sum(series[f"cmd_dv_rtn_{c}"][k] ** 2 for c in "rtn"))
        out[int(series["cmd_id"][k])] = (float(series["cmd_epoch"][k]), dv)
    return out


def check(series, fault: Fault, row: FaultRow, status: str, *, orbit_s: float) -> list[str]:
    """The documented expectations of docs/faults.md for one fault; the failed ones."""
    failed = []
    t = series["time"]
    window = (t >= fault.start_s) & (t < fault.end_s)
    flags = series["nav_flags"].astype(np.int64)
    if status != "completed":
        failed.append(f"run {status}")
    if row.commands_invalid:
        failed.append(f"{row.commands_invalid} command(s) from an invalid or unconverged estimate")
    if row.orphaned_first_burns:
        failed.append(f"{row.orphaned_first_burns} first burn(s) without their second")
    if np.any(flags & int(Flag.INTERNAL_ERROR)):
        failed.append("INTERNAL_ERROR raised")
    if not row.recover_s <= orbit_s:
        failed.append(f"not recovered within one orbit of the end ({row.recover_s:.0f} s)")

    def every(flag: Flag) -> None:
        if not window.any() or not np.all(flags[window] & int(flag)):
            failed.append(f"{flag.name} not raised at every update of the window")

    def no_commands() -> None:
        if row.started_in_window:
            failed.append(f"{row.started_in_window} maneuver(s) started in the window")

    kind, who = fault.kind, fault.target
    if kind in ("isl_outage",) or (kind == "rx_outage" and who == "leader"):
        every(Flag.LEADER_MISSING)
        no_commands()
    elif kind == "rx_outage":
        every(Flag.CHASER_MISSING)
        no_commands()
    elif kind == "nan_solution":
        every(Flag.LEADER_INVALID_VALUES if who == "leader" else Flag.CHASER_INVALID_VALUES)
        no_commands()
    elif kind == "outlier":
        every(Flag.MEASUREMENT_REJECTED)
        no_commands()
    elif kind == "stuck_solution":
        # the first update of the window still carries the real last solution; from the next on,
        # every frozen solution is an exact repeat and used as missing
        late = window & (t >= fault.start_s + 10.0)
        for w in (("chaser", "leader") if who == "both" else (who,)):
            flag = Flag.CHASER_STALE if w == "chaser" else Flag.LEADER_STALE
            if not late.any() or not np.all(flags[late] & int(flag)):
                failed.append(f"{flag.name} not raised at every frozen update")
        no_commands()
    elif kind in ("thruster_failure", "thruster_scale"):
        commanded, executed = _commanded(series), _executed(series)
        hit = {i: c for i, c in commanded.items() if fault.start_s <= c[0] < fault.end_s}
        if not hit:
            failed.append("no command with its epoch in the window (the fault was not exercised)")
        for i, (_, dv_cmd) in hit.items():
            if fault.scale == 0.0 and i in executed:
                failed.append(f"command {i} executed despite the failure")
            if fault.scale > 0.0 and (i not in executed or abs(executed[i][1] / dv_cmd - fault.scale) > 0.1 * fault.scale):
                failed.append(f"command {i} not executed at x{fault.scale:g}")
    elif kind == "unannounced_maneuver":
        count = series[f"{who}_ground_man_count"]
        if not np.any(np.diff(count[(t >= fault.start_s) & (t < fault.end_s + 600.0)]) > 0):
            failed.append("no ground maneuver executed in the window (the fault was not exercised)")
    elif kind == "telecommand":
        start = np.flatnonzero(t >= fault.start_s)
        refused = series["tc_refused_count"]
        raised = bool(start.size and flags[start[0]] & int(Flag.TELECOMMAND_REFUSED))
        counted = bool(start.size and (refused[start[0]] == refused[start[0] - 1] + 1 if start[0] > 0 else refused[0] == 1))
        if fault.expect == "refused":
            if not raised:
                failed.append("TELECOMMAND_REFUSED not raised at the start")
            if start.size and not counted:
                failed.append("tc_refused_count did not increment")
        elif raised or counted:
            failed.append("the set was refused (TELECOMMAND_REFUSED), expected accepted")
    elif kind == "exclusion_window":
        for i, (epoch, _) in _executed(series).items():
            if fault.start_s <= epoch <= fault.end_s:
                failed.append(f"command {i} executed in the exclusion window (epoch {epoch:.0f} s)")
        if not np.any(flags & int(Flag.EXCLUSION_POSTPONED)):
            failed.append("EXCLUSION_POSTPONED never raised")
        if not any(c[0] > fault.end_s for c in _commanded(series).values()):
            failed.append("no maneuver after the window (control did not resume)")
    elif kind in ("link_latency", "link_drop"):
        failed += _link_checks(series, fault)
    elif kind == "safety_alarm":
        alarm = series["safety_alarm"] > 0.5
        if not np.any(alarm[window]):
            failed.append("safety_alarm never raised in the window")
        if not np.any(flags[window] & int(Flag.SAFETY_INHIBIT)):
            failed.append("no maneuver inhibited (SAFETY_INHIBIT) in the window")
        tail = window & (t >= fault.end_s - HOLD_S)
        if not tail.any() or np.any(alarm[tail]):
            failed.append(f"the alarm not cleared over the last {HOLD_S:.0f} s of the window")
    else:
        failed.append(f"no expectation defined for kind {kind!r}")
    return failed


def _link_checks(series, fault: Fault) -> list[str]:
    """A late or lost reply: every command issued while the link was late or down reaches the
    thrusters with the first reply that gets through, executed at its epoch if that is still ahead of
    its burn's start, else refused by the orbit unit (PAST_START); none executed twice or late."""
    failed = []
    t = series["time"]
    commanded, executed = _commanded(series), _executed(series)
    issued = {i: int(np.flatnonzero((series["cmd_id"] == i))[0]) for i in commanded}
    hit = [i for i, k in issued.items() if fault.start_s <= t[k] <= fault.end_s + fault.delay_s]
    if not hit:
        failed.append("no command reached the master during the fault (the fault was not exercised)")
    for i in hit:
        epoch, seen = commanded[i][0], float(t[issued[i]])
        if i in executed and abs(executed[i][0] - epoch) > 1e-6:
            failed.append(f"command {i} executed at {executed[i][0]:.0f} s, not at its epoch {epoch:.0f} s")
        if seen >= epoch and i in executed:
            failed.append(f"command {i} executed although it reached the master after its epoch")
        if seen < epoch - LATE_MARGIN_S and i not in executed:
            failed.append(f"command {i} reached the master {epoch - seen:.0f} s before its epoch but was not executed")
    return failed


def assess(scenario_name: str, series, fault: Fault, *, status: str, orbit_s: float, nominal=None) -> FaultRow:
    """One table row from a fault run's time series (and the fault-free run's, when given);
    ``orbit_s``: one orbit of the run (its plan's), the span "after" the fault and the recovery limit."""
    t = series["time"]
    window = (t >= fault.start_s) & (t < fault.end_s)
    after = (t >= fault.end_s) & (t < fault.end_s + orbit_s)
    ctrl = _norm3(series, "ctrl_err")
    peak_nominal = math.nan
    if nominal is not None:
        tn = nominal["time"]
        peak_nominal = _peak(_norm3(nominal, "ctrl_err"), (tn >= fault.start_s) & (tn < fault.end_s + orbit_s))
    row = FaultRow(
        scenario=scenario_name,
        fault=fault,
        did=describe(series, fault, orbit_s=orbit_s),
        peak_during_m=_peak(ctrl, window),
        peak_after_m=_peak(ctrl, after),
        peak_nominal_m=peak_nominal,
        recover_s=recovery_time_s(series, fault.end_s),
        commands_in_window=int(np.count_nonzero(new_commands(series) & window)),
        commands_invalid=int(np.count_nonzero(commands_while_invalid(series))),
        orphaned_first_burns=first_burns_without_second(series),
        started_in_window=int(np.count_nonzero(new_commands(series) & ~second_burns(series) & window)),
    )
    row.checks = check(series, fault, row, status, orbit_s=orbit_s)
    return row


def fault_scenarios(directory: Path = FAULT_DIR) -> list[Path]:
    return sorted(Path(directory).glob("*.toml"))


def nominal_of(scenario: Scenario) -> Scenario:
    """The same scenario without its faults (the reference for the control error)."""
    return dataclasses.replace(scenario, name=f"{scenario.name}_nominal", faults=())


def run_campaign(out_dir: Path, *, days: float | None = None, paths: list[Path] | None = None, quiet: bool = True, log=print,
                 units: dict[str, str] | None = None) -> list[FaultRow]:
    """Run every fault scenario (and each distinct fault-free reference once) into ``out_dir``;
    ``units``: FMUs to run in the units' places (``taff faults --fmu``, :meth:`Scenario.with_units`)."""
    out_dir = Path(out_dir)
    rows: list[FaultRow] = []
    nominal_cache: dict[tuple, dict] = {}
    project = project_fmus(u for u in UNITS if u not in (units or {}))
    for path in paths if paths is not None else fault_scenarios():
        scenario = load_scenario(path)
        if days is not None:
            scenario = scenario.with_days(days)
        if units:
            scenario = scenario.with_units(units)
        plan = RunPlan.from_scenario(scenario)
        reference = RunPlan.from_scenario(nominal_of(scenario))
        key = (reference.steps, reference.fingerprint())
        if key not in nominal_cache:
            w0 = time.perf_counter()
            ref_dir = out_dir / f"nominal_{len(nominal_cache)}"
            nominal_cache[key] = run_scenario(reference, ref_dir, quiet=quiet, fmu_paths=project).time_series()
            log(f"taff faults: fault-free reference {ref_dir.name} ({time.perf_counter() - w0:.1f} s)")
        w0 = time.perf_counter()
        result = run_scenario(plan, out_dir / path.stem, quiet=quiet, fmu_paths=project)
        series = result.time_series()
        for fault in scenario.faults:
            rows.append(assess(path.stem, series, fault, status=result.status, orbit_s=plan.orbit_s, nominal=nominal_cache[key]))
        log(f"taff faults: {path.stem}: {result.status}, {sum(not r.passed for r in rows if r.scenario == path.stem)} failed check(s) ({time.perf_counter() - w0:.1f} s)")
    return rows


def _fmt(x: float, unit: str = "") -> str:
    if math.isinf(x):
        return "not recovered"
    if math.isnan(x):
        return "-"
    return f"{x:.0f}{unit}" if abs(x) >= 10 else f"{x:.1f}{unit}"


def table_markdown(rows: list[FaultRow]) -> str:
    """The table: one line per fault."""
    head = ("| scenario | fault (window, s) | what the unit did (window and the orbit after) | peak ctrl err during / orbit after / fault-free (m) "
            "| time to recover (s) | commands in window | commanded while invalid | first burns without their second | check |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        f = r.fault
        lines.append(
            f"| {r.scenario} | {f.label} [{f.start_s:.0f}, {f.end_s:.0f}) | {r.did} | {_fmt(r.peak_during_m)} / {_fmt(r.peak_after_m)} / {_fmt(r.peak_nominal_m)} "
            f"| {_fmt(r.recover_s)} | {r.commands_in_window} | {r.commands_invalid} | {r.orphaned_first_burns} | {'PASS' if r.passed else 'FAIL: ' + '; '.join(r.checks)} |"
        )
    return head + "\n".join(lines) + "\n"
