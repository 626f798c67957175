"""Cost of the orbit unit against brahe's bare propagation of the same two orbits.

Both measured in one run, full force model (EGM2008 30x30, NRLMSISE-00, SRP with conical
shadow, Sun/Moon, relativity), default scenario, one simulated day:
  - bare: one brahe NumericalOrbitPropagator per satellite, propagate_to(end) in one call,
    same integrator settings (orbit_fmu.forces.propagation_config);
  - unit: orbit_fmu.model.OrbitModel.update at 10 s communication steps (all outputs, ECEF
    included, the default ground plan);
  - fmu (unless --no-fmu): fmus/orbit.fmu through fmpy's FMU2Slave, 10 s doStep, reading
    every output after each step, as the master does.
Writes bench/orbit-results.md.

    python bench/bench_orbit.py [--days 1] [--no-fmu]
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import subprocess
import sys
import time
from pathlib import Path

import brahe as bh
import numpy as np

from orbit_fmu import forces
from orbit_fmu.config import OrbitConfig
from orbit_fmu.model import OrbitModel, brahe_epoch, initial_states

H = 10.0
ROOT = Path(__file__).resolve().parents[1]


def bare(cfg: OrbitConfig, end_s: float) -> float:
    forces.use_bundled_data()

    ep = brahe_epoch(cfg)
    t = time.perf_counter()
    for x, sc in zip(initial_states(cfg), (cfg.leader, cfg.chaser)):
        p = bh.NumericalOrbitPropagator(ep, x, forces.propagation_config(cfg), forces.force_model(cfg),
                                        forces.spacecraft_params(sc))
        p.propagate_to(ep + end_s)
    return time.perf_counter() - t


def unit(cfg: OrbitConfig, n: int) -> float:
    t = time.perf_counter()
    model = OrbitModel(cfg)
    for k in range(n):
        model.update(k * H, (k + 1) * H)
    return time.perf_counter() - t


def fmu(n: int) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from master.build import ensure_built
    path = ensure_built("orbit")
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    real_vr = [v.valueReference for v in outs if v.type == "Real"]
    int_vr = [v.valueReference for v in outs if v.type == "Integer"]
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="orbit")
    t = time.perf_counter()
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(n):
        s.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        s.getReal(real_vr)
        s.getInteger(int_vr)
    elapsed = time.perf_counter() - t
    s.terminate()
    s.freeInstance()
    return elapsed


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "orbit-results.md")
    args = ap.parse_args(argv)
    cfg = OrbitConfig()
    n = int(round(args.days * 86400.0 / H))
    t_bare = bare(cfg, n * H)
    t_unit = unit(cfg, n)
    t_fmu = None if args.no_fmu else fmu(n)
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    rows = [("brahe bare propagation, 2 satellites, one propagate_to each", t_bare, 1.0),
            ("orbit model, OrbitModel.update every 10 s", t_unit, t_unit / t_bare)]
    if t_fmu is not None:
        rows.append(("fmus/orbit.fmu through fmpy, doStep every 10 s + all outputs read", t_fmu, t_fmu / t_bare))
    lines = [
        "# Orbit unit benchmark",
        "",
        f"- date: {dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}",
        "- command: `" + " ".join(["python", "bench/bench_orbit.py", *(argv if argv is not None else sys.argv[1:])]) + "`",
        f"- commit: {commit} (figures measured on the working tree at that commit)",
        f"- machine: `{' '.join(platform.uname())}`",
        f"- CPU: {cpu_name()}",
        f"- brahe {getattr(bh, '__version__', '?')}, numpy {np.__version__}, Python {platform.python_version()}",
        f"- scenario: the orbit unit's defaults (the paper's Sec. III.B), {args.days:g} simulated day(s), {n} communication steps of {H:g} s,"
        f" full force model (EGM2008 {cfg.gravity_degree}x{cfg.gravity_degree}, NRLMSISE-00, SRP conical,"
        f" Sun/Moon, relativity), RKF78 abs {cfg.abs_tol:g} rel {cfg.rel_tol:g}, default ground plan",
        "- goal: unit cost at most 1.5x the bare propagation",
        "",
        "| what | wall time (s) | ratio to bare |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {sec:.3f} | {ratio:.3f} |" for name, sec, ratio in rows]
    verdict = "meets" if t_unit / t_bare <= 1.5 else "MISSES"
    lines += ["", f"Model: {t_unit / t_bare:.2f}x bare ({verdict} the 1.5x goal)."]
    if t_fmu is not None:
        verdict = "meets" if t_fmu / t_bare <= 1.5 else "MISSES"
        lines += [f"FMU through fmpy: {t_fmu / t_bare:.2f}x bare ({verdict} the 1.5x goal)."]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
