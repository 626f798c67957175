"""Cost of the gnss unit's two receiver models, per solution epoch (both receivers).

One simulated day (8640 epochs of 10 s) of a circular formation (leader at 514 km, chaser
200 m behind), ECEF truth computed beforehand; timed: ``GnssModel.update`` with the
statistical model and with the measurement model (constellation, ionosphere, channels,
pseudoranges, least-squares fixes); and, unless ``--no-fmu``, ``fmus/gnss.fmu`` through fmpy
(set the truth, doStep, read every output) with each model.  Each figure is the median
(and the minimum) of ``--repeats`` runs, in us per step.  Writes bench/gnss-results.md.

    python bench/bench_gnss.py [--days 1] [--repeats 5] [--no-fmu] [--models statistical]
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from gnss_fmu.config import GnssConfig  # noqa: E402
from master.results import provenance as machine  # noqa: E402
from master.results.provenance import cpu_name  # noqa: E402
from gnss_fmu.model import GnssModel, TruthEcef  # noqa: E402
from gnss_fmu.constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S  # noqa: E402

H = 10.0
A_M = 6892e3
GOAL_MS = 1.0
"""The issue's aim for the measurement model: well under 1 ms per epoch for both receivers."""
GOAL_STATISTICAL_US = 40.0
"""The aim for the statistical model (the default): at most 40 us per step, both receivers."""
MODELS = ("statistical", "measurement")


def formation_truth(n: int) -> list[TruthEcef]:
    """Circular orbits (i = 97.44 deg), chaser 200 m behind, rotated to ECEF at omega_E."""
    n_rad_s = math.sqrt(GM_EARTH_M3_S2 / A_M**3)
    inc = math.radians(97.44)
    out = []
    for k in range(n):
        t = k * H
        th = OMEGA_EARTH_RAD_S * t
        rot = np.array([[math.cos(th), math.sin(th), 0.0], [-math.sin(th), math.cos(th), 0.0], [0.0, 0.0, 1.0]])
        states = []
        for du in (0.0, -200.0 / A_M):
            u = n_rad_s * t + du
            r = A_M * np.array([math.cos(u), math.sin(u) * math.cos(inc), math.sin(u) * math.sin(inc)])
            v = A_M * n_rad_s * np.array([-math.sin(u), math.cos(u) * math.cos(inc), math.cos(u) * math.sin(inc)])
            states += [rot @ r, rot @ (v - np.cross([0.0, 0.0, OMEGA_EARTH_RAD_S], r))]
        out.append(TruthEcef(*states))
    return out


def model_us(model_name: str, truth: list[TruthEcef]) -> float:
    """us per step of ``GnssModel.update`` over ``truth`` (one run)."""
    model = GnssModel(GnssConfig(model=model_name))
    t0 = time.perf_counter()
    for k, tr in enumerate(truth):
        model.update(k * H, tr)
    return 1e6 * (time.perf_counter() - t0) / len(truth)


def fmu_us(model_name: str, truth: list[TruthEcef]) -> float:
    """us per step of fmus/gnss.fmu through fmpy over ``truth`` (one run)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from master.fmutools.build import ensure_built

    path = ensure_built("gnss")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [vr[f"{w}_{q}_ecef_{a}"] for w in ("leader", "chaser") for q in "rv" for a in "xyz"]
    outs = [v for v in md.modelVariables if v.causality == "output"]
    by_type = {t: [v.valueReference for v in outs if v.type == t] for t in ("Real", "Integer", "Boolean")}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="gnss")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setString([vr["model"]], [model_name])
    rows = [np.concatenate((tr.leader_r_ecef_m, tr.leader_v_ecef_m_s, tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s)).tolist()
            for tr in truth]
    s.setReal(ins, rows[0])
    s.exitInitializationMode()
    t0 = time.perf_counter()
    for k in range(1, len(rows)):
        s.setReal(ins, rows[k])
        s.doStep(currentCommunicationPoint=(k - 1) * H, communicationStepSize=H)
        s.getReal(by_type["Real"])
        s.getInteger(by_type["Integer"])
        s.getBoolean(by_type["Boolean"])
    elapsed = time.perf_counter() - t0
    s.terminate()
    s.fmi2FreeInstance(s.component)  # not freeInstance: see tests/test_gnss_fmu.py, GnssRun.free
    return 1e6 * elapsed / (len(rows) - 1)


def master_fmu_us(model_name: str, truth: list[TruthEcef]) -> float:
    """us per step of fmus/gnss.fmu as the testbed's master drives it (master.engine.fmi.FmuUnit: fmpy's FMI
    functions on ctypes arrays prepared once): set the truth, doStep, read every output by type."""
    from master.fmutools.build import ensure_built
    from master.engine.fmi import FmuUnit

    unit = FmuUnit("gnss", ensure_built("gnss"))
    rows = [np.concatenate((tr.leader_r_ecef_m, tr.leader_v_ecef_m_s, tr.chaser_r_ecef_m, tr.chaser_v_ecef_m_s)).tolist()
            for tr in truth]
    try:
        unit.instantiate(start_time_s=0.0, stop_time_s=len(rows) * H)
        unit.set_parameters({"model": model_name})
        inputs = unit.port([f"{w}_{q}_ecef_{a}" for w in ("leader", "chaser") for q in "rv" for a in "xyz"])
        unit.set(inputs, rows[0])
        unit.exit_initialization()
        outs = [v for v in unit.md.modelVariables if v.causality == "output"]
        ports = [unit.port([v.name for v in outs if v.type == kind]) for kind in ("Real", "Integer", "Boolean")]
        t0 = time.perf_counter()
        for k in range(1, len(rows)):
            unit.set(inputs, rows[k])
            unit.do_step((k - 1) * H, H)
            for port in ports:
                unit.get(port)
        elapsed = time.perf_counter() - t0
    finally:
        unit.close()
    return 1e6 * elapsed / (len(rows) - 1)


def repeated(fn, model_name: str, truth: list[TruthEcef], repeats: int) -> tuple[float, float]:
    """(median, minimum) of ``repeats`` runs of ``fn``, us per step."""
    runs = [fn(model_name, truth) for _ in range(repeats)]
    return statistics.median(runs), min(runs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS))
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "gnss-results.md")
    args = ap.parse_args(argv)
    n = int(round(args.days * 86400.0 / H))
    truth = formation_truth(n)
    load0 = os.getloadavg()
    res = {m: repeated(model_us, m, truth, args.repeats) for m in args.models}
    fmu = {} if args.no_fmu else {m: repeated(fmu_us, m, truth, args.repeats) for m in args.models}
    load1 = os.getloadavg()
    commit = machine.commit()
    lines = [
        "# gnss unit: cost per solution epoch (both receivers)",
        "",
        f"`python bench/bench_gnss.py --days {args.days:g} --repeats {args.repeats}{' --no-fmu' if args.no_fmu else ''}"
        f"{' --models ' + ' '.join(args.models) if args.models != list(MODELS) else ''}`: "
        f"{n} steps of 10 s, circular formation 200 m apart; median (min) of the repeats, us per step.",
        "",
        f"- date: {dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}, commit {commit}",
        f"- machine: {cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, numpy {np.__version__}",
        f"- load averages (1/5/15 min) at the start: {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f}, "
        f"at the end: {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}",
        "",
        "| model | GnssModel.update (us/step) | fmus/gnss.fmu through fmpy (us/step) | goal (GnssModel.update) |",
        "|---|---:|---:|---|",
    ]
    nan = (math.nan, math.nan)
    for m in args.models:
        med = res[m][0]
        goal = (f"<= {GOAL_STATISTICAL_US:g} us: {'met' if med <= GOAL_STATISTICAL_US else 'MISSED'}" if m == "statistical"
                else f"< {GOAL_MS:g} ms: {'met' if med < 1e3 * GOAL_MS else 'MISSED'}")
        f_med, f_min = fmu.get(m, nan)
        lines.append(f"| {m} | {med:.1f} ({res[m][1]:.1f}) | {f_med:.1f} ({f_min:.1f}) | {goal} |")
    if set(MODELS) <= set(res):
        extra = (res["measurement"][0] - res["statistical"][0]) * 86400 / 1e6
        lines += ["", f"Over the 10-day closed loop (86 400 steps) the measurement model adds about {extra:.0f} s of "
                      "model time to the run's wall time (the rest of the loop unchanged)."]
    lines.append("")
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
