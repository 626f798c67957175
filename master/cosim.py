"""The fmpy master: instantiate the three FMUs, connect them by the table, step them at
t_k = t0 + k h (h = 10 s, orbit -> gnss -> taff), record every step, always free every instance.

A failing unit (Discard, Error, an exception in its slave) stops the run with a message naming
the unit, the call, the time and the variables; Ctrl-C or SIGTERM stops it cleanly.  In every
case the rows written so far stay on disk and ``summary.json`` says where the run stopped.

At the end of every completed orbit the run writes ``checkpoint/`` beside its time series: the
serialized FMU state of each unit (fmi2GetFMUstate + fmi2SerializeFMUstate; each slave saves its
whole internal state), the master's own state and the length of the time series then.
``run_scenario(..., resume_from=DIR)`` (``taff run --resume DIR``) restores them and continues;
the time series comes out byte for byte the same as an uninterrupted run's (tested).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.build import ensure_built
from master.connections import UNIT_ORDER, connections, inputs_of
from master.faults import FaultInjector, start_value
from master.fmi import FmuUnit, UnitError
from master.results import DERIVED_COLUMNS, RunInfo, TimeSeriesWriter, TruthGeometry, read_time_series, summarize, write_summary
from master.scenario import STEP_S, Scenario
from taff_fmu.roe import ROE_NAMES


class RunStopped(Exception):
    """The run was asked to stop (Ctrl-C or SIGTERM)."""


@dataclass
class RunResult:
    out_dir: Path
    summary: dict
    status: str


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
    return [v.name for v in unit.md.modelVariables if v.causality == "output"]


class _Wiring:
    """Ports of one unit: its inputs (grouped by type, fed from the latest values) and its outputs."""

    def __init__(self, unit: FmuUnit, table):
        self.unit = unit
        feeds = inputs_of(unit.name, table)
        by_kind: dict[str, list] = {}
        for c in feeds:
            by_kind.setdefault(unit.variables[c.dst].type, []).append(c)
        self.inputs = [(unit.port([c.dst for c in cs]), [(c.src_unit, c.src) for c in cs]) for cs in by_kind.values()]
        names = _outputs(unit)
        by_kind_out: dict[str, list[str]] = {}
        for n in names:
            by_kind_out.setdefault(unit.variables[n].type, []).append(n)
        self.outputs = [unit.port(ns) for ns in by_kind_out.values()]
        self.output_names = [n for p in self.outputs for n in p.names]

    def push(self, latest: dict[str, dict[str, float]]) -> None:
        for port, sources in self.inputs:
            self.unit.set(port, [latest[u][n] for u, n in sources])

    def pull(self, into: dict[str, float]) -> None:
        for port in self.outputs:
            into.update(zip(port.names, self.unit.get(port)))


def _progress(total_steps: int, quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total_steps, unit="step", desc="simulating", file=sys.stderr, mininterval=1.0, dynamic_ncols=True)


CHECKPOINT_DIR = "checkpoint"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint cannot be resumed (missing, another scenario, another version)."""


def steps_per_orbit(scenario: Scenario) -> int:
    """Communication steps in one Keplerian orbit of the leader (the checkpoint interval)."""
    a_m = float(scenario.orbit.get("leader_a", 6892.0e3))
    return max(1, int(2.0 * np.pi * np.sqrt(a_m**3 / 3.986004418e14) // STEP_S))


def _fingerprint(scenario: Scenario) -> str:
    """What must not change between a run and its resumption: every unit's parameters, the
    telecommands, the ground links and the faults (the length may)."""
    parts = [sorted(scenario.unit_parameters(n).items()) for n in UNIT_ORDER]
    parts += [sorted(scenario.initial_telecommands().items()), sorted(scenario.ground.items()), repr(scenario.faults)]
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _write_checkpoint(out_dir: Path, units: dict, master: dict) -> None:
    """Replace ``out_dir/checkpoint`` atomically (written beside it, then renamed)."""
    tmp = out_dir / f".{CHECKPOINT_DIR}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for name, unit in units.items():
        (tmp / f"{name}.fmustate").write_bytes(unit.get_state_bytes())
    (tmp / "master.pkl").write_bytes(pickle.dumps(master))
    final = out_dir / CHECKPOINT_DIR
    old = out_dir / f".{CHECKPOINT_DIR}.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def read_checkpoint(run_dir: Path, scenario: Scenario) -> tuple[dict, dict[str, bytes], bytes]:
    """(master state, unit states, time-series bytes up to the checkpoint) of ``run_dir``."""
    where = Path(run_dir) / CHECKPOINT_DIR
    try:
        master = pickle.loads((where / "master.pkl").read_bytes())
        states = {name: (where / f"{name}.fmustate").read_bytes() for name in UNIT_ORDER}
        with open(Path(run_dir) / "timeseries.csv", "rb") as fh:
            csv = fh.read(master["csv_bytes"])
    except (OSError, pickle.UnpicklingError, KeyError, EOFError) as exc:
        raise CheckpointError(f"{where}: no usable checkpoint ({type(exc).__name__}: {exc})") from None
    if master.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{where}: checkpoint version {master.get('version')!r}, this master writes {CHECKPOINT_VERSION}")
    if master["fingerprint"] != _fingerprint(scenario):
        raise CheckpointError(f"{where}: written by another scenario or other parameters ({master['scenario']!r}); resume needs the same one")
    if len(csv) != master["csv_bytes"]:
        raise CheckpointError(f"{where}: timeseries.csv is shorter than at the checkpoint")
    if master["k_next"] > scenario.steps:
        raise CheckpointError(f"{where}: checkpoint at t = {master['k_next'] * STEP_S:.0f} s is beyond the scenario's end")
    return master, states, csv


def run_scenario(scenario: Scenario, out_dir: Path, *, quiet: bool = False, fail_at_step: int | None = None,
                 resume_from: Path | None = None, checkpoints: bool = True) -> RunResult:
    """Run a scenario into ``out_dir``: timeseries.csv, summary.json (and the plots, by the caller).

    ``fail_at_step`` is a test hook: raise a UnitError as if the taff unit failed at that step.
    ``resume_from``: a run directory with a checkpoint of this scenario; the run continues from it
    (``out_dir`` may be the same directory).  ``checkpoints``: write one at every completed orbit.
    Raises :class:`CheckpointError` before starting when the checkpoint cannot be used.
    """
    out_dir = Path(out_dir)
    resumed = read_checkpoint(resume_from, scenario) if resume_from is not None else None
    out_dir.mkdir(parents=True, exist_ok=True)
    orbit_steps = steps_per_orbit(scenario)
    fingerprint = _fingerprint(scenario) if checkpoints else ""
    paths = {name: ensure_built(name) for name in UNIT_ORDER}
    table = connections(announce_leader=scenario.announces("leader"), announce_chaser=scenario.announces("chaser"))
    steps = scenario.steps
    t0, h = 0.0, STEP_S
    t_end = t0 + steps * h
    units: dict[str, FmuUnit] = {}
    writer: TimeSeriesWriter | None = None
    status, message, t_reached = "completed", "", t0
    unit_time = {name: 0.0 for name in UNIT_ORDER}
    wall0 = time.perf_counter()
    stop = _StopRequest()
    bar = None
    try:
        for name in UNIT_ORDER:
            units[name] = FmuUnit(name, paths[name])
        for name in UNIT_ORDER:
            unit = units[name]
            unit.instantiate(start_time_s=t0, stop_time_s=t_end)
            params = scenario.unit_parameters(name)
            if name == "taff":
                params = {**params, **scenario.initial_telecommands()}
            unit.set_parameters(params)
            unit.exit_initialization()
        wiring = {name: _Wiring(units[name], table) for name in UNIT_ORDER}
        tc_start = scenario.initial_telecommands()
        faults = FaultInjector(scenario.faults, telecommands_before={n: tc_start.get(n, start_value(v)) for n, v in units["taff"].variables.items() if n.startswith("tc_") and v.causality == "input"})
        latest: dict[str, dict[str, float]] = {name: {} for name in UNIT_ORDER}
        for name in UNIT_ORDER:
            wiring[name].pull(latest[name])
        columns = ["time", *(n for name in UNIT_ORDER for n in wiring[name].output_names), *DERIVED_COLUMNS]
        recorded = columns[1 : len(columns) - len(DERIVED_COLUMNS)]
        nominal = np.array([scenario.telecommands.get(f"tc_roe_nominal_{c}", d) for c, d in zip(ROE_NAMES, (0.0, -150.0, -259.0, 0.0, 500.0, 65.0))])
        truth = TruthGeometry(roe_nominal_m=nominal)
        k_first = 0
        if resumed is not None:
            master_state, unit_states, csv_bytes = resumed
            if master_state["columns"] != columns:
                raise CheckpointError(f"{resume_from}: the time-series columns changed since the checkpoint (FMUs rebuilt with other variables)")
            for name in UNIT_ORDER:
                units[name].set_state_bytes(unit_states[name])
            latest, truth, faults = master_state["latest"], master_state["truth"], master_state["faults"]
            k_first = master_state["k_next"]
            t_reached = t0 + k_first * h
        writer = TimeSeriesWriter(out_dir / "timeseries.csv", columns)
        if resumed is not None:  # the rows up to the checkpoint, as they were
            header_end = csv_bytes.index(b"\n") + 1
            writer._fh.write(csv_bytes[header_end:].decode())
            writer.rows = master_state["k_next"]
        bar = _progress(steps, quiet)
        if bar is not None and k_first:
            bar.update(k_first)
        for k in range(k_first, steps):
            t = t0 + k * h  # from the step counter, never accumulated
            t_next = t0 + (k + 1) * h
            for name in UNIT_ORDER:
                c0 = time.perf_counter()
                w = wiring[name]
                if name == "orbit" and faults.touches_commands:
                    w.push({**latest, "taff": faults.command_view(latest["taff"])})
                elif name == "taff" and faults.faults:
                    changes = faults.telecommand_changes(t_next)
                    if changes:
                        w.unit.set_parameters(changes)
                    w.push({**latest, "orbit": faults.apriori_view(latest["orbit"])} if faults.touches_apriori else latest)
                else:
                    w.push(latest)
                w.unit.do_step(t, h)
                if fail_at_step is not None and k == fail_at_step and name == "taff":
                    raise UnitError("taff", "fmi2DoStep", t, "Error (injected by test)")
                w.pull(latest[name])
                if name == "gnss":
                    faults.nav(t_next, latest["gnss"])
                unit_time[name] += time.perf_counter() - c0
            row = {**latest["orbit"], **latest["gnss"], **latest["taff"]}
            writer.write([t_next, *map(row.__getitem__, recorded), *truth.derive(t_next, row)])
            t_reached = t_next
            if checkpoints and (k + 1) % orbit_steps == 0 and k + 1 < steps:
                writer._fh.flush()
                _write_checkpoint(out_dir, units, {
                    "version": CHECKPOINT_VERSION, "scenario": scenario.name, "fingerprint": fingerprint, "k_next": k + 1,
                    "latest": latest, "truth": truth, "faults": faults, "columns": columns, "csv_bytes": (out_dir / "timeseries.csv").stat().st_size})
            if stop.reason:
                raise RunStopped(stop.reason)
            if bar is not None and (k + 1) % 360 == 0:
                bar.update(360)
                wall = time.perf_counter() - wall0
                bar.set_postfix_str(f"day {t_next / 86400:.2f}, {t_next / max(wall, 1e-9):.0f}x real time", refresh=False)
    except UnitError as exc:
        status, message = "failed", str(exc)
    except (KeyboardInterrupt, RunStopped) as exc:
        status, message = "interrupted", str(exc) or "interrupted (Ctrl-C)"
    finally:
        if bar is not None:
            bar.close()
        for unit in units.values():
            unit.close()
        if writer is not None:
            writer.close()
        stop.restore()
    wall = time.perf_counter() - wall0
    unit_time["master"] = max(0.0, wall - sum(unit_time.values()))
    if status != "completed":
        message = f"{message}; stopped at t = {t_reached:.0f} s (day {t_reached / 86400:.3f}); rows up to there are in {out_dir / 'timeseries.csv'}"
    info = RunInfo(
        scenario=scenario.name,
        days_planned=scenario.days,
        control_period_orbits=scenario.control_period_orbits,
        wall_time_s=wall,
        status=status,
        stopped_at_s=t_reached,
        seed=scenario.seed,
        unit_time_s=unit_time,
        message=message,
    )
    summary = {"scenario": scenario.name, "status": status, "message": message, "stopped_at_s": t_reached, "wall_time_s": wall}
    csv_path = out_dir / "timeseries.csv"
    if csv_path.exists():
        series = read_time_series(csv_path)
        if series["time"].size:
            summary = summarize(series, info)
    write_summary(out_dir / "summary.json", summary)
    return RunResult(out_dir, summary, status)


__all__ = ["CheckpointError", "RunResult", "RunStopped", "read_checkpoint", "run_scenario", "steps_per_orbit"]
