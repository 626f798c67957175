"""Cost of the gnss unit's two receiver models, per solution epoch (both receivers).

One simulated day (8640 epochs of 10 s) of a circular formation (leader at 514 km, chaser
200 m behind), ECEF truth computed beforehand; timed: ``GnssModel.update`` with the
statistical model and with the measurement model (constellation, ionosphere, channels,
pseudoranges, least-squares fixes), best of ``--repeats``; and, unless ``--no-fmu``,
``fmus/gnss.fmu`` through fmpy (set the truth, doStep, read every output) with each model.
Writes bench/gnss-results.md.

    python bench/bench_gnss.py [--days 1] [--repeats 3] [--no-fmu]
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_orbit import cpu_name  # noqa: E402
from gnss_fmu.config import GnssConfig  # noqa: E402
from gnss_fmu.model import GnssModel, TruthEcef  # noqa: E402
from gnss_fmu.constants import GM_EARTH_M3_S2, OMEGA_EARTH_RAD_S  # noqa: E402

H = 10.0
A_M = 6892e3
GOAL_MS = 1.0
"""The issue's aim for the measurement model: well under 1 ms per epoch for both receivers."""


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


def model_ms(model_name: str, truth: list[TruthEcef], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        model = GnssModel(GnssConfig(model=model_name))
        t0 = time.perf_counter()
        for k, tr in enumerate(truth):
            model.update(k * H, tr)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best / len(truth)


def fmu_ms(model_name: str, truth: list[TruthEcef]) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from master.build import ensure_built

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
    return 1e3 * elapsed / (len(rows) - 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "gnss-results.md")
    args = ap.parse_args(argv)
    n = int(round(args.days * 86400.0 / H))
    truth = formation_truth(n)
    load0 = os.getloadavg()
    res = {m: model_ms(m, truth, args.repeats) for m in ("statistical", "measurement")}
    fmu = {} if args.no_fmu else {m: fmu_ms(m, truth) for m in ("statistical", "measurement")}
    load1 = os.getloadavg()
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    lines = [
        "# gnss unit: cost per solution epoch (both receivers)",
        "",
        f"`python bench/bench_gnss.py --days {args.days:g} --repeats {args.repeats}`{' --no-fmu' if args.no_fmu else ''}: "
        f"{n} epochs of 10 s, circular formation 200 m apart.",
        "",
        f"- date: {dt.datetime.now(dt.timezone.utc).isoformat(timespec='seconds')}, commit {commit}",
        f"- machine: {cpu_name()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, numpy {np.__version__}",
        f"- load averages (1/5/15 min) at the start: {load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f}, "
        f"at the end: {load1[0]:.2f} / {load1[1]:.2f} / {load1[2]:.2f}",
        "",
        "| model | GnssModel.update (ms/epoch, best of repeats) | fmus/gnss.fmu through fmpy (ms/epoch) | goal |",
        "|---|---:|---:|---|",
    ]
    for m in ("statistical", "measurement"):
        goal = f"< {GOAL_MS:g} ms: {'met' if res[m] < GOAL_MS else 'MISSED'}" if m == "measurement" else ""
        lines.append(f"| {m} | {res[m]:.3f} | {fmu.get(m, float('nan')):.3f} | {goal} |")
    extra = (res["measurement"] - res["statistical"]) * 8640 * 10 / 1e3
    lines += ["", f"Over the 10-day closed loop (86 400 epochs) the measurement model adds about {extra:.0f} s of "
                  "model time to the run's wall time (the rest of the loop unchanged).", ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
