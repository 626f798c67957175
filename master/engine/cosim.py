"""The fmpy master: instantiate the three FMUs, connect them by the table, step them at
t_k = t0 + k h (h = 10 s, orbit -> gnss -> taff), record every step, always free every instance.

:class:`CoSimulation` holds the units and their wiring and advances one step at a time; what
each unit receives comes from the run plan (:class:`master.experiment.plan.RunPlan`: start values, the
connection table); the run-time hooks on the wires (:mod:`master.engine.hooks`, one object per
unit) are the engine's own.  :class:`Recorder` owns
the time series, :class:`master.engine.checkpoint.Checkpointer` the checkpoints; :func:`run_scenario`
puts them together.

A failing unit (Discard, Error, an exception in its slave) stops the run with a message naming
the unit, the call, the time and the variables; Ctrl-C or SIGTERM stops it cleanly.  In every
case the rows written so far stay on disk and ``summary.json`` says where the run stopped.
At the end of every completed orbit the run writes ``checkpoint/`` beside its time series
(master/engine/checkpoint.py); ``run_scenario(..., resume_from=DIR)`` (``taff run --resume DIR``)
continues from it, and the time series comes out byte for byte the same as an uninterrupted
run's (tested).
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, Callable

import numpy as np

from master.engine.checkpoint import Checkpoint, CheckpointError, Checkpointer, read_checkpoint
from master.experiment.connections import UNIT_ORDER, inputs_of
from master.engine.ground import ground_announcer
from master.engine.hooks import HOOKS_STATE, unit_hooks
from master.engine.fmi import FmuUnit, UnitError
from master.engine.realtime import DeadlinesMissed, Pacer
from master.engine.target_unit import TargetUnit
from master.experiment.foreign import fmu_identity
from master.experiment.plan import RunPlan
from master.results.events import EventRecorder
from master.results.summary import RunInfo, summarize, write_summary
from master.results.timing import TimingRecorder, timing_summary
from master.results.timeseries import REAL, SERIES_DIR, Column, PART_ROWS, SeriesWriter, TIME_COLUMN, parts_of, read_time_series
from master.experiment.scenario import Scenario
from master.experiment.schema import INTERFACES, STEP_S
from master.truth.geometry import DERIVED, DERIVED_COLUMNS, TruthGeometry


class RunStopped(Exception):
    """The run was asked to stop (Ctrl-C or SIGTERM)."""


@dataclass(frozen=True)
class Target:
    """Where the flight software runs when not in the master's process: a target's address
    (``taff target``), the token file of its shared secret, and how long a reply may take (s)."""

    address: str
    token_file: Path | None = None
    timeout_s: float = 5.0


@dataclass
class RunResult:
    out_dir: Path
    summary: dict
    status: str
    series: dict[str, np.ndarray] | None = field(default=None, repr=False)
    """The time series as :func:`master.results.timeseries.read_time_series` reads it from ``out_dir`` (None: no time series)."""

    def time_series(self) -> dict[str, np.ndarray]:
        """:attr:`series`, else the record of ``out_dir`` read back."""
        return self.series if self.series is not None else read_time_series(self.out_dir)


class _StopRequest:
    """Ctrl-C and SIGTERM only set a flag, checked between steps.

    An exception raised by a signal handler could surface inside a pythonfmu slave's Python code
    while the FMU's C layer is on the stack, which crashes the process; a flag cannot.
    """

    def __init__(self) -> None:
        self.reason = ""
        self._previous = {}
        for sig, name in ((signal.SIGINT, "interrupted (Ctrl-C)"), (signal.SIGTERM, "terminated by SIGTERM")):
            try:
                self._previous[sig] = signal.signal(sig, lambda *_args, _name=name: self._request(_name))
            except ValueError:  # not the main thread: leave the handlers alone
                pass

    def _request(self, reason: str) -> None:
        self.reason = self.reason or reason

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}


def _outputs(unit: FmuUnit) -> list[str]:
    """The unit's outputs of its interface, in the FMU's order (a foreign FMU's own are not recorded)."""
    interface = INTERFACES[unit.name]
    return [v.name for v in unit.md.modelVariables if v.causality == "output" and v.name in interface]


def _gather(names: tuple[str, ...]):
    """``values -> tuple of values[name] for name in names`` (one C-level itemgetter)."""
    if len(names) == 1:
        name = names[0]
        return lambda values: (values[name],)
    return itemgetter(*names)


class _Wiring:
    """Ports of one unit: its inputs (one port per type, fed from the latest values) and its outputs.

    An input port's variables are ordered by source unit (the order of setting distinct
    variables is immaterial in FMI), so that a step gathers each source's values with one
    itemgetter per source: ``push`` reads ``latest[unit][name]`` for every connected input and
    sets the port when a value changed (:meth:`FmuUnit.set_changed`: the command and a-priori
    ports change a few times a day), ``pull`` takes every output (all are recorded) into
    ``latest[unit]``.
    """

    def __init__(self, unit: FmuUnit, table):
        self.unit = unit
        feeds = inputs_of(unit.name, table)
        by_kind: dict[str, dict[str, list]] = {}
        for c in feeds:
            by_kind.setdefault(unit.variables[c.dst].type, {}).setdefault(c.src_unit, []).append(c)
        self.inputs = []
        for by_src in by_kind.values():
            port = unit.port([c.dst for cs in by_src.values() for c in cs])
            self.inputs.append((port, tuple((src, _gather(tuple(c.src for c in cs))) for src, cs in by_src.items())))
        names = _outputs(unit)
        by_kind_out: dict[str, list[str]] = {}
        for n in names:
            by_kind_out.setdefault(unit.variables[n].type, []).append(n)
        self.outputs = [unit.port(ns) for ns in by_kind_out.values()]
        self.output_names = [n for p in self.outputs for n in p.names]

    def push(self, latest: dict[str, dict[str, float]]) -> None:
        unit = self.unit
        for port, sources in self.inputs:
            if len(sources) == 1:
                src, gather = sources[0]
                unit.set_changed(port, gather(latest[src]))
            else:
                unit.set_changed(port, [x for src, gather in sources for x in gather(latest[src])])

    def pull(self, into: dict[str, float]) -> None:
        unit = self.unit
        for port in self.outputs:
            into.update(zip(port.names, unit.get(port)))


def _progress(total_steps: int, quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total_steps, unit="step", desc="simulating", file=sys.stderr, mininterval=1.0, dynamic_ncols=True)


class CoSimulation:
    """The three units of a plan, connected by its table and stepped together.

    ``setup()`` instantiates the units, sets the plan's start values and takes the initial
    outputs; ``step(k)`` advances every unit from t_k to t_k+1 (Gauss-Seidel: orbit, gnss,
    taff, each reading the latest outputs through its run-time hooks, :mod:`master.engine.hooks`);
    ``close()`` frees every instance, whatever happened.
    """

    def __init__(self, plan: RunPlan, fmu_paths: Mapping[str, Path], *, t0_s: float = 0.0, target: Target | None = None):
        self.plan = plan
        self.target = target
        self.fmu_paths = dict(fmu_paths)
        self.t0_s, self.h_s = t0_s, STEP_S
        self.units: dict[str, FmuUnit] = {}
        self.wiring: dict[str, _Wiring] = {}
        self.latest: dict[str, dict[str, Any]] = {name: {} for name in UNIT_ORDER}
        self.hooks = unit_hooks(plan.scenario.faults, telecommands_before=plan.telecommands)
        """Each unit's run-time hooks (:mod:`master.engine.hooks`), built once per run."""
        self.ground = ground_announcer(plan)
        """The ground plan as uploaded ahead to TAFF (:mod:`master.engine.ground`), or None."""
        self.unit_time_s = {name: 0.0 for name in UNIT_ORDER}
        self.fsw_cpu_s = self.round_trip_s = 0.0
        """The flight software's call of the last step: its CPU time where it ran, its wall time as the master saw it (s)."""

    def _unit(self, name: str):
        category = INTERFACES[name].event_category or None  # the unit's events, recorded apart from its messages
        if name == "taff" and self.target is not None:
            t = self.target
            return TargetUnit(name, t.address, model_description=self.fmu_paths[name], token_file=t.token_file, timeout_s=t.timeout_s,
                              event_category=category)
        return FmuUnit(name, self.fmu_paths[name], event_category=category)

    def take_events(self) -> list[str]:
        """The event lines the units logged since the last call (the flight software's: :mod:`master.results.events`)."""
        lines: list[str] = []
        for unit in self.units.values():
            if unit.events:
                lines += unit.events
                unit.events = []
        return lines

    def setup(self) -> None:
        for name in UNIT_ORDER:
            self.units[name] = self._unit(name)
        t_end = self.t0_s + self.plan.steps * self.h_s
        for name in UNIT_ORDER:
            unit = self.units[name]
            unit.instantiate(start_time_s=self.t0_s, stop_time_s=t_end)
            unit.set_parameters(self.plan.start_values[name])
            unit.exit_initialization()
        table = self.plan.connections()
        self.wiring = {name: _Wiring(self.units[name], table) for name in UNIT_ORDER}
        for name in UNIT_ORDER:
            self.wiring[name].pull(self.latest[name])

    @property
    def recorded(self) -> dict[str, list[str]]:
        """Every output of every unit by unit, in unit order: the recorded columns."""
        return {name: list(self.wiring[name].output_names) for name in UNIT_ORDER}

    def step(self, k: int) -> float:
        """Advance every unit from t_k to t_k+1; returns t_k+1 (s)."""
        t = self.t0_s + k * self.h_s  # from the step counter, never accumulated
        t_next = self.t0_s + (k + 1) * self.h_s
        for name in UNIT_ORDER:
            c0 = time.perf_counter()
            w, hooks = self.wiring[name], self.hooks[name]
            hooks.before_step(t_next)
            latest = self.latest
            if name == "taff" and self.ground is not None:  # the ground plan as uploaded ahead
                latest = {**latest, "orbit": self.ground.view(t_next, latest["orbit"])}
            w.push(hooks.inputs(latest))
            if name == "taff":
                self._flight_software_step(w.unit, t)
            else:
                w.unit.do_step(t, self.h_s)
            w.pull(self.latest[name])
            hooks.outputs(t_next, self.latest[name])
            self.unit_time_s[name] += time.perf_counter() - c0
        return t_next

    def _flight_software_step(self, unit, t: float) -> None:
        """The taff unit's step, timed: the flight software's CPU time (the target's own measure,
        or this thread's around the in-process call) and the call's wall time."""
        cpu0, wall0 = time.thread_time_ns(), time.perf_counter_ns()
        unit.do_step(t, self.h_s)
        wall, cpu = time.perf_counter_ns() - wall0, time.thread_time_ns() - cpu0
        if isinstance(unit, TargetUnit):
            cpu, wall = unit.fsw_cpu_ns, unit.round_trip_ns
        self.fsw_cpu_s, self.round_trip_s = cpu * 1e-9, wall * 1e-9

    def row(self) -> dict[str, Any]:
        """The latest outputs of all units, by name (unit order, each unit's in its order)."""
        row: dict[str, Any] = {}
        for name in UNIT_ORDER:
            row.update(self.latest[name])
        return row

    def state(self) -> tuple[dict[str, bytes], dict[str, Any]]:
        """(each unit's serialized FMU state, the master's own state) for a checkpoint."""
        return {name: unit.get_state_bytes() for name, unit in self.units.items()}, {"latest": self.latest, "hooks": self.hooks}

    def restore(self, checkpoint: Checkpoint, run_dir: Path) -> None:
        """Every unit's state, the latest outputs and the fault hooks' state from ``checkpoint``
        (of ``run_dir``); a unit that refuses its state is a :class:`CheckpointError`."""
        for name in UNIT_ORDER:
            try:
                self.units[name].set_state_bytes(checkpoint.units[name])
            except UnitError as exc:
                logged = " | ".join(exc.messages) or f"status {exc.status}"
                raise CheckpointError(f"{checkpoint.unit_file(run_dir, name)}: the {name} unit refused it ({exc.call}): {logged}") from None
        latest = checkpoint.master["latest"]
        self.latest = {name: dict(latest[name]) for name in UNIT_ORDER}
        HOOKS_STATE.restore(self.hooks, checkpoint.master["hooks"], "hooks")

    def close(self) -> None:
        for unit in self.units.values():
            unit.close()


class Recorder:
    """The time series of a run (:class:`master.results.timeseries.SeriesWriter`): per step the time
    and every unit's outputs, put into the row buffer as they come; the truth-derived columns
    (:class:`master.truth.geometry.TruthGeometry`, made from the plan alone) filled in for the rows
    of a part at once, when it is cut (at every whole simulated hour, at each checkpoint, at the end)."""

    def __init__(self, directory: Path, recorded: Mapping[str, Sequence[str]], truth: TruthGeometry, *, rows_expected: int = 0,
                 metadata: Mapping[str, str] | None = None):
        self.directory = Path(directory)
        self.rows_expected = rows_expected
        self.metadata = dict(metadata or {})
        self._specs = [TIME_COLUMN, *(Column(n, v.type, v.unit, v.description)
                                      for unit, names in recorded.items() for n in names for v in (INTERFACES[unit][n],)),
                       *(Column(n, REAL, unit, meaning) for n, (unit, meaning) in DERIVED.items())]
        """Each column's name, kind, unit and meaning (the record's schema)."""
        self._by_unit = [(name, _gather(tuple(names))) for name, names in recorded.items() if names]
        self.recorded = [n for names in recorded.values() for n in names]
        self.columns = [c.name for c in self._specs]
        self._derived_from = len(self.columns) - len(DERIVED_COLUMNS)
        self.truth = truth
        self._writer: SeriesWriter | None = None

    def open(self, *, resume: Checkpoint | None = None) -> None:
        """Start the record; on resumption, with the rows up to the checkpoint as they were."""
        self._writer = SeriesWriter(self.directory, self._specs, rows_expected=self.rows_expected, metadata=self.metadata)
        self._writer.start(resume.rows if resume is not None else None)

    def write(self, t_s: float, latest: Mapping[str, Mapping[str, Any]]) -> None:
        """Record the step ending at ``t_s`` from each unit's latest outputs; a part every simulated hour."""
        w = self._writer
        row = (t_s,)
        for name, gather in self._by_unit:
            row += gather(latest[name])
        w.put(row)
        if w.rows % PART_ROWS == 0:
            self.flush()

    def series(self) -> dict[str, np.ndarray] | None:
        """The rows so far as columns of floats, from memory (None before :meth:`open`)."""
        return self._writer.series() if self._writer is not None else None

    def flush(self) -> int:
        """Derive the truth columns of the rows not yet on disk and write them as a part; returns the rows on disk."""
        w = self._writer
        if w.rows > w.cut_at:
            rows = w.values[w.cut_at:w.rows]
            rows[:, self._derived_from:] = self.truth.derive_rows({n: rows[:, k] for k, n in enumerate(self.columns[:self._derived_from])})
            w.cut()
        return w.cut_at

    def close(self) -> None:
        """Write what is left and compact the record into one file."""
        if self._writer is not None:
            self.flush()
            self._writer.compact()


def _series_metadata(plan: RunPlan) -> dict[str, str]:
    """The schema metadata of a run's record: the scenario, its epoch, the step and the seed."""
    epoch = plan.parameter("orbit", "epoch_utc")
    return {"scenario": plan.name, "epoch_utc": str(epoch), "step_s": repr(STEP_S), "seed": str(plan.scenario.seed)}


def _unit_record(plan: RunPlan, name: str, path: Path, target: Target | None = None) -> dict[str, Any]:
    """summary.json's ``units`` entry: which FMU ran, and for a foreign one what it was not given;
    for the flight software on a target, the target's address (its build: once connected)."""
    if target is not None and name == "taff":
        return {**fmu_identity(Path(path)), "foreign": False, "target": target.address}
    check = plan.foreign.get(name)
    if check is None or Path(path) != check.path:
        return {**fmu_identity(Path(path)), "foreign": False}
    return {**check.identity(), "foreign": True, "inputs_not_fed": list(check.not_fed), "parameters_not_set": list(check.not_set),
            "defaults_set": dict(check.defaults_set)}


def run_scenario(scenario: Scenario | RunPlan, out_dir: Path, *, quiet: bool = False, fail_at_step: int | None = None,
                 resume_from: Path | None = None, checkpoints: bool = True,
                 fmu_paths: Mapping[str, Path], on_start: Callable[[], None] | None = None, target: Target | None = None,
                 realtime: float | None = None, max_misses: int | None = None) -> RunResult:
    """Run a scenario (or its plan) into ``out_dir``: the time series (``timeseries/``,
    :mod:`master.results.timeseries`), summary.json (the plots: the caller).

    ``fail_at_step`` is a test hook: raise a UnitError as if the taff unit failed at that step.
    ``resume_from``: a run directory with a checkpoint of this scenario; the run continues from it
    (``out_dir`` may be the same directory).  ``checkpoints``: write one at every completed orbit.
    ``fmu_paths``: the project's FMUs by unit, as the command layer built them
    (:func:`master.fmutools.build.project_fmus`); a foreign FMU of the scenario's ``[units]`` runs
    in its unit's place instead (:meth:`RunPlan.fmu_paths`).  Nothing is built here.  No checkpoint is written
    when a foreign FMU cannot get and set its state (:meth:`RunPlan.checkpoint_blocker`, said in
    summary.json).  ``on_start``: called once the units are set up (and restored), before the
    first step.  ``target``: the flight software runs on that target (``taff target``) instead
    of in this process, through the link (:class:`master.engine.target_unit.TargetUnit`).
    ``realtime``: pace the loop at that many times wall-clock speed (:class:`master.engine.realtime.Pacer`);
    ``max_misses``: stop after more deadline misses than that (None: go on).  Every step's timings
    go to ``timing/`` (:mod:`master.results.timing`), their statistics to summary.json's ``timing``;
    the flight software's events to ``events.parquet`` (:mod:`master.results.events`).
    Raises :class:`CheckpointError` before starting when the checkpoint cannot be
    used (the run directory left as it was), :class:`master.experiment.foreign.UnitRefused` when a foreign
    FMU cannot run, ValueError for a real-time factor or a miss count out of range.
    """
    pacer = Pacer(realtime, STEP_S, max_misses=max_misses)
    plan = scenario if isinstance(scenario, RunPlan) else RunPlan.from_scenario(scenario)
    out_dir = Path(out_dir)
    blocker = plan.checkpoint_blocker()
    if resume_from is not None and blocker:
        raise CheckpointError(f"{resume_from}: {blocker}")
    resumed = read_checkpoint(resume_from, plan) if resume_from is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = plan.fmu_paths(fmu_paths)
    units = {name: _unit_record(plan, name, paths[name], target) for name in UNIT_ORDER}
    steps = plan.steps
    sim = CoSimulation(plan, paths, target=target)
    checkpointer = Checkpointer(out_dir, plan) if checkpoints and not blocker else None
    checkpoint_note = (f"off: {blocker}" if blocker else "at every completed orbit") if checkpoints else "not asked for"
    recorder: Recorder | None = None
    timing: TimingRecorder | None = None
    events: EventRecorder | None = None
    status, message, t_reached = "completed", "", sim.t0_s
    wall0 = time.perf_counter()
    stop = _StopRequest()
    bar = None
    try:
        sim.setup()
        if target is not None:
            units["taff"]["target_build"] = sim.units["taff"].client.target_build
        recorder = Recorder(out_dir / SERIES_DIR, sim.recorded, TruthGeometry(roe_nominal_m=np.array(plan.roe_nominal_m)),
                            rows_expected=steps, metadata=_series_metadata(plan))
        k_first = 0
        if resumed is not None:
            if resumed.master["columns"] != recorder.columns:
                raise CheckpointError(f"{resume_from}: the time-series columns changed since the checkpoint (FMUs rebuilt with other variables)")
            sim.restore(resumed, resume_from)
            k_first = resumed.k_next
            t_reached = sim.t0_s + k_first * sim.h_s
        recorder.open(resume=resumed)
        timing = TimingRecorder(out_dir, rows_expected=steps, metadata=_series_metadata(plan))
        timing.open(keep_rows=k_first, earlier=resume_from)
        events = EventRecorder(out_dir, metadata=_series_metadata(plan))
        events.open(keep_until_s=t_reached if resumed is not None else None, earlier=resume_from)
        if on_start is not None:
            on_start()
        bar = _progress(steps, quiet)
        if bar is not None and k_first:
            bar.update(k_first)
        pacer.start()
        for k in range(k_first, steps):
            if fail_at_step is not None and k == fail_at_step:
                raise UnitError("taff", "fmi2DoStep", sim.t0_s + k * sim.h_s, "Error (injected by test)")
            t_next = sim.step(k)
            recorder.write(t_next, sim.latest)
            events.add(sim.take_events())
            t_reached = t_next
            lateness = pacer.finish(k - k_first)
            timing.write(t_next, sim.fsw_cpu_s, sim.round_trip_s, lateness)
            if (k + 1) % PART_ROWS == 0:
                timing.flush()
                events.flush()
            pacer.check(lateness)
            if checkpointer is not None and checkpointer.due(k + 1):
                recorder.flush()
                timing.flush()
                events.flush()
                unit_states, master = sim.state()
                checkpointer.write(k_next=k + 1, unit_states=unit_states,
                                   master={**master, "columns": recorder.columns})
            if stop.reason:
                raise RunStopped(stop.reason)
            if bar is not None and (k + 1) % 360 == 0:
                bar.update(360)
                wall = time.perf_counter() - wall0
                bar.set_postfix_str(f"day {t_next / 86400:.2f}, {t_next / max(wall, 1e-9):.0f}x real time", refresh=False)
    except (UnitError, DeadlinesMissed) as exc:
        status, message = "failed", str(exc)
    except (KeyboardInterrupt, RunStopped) as exc:
        status, message = "interrupted", str(exc) or "interrupted (Ctrl-C)"
    finally:
        if bar is not None:
            bar.close()
        sim.close()
        if recorder is not None:
            recorder.close()
        if timing is not None:
            timing.close()
        if events is not None:
            events.add(sim.take_events())
            events.close()
        stop.restore()
    wall = time.perf_counter() - wall0
    unit_time = {**sim.unit_time_s, "master": max(0.0, wall - sum(sim.unit_time_s.values()))}
    if status != "completed":
        message = f"{message}; stopped at t = {t_reached:.0f} s (day {t_reached / 86400:.3f}); rows up to there are in {out_dir / SERIES_DIR}"
        if target is not None and status == "failed" and checkpointer is not None:
            message += f"; once the target is back, --resume {out_dir} continues from the last orbit checkpoint"
    info = RunInfo(
        scenario=plan.name,
        days_planned=plan.scenario.days,
        control_period_orbits=plan.control_period_orbits,
        orbit_s=plan.orbit_s,
        wall_time_s=wall,
        status=status,
        stopped_at_s=t_reached,
        seed=plan.scenario.seed,
        unit_time_s=unit_time,
        message=message,
        units=units,
        checkpoints=checkpoint_note,
        data_notes=plan.scenario.data_notes(),
        timing=timing_summary(timing.series(), step_s=STEP_S, realtime_factor=realtime,
                              where=target.address if target is not None else "in-process") if timing is not None else None,
    )
    summary = {"scenario": plan.name, "status": status, "message": message, "stopped_at_s": t_reached, "wall_time_s": wall,
               "units": units, "checkpoints": checkpoint_note, "data_notes": list(info.data_notes)}
    # the rows as the record holds them, from memory; read back only when the recorder never opened it (a record of another run)
    series = recorder.series() if recorder is not None else None
    if series is None and parts_of(out_dir / SERIES_DIR):
        series = read_time_series(out_dir)
    if series is not None and series["time"].size:
        summary = summarize(series, info)
    summary["timing"] = info.timing
    write_summary(out_dir / "summary.json", summary)
    return RunResult(out_dir, summary, status, series)


__all__ = ["CheckpointError", "CoSimulation", "Recorder", "RunResult", "RunStopped", "Target", "run_scenario"]
