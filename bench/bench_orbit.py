"""Cost of the orbit unit against brahe's bare propagation of the same two orbits.

Both measured in one run, full force model (EGM2008 30x30, NRLMSISE-00, SRP with conical
shadow, Sun/Moon, relativity), default scenario, one simulated day:
  - bare: one brahe NumericalOrbitPropagator per satellite, propagate_to(end) in one call,
    same integrator settings (orbit_fmu.forces.propagation_config);
  - unit: orbit_fmu.model.OrbitModel.update at 10 s communication steps (all outputs, ECEF
    included, the default ground plan);
  - fmu (unless --no-fmu): fmus/orbit.fmu through fmpy's FMU2Slave API, 10 s doStep, reading
    every output after each step (the API builds its ctypes arrays at every call);
  - master_fmu (unless --no-fmu): the same FMU as the testbed's master drives it,
    master.engine.fmi.FmuUnit: fmpy's FMI functions on ctypes arrays prepared once.
Writes bench/orbit-results.md.

    python bench/bench_orbit.py [--days 1] [--no-fmu]
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shutil
import statistics
import sys
import time
from pathlib import Path

import brahe as bh
import numpy as np

from master.results import provenance as machine
from master.results.provenance import CpuProbe, cpu_name
from orbit_fmu import forces
from orbit_fmu.config import OrbitConfig
from orbit_fmu.model import OrbitModel, brahe_epoch, initial_states

H = 10.0
ROOT = Path(__file__).resolve().parents[1]
GOAL_FMU = 1.15
"""The goal: the orbit unit through fmpy at most 1.15x brahe's bare propagation."""


def wall_and_cpu() -> np.ndarray:
    """[wall s, CPU s of this process]: a clock for :func:`bare`, :func:`unit`, :func:`fmu`."""
    return np.array((time.perf_counter(), time.process_time()))


def bare(cfg: OrbitConfig, end_s: float, *, clock=time.perf_counter):
    """Time (``clock()`` difference) of brahe's bare propagation of both satellites to end_s."""
    forces.use_bundled_data()

    ep = brahe_epoch(cfg)
    t = clock()
    for x, sc in zip(initial_states(cfg), (cfg.leader, cfg.chaser)):
        p = bh.NumericalOrbitPropagator(ep, x, forces.propagation_config(cfg), forces.force_model(cfg),
                                        forces.spacecraft_params(sc))
        p.propagate_to(ep + end_s)
    return clock() - t


def unit(cfg: OrbitConfig, n: int, *, clock=time.perf_counter):
    """Time of n steps of OrbitModel.update (the model built inside the timing)."""
    t = clock()
    model = OrbitModel(cfg)
    for k in range(n):
        model.update(k * H, (k + 1) * H)
    return clock() - t


def fmu(n: int, *, clock=time.perf_counter):
    """Time of n steps of fmus/orbit.fmu through fmpy (instantiate and initialise included)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from master.fmutools.build import ensure_built
    path = ensure_built("orbit")
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    real_vr = [v.valueReference for v in outs if v.type == "Real"]
    int_vr = [v.valueReference for v in outs if v.type == "Integer"]
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="orbit")
    t = clock()
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(n):
        s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        s.getReal(real_vr)
        s.getInteger(int_vr)
    elapsed = clock() - t
    s.terminate()
    s.freeInstance()
    shutil.rmtree(unzipdir, ignore_errors=True)
    return elapsed


def master_fmu(n: int, *, clock=time.perf_counter):
    """Time of n steps of fmus/orbit.fmu as the testbed's master drives it: master.engine.fmi.FmuUnit (fmpy's
    FMI functions on ctypes arrays prepared once), doStep, then every output read by type (as
    master.engine.cosim does at every step); instantiate and initialise included."""
    from master.fmutools.build import ensure_built
    from master.engine.fmi import FmuUnit

    unit = FmuUnit("orbit", ensure_built("orbit"))
    outs = [v for v in unit.md.modelVariables if v.causality == "output"]
    t = clock()
    try:
        unit.instantiate(start_time_s=0.0, stop_time_s=n * H)
        unit.exit_initialization()
        ports = [unit.port([v.name for v in outs if v.type == kind]) for kind in ("Real", "Integer")]
        for k in range(n):
            unit.do_step(k * H, H)
            for port in ports:
                unit.get(port)
        return clock() - t
    finally:
        unit.close()


def warm_up(cfg: OrbitConfig, n: int, with_fmu: bool) -> None:
    """Run each part on 1 % of ``n`` steps first: brahe's first propagation of a process is ~1.5x slower."""
    warm = max(1, n // 100)
    bare(cfg, warm * H)
    unit(cfg, warm)
    if with_fmu:
        fmu(warm)
        master_fmu(warm)


def _rounds(cfg: OrbitConfig, n: int, repeat: int, with_fmu: bool) -> tuple[dict[str, list[np.ndarray]], list[float]]:
    """[wall, CPU] times of each part over ``repeat`` interleaved rounds (after :func:`warm_up`), and
    the other processes' cores (average busy cores not ours) of each round."""
    warm_up(cfg, n, with_fmu)
    times: dict[str, list[np.ndarray]] = {"bare": [], "unit": [], **({"fmu": [], "master_fmu": []} if with_fmu else {})}
    other: list[float] = []
    for _ in range(repeat):
        probe = CpuProbe()
        times["bare"].append(bare(cfg, n * H, clock=wall_and_cpu))
        times["unit"].append(unit(cfg, n, clock=wall_and_cpu))
        if with_fmu:
            times["fmu"].append(fmu(n, clock=wall_and_cpu))
            times["master_fmu"].append(master_fmu(n, clock=wall_and_cpu))
        other.append(probe.stop()["other_cores"])
    return times, other


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "orbit-results.md")
    args = ap.parse_args(argv)
    cfg = OrbitConfig()
    n = int(round(args.days * 86400.0 / H))
    load0 = os.getloadavg()
    times, other = _rounds(cfg, n, args.repeat, not args.no_fmu)
    load1 = os.getloadavg()
    commit = machine.commit()
    wall = {k: [float(x[0]) for x in v] for k, v in times.items()}
    cpu = {k: [float(x[1]) for x in v] for k, v in times.items()}
    names = {"bare": "brahe bare propagation, 2 satellites, one propagate_to each",
             "unit": "orbit model, OrbitModel.update every 10 s",
             "fmu": "fmus/orbit.fmu through fmpy's FMU2Slave API, doStep every 10 s + all outputs read",
             "master_fmu": "fmus/orbit.fmu through fmpy as the master drives it (master.engine.fmi.FmuUnit, prepared ports)"}
    lines = [
        "# Orbit unit benchmark",
        "",
        f"- date: {dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}",
        "- command: `" + " ".join(["python", "bench/bench_orbit.py", *(argv if argv is not None else sys.argv[1:])]) + "`",
        f"- commit: {commit} (figures measured on the working tree at that commit)",
        f"- machine: `{' '.join(platform.uname())}`, {os.cpu_count()} logical CPUs",
        f"- CPU: {cpu_name()}",
        f"- brahe {getattr(bh, '__version__', '?')}, numpy {np.__version__}, Python {platform.python_version()}",
        f"- scenario: the orbit unit's defaults (the paper's Sec. III.B), {args.days:g} simulated day(s), {n} communication steps of {H:g} s,"
        f" full force model (EGM2008 {cfg.gravity_degree}x{cfg.gravity_degree}, NRLMSISE-00, SRP conical,"
        f" Sun/Moon, relativity), RKF78 abs {cfg.abs_tol:g} rel {cfg.rel_tol:g}, default ground plan",
        f"- {args.repeat} interleaved rounds after a warm-up; load averages (1/5/15 min) before: "
        + " / ".join(f"{x:.2f}" for x in load0) + ", after: " + " / ".join(f"{x:.2f}" for x in load1),
        f"- other processes' busy cores per round (of {os.cpu_count()}): " + ", ".join(f"{x:.2f}" for x in other),
        f"- goal: the FMU through fmpy at most {GOAL_FMU:g}x the bare propagation",
        "",
        "| what | wall, fastest (s) | wall, median (s) | CPU, fastest (s) | wall ratio | CPU ratio | wall per step (us) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {names[k]} | {min(wall[k]):.3f} | {statistics.median(wall[k]):.3f} | {min(cpu[k]):.3f}"
              f" | {min(wall[k]) / min(wall['bare']):.3f} | {min(cpu[k]) / min(cpu['bare']):.3f} | {min(wall[k]) / n * 1e6:.0f} |"
              for k in times]
    lines += ["", "Ratios: fastest round against the fastest bare round (wall clock, and CPU time of this process, which"
              " other processes disturb less). Rounds, wall (s): "
              + "; ".join(f"{k} " + ", ".join(f"{x:.3f}" for x in v) for k, v in wall.items()) + ".", ""]
    for k, label in (("unit", "Model"), ("fmu", "FMU through fmpy's FMU2Slave API"), ("master_fmu", "FMU as the master drives it")):
        if k in times:
            rw, rc = min(wall[k]) / min(wall["bare"]), min(cpu[k]) / min(cpu["bare"])
            verdict = f": {'meets' if max(rw, rc) <= GOAL_FMU else 'MISSES'} the {GOAL_FMU:g}x goal" if k != "unit" else ""
            lines += [f"{label}: {rw:.2f}x bare (wall), {rc:.2f}x (CPU){verdict}."]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
