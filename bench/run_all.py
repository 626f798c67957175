"""Every benchmark of the project, one command; writes bench/RESULTS.md (machine, date, commit, load).

    python bench/run_all.py [--loop-days 10] [--campaign-days 0.5] [--campaign-runs 8] [--quick]

Each figure is recorded beside its goal (met / missed); the goals are the speed work's and, for the
campaign scaling, the earlier Monte Carlo issue's:

1. flight-core call: ``bench_flight_core.measure`` (median and p95 of one TaffFlightSoftware.step
   with a measurement update, the fastest of 3 rounds); goal median <= 50 us;
2. gnss unit, statistical model: ``bench_gnss`` (``GnssModel.update``, ``fmus/gnss.fmu`` through
   fmpy's FMU2Slave API and as the master drives it; us per step, median of repeats); goal <= 40 us
   per step;
3. orbit unit against bare brahe: ``bench_orbit.bare`` / ``unit`` / ``fmu`` / ``master_fmu``, one
   simulated day; goal FMU through fmpy <= 1.10x bare (judged both through fmpy's FMU2Slave API and
   as the master drives it);
4. the closed loop against the physics, side by side in this run: brahe's bare propagation of
   the scenario's two orbits over the loop's days (``bench_orbit.bare`` with the scenario's orbit
   parameters), then the closed loop of tandemx_n3 (``master.engine.cosim.run_scenario``, whole call:
   FMU loading, stepping, the record, summary); goal ratio <= 2.0 (stretch 1.5); the shares of
   ``unit_time_s`` (orbit, gnss, taff, master); the size of its record against its CSV export (goal
   at most half);
5. a campaign of 8 short runs on a LocalCluster of 1 and of 2 worker processes: throughput,
   speed-up and scaling efficiency (goal >= 1.8x); runs shortened (``--campaign-days``);
6. the committed Monte Carlo evidence (validation/montecarlo_n3/campaign.json, read, not run
   here: it takes tens of minutes): runs, days, wall time and machine; goal >= 50 runs of 10 days;
7. the hardware-in-the-loop link (``bench_link.measure``, docs/hil.md): the round trip per step the
   standalone FMU adds on top of the flight software's own CPU time (goal median <= 60 us, p99 <=
   250 us), its start-up at instantiate (goal <= 2 s), and the closed loop with ``--target`` on
   localhost beside the in-process loop, in turns (goal <= 1.15x).  Needs fmus/taff-standalone.fmu
   with its frozen target (``taff build --standalone``); skipped with a note when it is not there.

The load averages before and after each part, and the cores other processes kept busy meanwhile
(psutil), are recorded: on a shared machine the figures are only as clean as the load says.
``--quick`` (short lengths) checks the script, not the product.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from master.results import provenance as machine  # noqa: E402
from master.results.provenance import CpuProbe  # noqa: E402

GOAL_FLIGHT_CORE_US = 50.0
GOAL_GNSS_US = 40.0
GOAL_ORBIT_RATIO = 1.10
GOAL_LOOP_RATIO, STRETCH_LOOP_RATIO = 2.0, 1.5
GOAL_SCALING = 1.8
GOAL_RECORD_SIZE = 0.5
"""The columnar record at most half the size of the same time series as CSV."""
GOAL_MC_RUNS, GOAL_MC_DAYS = 50, 10.0
GOAL_LINK_MEDIAN_US, GOAL_LINK_P99_US = 60.0, 250.0
"""Round trip per step the standalone FMU adds on top of the flight software's own time (one machine)."""
GOAL_LINK_STARTUP_S = 2.0
GOAL_TARGET_LOOP_RATIO = 1.15
"""The closed loop with --target on localhost against the in-process loop."""
STANDALONE_FMU = ROOT / "fmus" / "taff-standalone.fmu"
MC_EVIDENCE = ROOT / "validation" / "montecarlo_n3" / "campaign.json"


def _verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def _load() -> str:
    from master.results.provenance import load_averages

    return load_averages()


def bench_flight_core(calls: int) -> dict:
    import bench_flight_core

    load0 = _load()
    probe = CpuProbe()
    rounds = [bench_flight_core.measure(calls) for _ in range(3)]  # the VM's speed drifts: the fastest of 3
    median, p95 = min(rounds)
    return {"calls": calls, "median_us": median, "p95_us": p95, "round_medians_us": [m for m, _ in rounds], "load_before": load0, "load_after": _load(), "cpu": probe.stop()}


def bench_gnss(days: float, repeats: int) -> dict:
    import bench_gnss

    truth = bench_gnss.formation_truth(int(round(days * 86400.0 / bench_gnss.H)))
    load0 = _load()
    probe = CpuProbe()
    model = bench_gnss.repeated(bench_gnss.model_us, "statistical", truth, repeats)
    fmu = bench_gnss.repeated(bench_gnss.fmu_us, "statistical", truth, repeats)
    master = bench_gnss.repeated(bench_gnss.master_fmu_us, "statistical", truth, repeats)
    return {"days": days, "steps": len(truth), "repeats": repeats, "model_us": model, "fmu_us": fmu, "master_fmu_us": master,
            "load_before": load0, "load_after": _load(), "cpu": probe.stop()}


def bench_orbit(days: float, repeat: int = 3) -> dict:
    """bench_orbit's bare / unit / fmu / master_fmu in ``repeat`` interleaved rounds after its warm-up
    (a cold first propagation costs ~1.5x, and the VM's speed drifts over seconds): per part the
    fastest round's [wall, CPU] s (by CPU time), as bench/bench_orbit.py reports them."""
    import bench_orbit
    from orbit_fmu.config import OrbitConfig

    cfg = OrbitConfig()
    n = int(round(days * 86400.0 / bench_orbit.H))
    load0 = _load()
    probe = CpuProbe()
    times, _ = bench_orbit._rounds(cfg, n, repeat, True)
    best = {k: min(v, key=lambda x: float(x[1])).tolist() for k, v in times.items()}
    return {"days": days, "steps": n, "rounds": repeat, "bare_s": best["bare"], "unit_s": best["unit"], "fmu_s": best["fmu"],
            "master_fmu_s": best["master_fmu"], "load_before": load0, "load_after": _load(), "cpu": probe.stop()}


def bench_closed_loop(days: float, work: Path) -> dict:
    """brahe's bare propagation of the scenario's two orbits over ``days``, then the closed loop of the same days."""
    import bench_orbit
    from master.engine.cosim import run_scenario
    from master.fmutools.build import project_fmus
    from master.experiment.plan import RunPlan
    from master.experiment.scenario import load_scenario
    from orbit_fmu.config import OrbitConfig

    scenario = load_scenario("tandemx_n3").with_days(days)
    cfg = OrbitConfig.from_fmu_values(RunPlan.from_scenario(scenario).start_values["orbit"])
    bench_orbit.bare(cfg, 600.0)  # warm-up: brahe's first propagation of a process is slower
    load0 = _load()
    probe = CpuProbe()
    bare_s, bare_cpu_s = bench_orbit.bare(cfg, days * 86400.0, clock=bench_orbit.wall_and_cpu).tolist()
    bare_cpu = probe.stop()
    probe = CpuProbe()
    t0, c0 = time.perf_counter(), time.process_time()
    result = run_scenario(scenario, work / "closed_loop", quiet=True, fmu_paths=project_fmus())
    wall, cpu_s = time.perf_counter() - t0, time.process_time() - c0
    cpu = probe.stop()
    s = result.summary
    from master.results.timeseries import write_csv

    record = work / "closed_loop" / "timeseries"
    record_bytes = sum(p.stat().st_size for p in record.iterdir())
    csv_bytes = write_csv(work / "closed_loop" / "timeseries.csv", work / "closed_loop").stat().st_size
    return {"days": days, "status": result.status, "bare_s": bare_s, "record_bytes": record_bytes, "csv_bytes": csv_bytes, "bare_cpu_s": bare_cpu_s, "wall_s": wall, "cpu_s": cpu_s,
            "ratio": wall / bare_s, "cpu_ratio": cpu_s / bare_cpu_s,
            "run_wall_time_s": s.get("wall_time_s"), "unit_time_s": s.get("unit_time_s", {}),
            "load_before": load0, "load_after": _load(), "cpu": cpu, "bare_cpu": bare_cpu}


def bench_campaign(runs: int, days: float, workers: int, work: Path) -> dict:
    from master.campaigns.montecarlo import dask_client, run_campaign
    from master.experiment.scenario import load_scenario

    scenario = load_scenario("tandemx_n3").with_days(days)
    out = work / f"campaign_{workers}w"
    shutil.rmtree(out, ignore_errors=True)
    load0 = _load()
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        t_up = time.perf_counter() - t0
        probe = CpuProbe()
        t1 = time.perf_counter()
        result = run_campaign(scenario, out, runs=runs, client=client, progress=False)
        wall = time.perf_counter() - t1
        cpu = probe.stop()
    c = result.campaign
    run_walls = c["metrics"]["wall_time_s"]
    return {"workers": workers, "runs": runs, "days": days, "cluster_start_s": t_up, "wall_s": wall,
            "runs_phase_s": result.runs_phase_s, "summary_phase_s": result.summary_phase_s,
            "throughput_runs_per_min": 60.0 * runs / result.runs_phase_s, "completed": c["completed"], "failed": len(c["failed"]),
            "run_wall_mean_s": run_walls["mean"], "load_before": load0, "load_after": _load(), "cpu": cpu}


def montecarlo_evidence(path: Path = MC_EVIDENCE) -> dict | None:
    """The committed campaign's size, run length, wall time and machine (campaign.json), or None."""
    try:
        c = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    e = c.get("execution") or {}
    return {"path": path.relative_to(ROOT).as_posix(), "runs": c.get("runs"), "completed": c.get("completed"), "days": c.get("days"),
            "command": c.get("command", ""), "written_utc": c.get("written_utc", ""), "runs_phase_s": e.get("runs_phase_s"),
            "workers": e.get("workers"), "machine": e.get("machine"), "runs_executed": e.get("runs_executed")}


def goals(r: dict) -> list[tuple[str, str, str, str]]:
    """(figure, measured, goal, verdict) of every goal."""
    fc, gn, orb, loop, camp, mc = r["flight_core"], r["gnss"], r["orbit"], r["closed_loop"], r["campaign"], r["montecarlo"]
    speedup = camp[1]["throughput_runs_per_min"] / camp[0]["throughput_runs_per_min"]
    fmu_ratio = orb["fmu_s"][1] / orb["bare_s"][1]
    master_ratio = orb["master_fmu_s"][1] / orb["bare_s"][1]
    rows = [
        ("flight-core call, median", f"{fc['median_us']:.1f} us", f"<= {GOAL_FLIGHT_CORE_US:g} us", _verdict(fc["median_us"] <= GOAL_FLIGHT_CORE_US)),
        ("gnss unit (statistical), GnssModel.update per step", f"{gn['model_us'][0]:.1f} us", f"<= {GOAL_GNSS_US:g} us",
         _verdict(gn["model_us"][0] <= GOAL_GNSS_US)),
        ("gnss unit (statistical), fmus/gnss.fmu through fmpy's FMU2Slave API per step", f"{gn['fmu_us'][0]:.1f} us", f"<= {GOAL_GNSS_US:g} us",
         _verdict(gn["fmu_us"][0] <= GOAL_GNSS_US)),
        ("gnss unit (statistical), fmus/gnss.fmu as the master drives it per step", f"{gn['master_fmu_us'][0]:.1f} us", f"<= {GOAL_GNSS_US:g} us",
         _verdict(gn["master_fmu_us"][0] <= GOAL_GNSS_US)),
        ("orbit unit, fmus/orbit.fmu through fmpy's FMU2Slave API / bare brahe (CPU time)", f"{fmu_ratio:.2f}x (wall {orb['fmu_s'][0] / orb['bare_s'][0]:.2f}x)", f"<= {GOAL_ORBIT_RATIO:g}x", _verdict(fmu_ratio <= GOAL_ORBIT_RATIO)),
        ("orbit unit, fmus/orbit.fmu through fmpy as the master drives it / bare brahe (CPU time)", f"{master_ratio:.2f}x (wall {orb['master_fmu_s'][0] / orb['bare_s'][0]:.2f}x)",
         f"<= {GOAL_ORBIT_RATIO:g}x", _verdict(master_ratio <= GOAL_ORBIT_RATIO)),
        (f"closed loop tandemx_n3 {loop['days']:g} d / bare brahe, same run (CPU time)",
         f"{loop['cpu_ratio']:.2f}x ({loop['cpu_s']:.1f} s / {loop['bare_cpu_s']:.1f} s; wall {loop['ratio']:.2f}x)",
         f"<= {GOAL_LOOP_RATIO:g}x (stretch {STRETCH_LOOP_RATIO:g}x)",
         _verdict(loop["cpu_ratio"] <= GOAL_LOOP_RATIO) + (" (stretch met)" if loop["cpu_ratio"] <= STRETCH_LOOP_RATIO else "")),
        (f"time series of the {loop['days']:g}-day closed loop: record (Parquet) / CSV size",
         f"{loop['record_bytes'] / loop['csv_bytes']:.2f} ({loop['record_bytes'] / 1e6:.1f} MB / {loop['csv_bytes'] / 1e6:.1f} MB)",
         f"<= {GOAL_RECORD_SIZE:g}", _verdict(loop["record_bytes"] <= GOAL_RECORD_SIZE * loop["csv_bytes"])),
        ("campaign throughput, 1 -> 2 workers", f"{speedup:.2f}x", f">= {GOAL_SCALING:g}x", _verdict(speedup >= GOAL_SCALING)),
    ]
    rows += _link_goals(r.get("link"))
    if mc is None:
        rows.append(("Monte Carlo evidence in validation/", "none committed", f">= {GOAL_MC_RUNS} runs of {GOAL_MC_DAYS:g} days", "MISSED"))
    else:
        ok = (mc["completed"] or 0) >= GOAL_MC_RUNS and (mc["days"] or 0) >= GOAL_MC_DAYS
        rows.append((f"Monte Carlo evidence ({mc['path']})", f"{mc['completed']} of {mc['runs']} runs of {mc['days']:g} days completed",
                     f">= {GOAL_MC_RUNS} runs of {GOAL_MC_DAYS:g} days", _verdict(ok)))
    return rows


def _link_goals(link: dict | None) -> list[tuple[str, str, str, str]]:
    """The goals of part 7 (none when it did not run)."""
    if not link:
        return []
    own = link["paths"]["own"]
    added_p99 = own["p99_us"] - link["fsw_us"]
    startup = max(link["startup_s"]["own"])
    rows = [
        ("standalone FMU, round trip added per step on top of the flight software, median", f"{own['added_us']:.1f} us",
         f"<= {GOAL_LINK_MEDIAN_US:g} us", _verdict(own["added_us"] <= GOAL_LINK_MEDIAN_US)),
        ("standalone FMU, round trip added per step, p99", f"{added_p99:.1f} us", f"<= {GOAL_LINK_P99_US:g} us",
         _verdict(added_p99 <= GOAL_LINK_P99_US)),
        ("standalone FMU, start-up at instantiate (its own frozen target), worst of the repeats", f"{startup:.2f} s",
         f"<= {GOAL_LINK_STARTUP_S:g} s", _verdict(startup <= GOAL_LINK_STARTUP_S)),
    ]
    loop = link.get("closed_loop")
    if loop:
        days = link["days"]
        rows.append((f"closed loop tandemx_n3 {days:g} d with --target on localhost / in-process, in turns (wall)",
                     f"{loop['ratio']:.2f}x ({loop['median_s']['target']:.1f} s / {loop['median_s']['in-process']:.1f} s)",
                     f"<= {GOAL_TARGET_LOOP_RATIO:g}x", _verdict(loop["ratio"] <= GOAL_TARGET_LOOP_RATIO)))
    return rows


def bench_link(days: float, steps: int, repeat: int) -> dict | None:
    """Part 7 (bench_link.measure), or None without the standalone FMU's frozen target."""
    import zipfile

    if not STANDALONE_FMU.is_file() or "resources/target/taff-target" not in zipfile.ZipFile(STANDALONE_FMU).namelist():
        return None
    import bench_link

    return {**bench_link.measure(steps=steps, repeat=repeat, days=days, fmu=STANDALONE_FMU), "days": days}


def _markdown(r: dict, args: argparse.Namespace) -> str:
    fc, gn, orb, loop, mc = r["flight_core"], r["gnss"], r["orbit"], r["closed_loop"], r["montecarlo"]
    lines = [
        "# Benchmarks",
        "",
        f"Written by `{r['command']}`; every figure below was measured by that one run (section 6 reads the committed campaign).",
        "",
        f"- date: {r['date']}",
        f"- commit: {r['commit']}{' (working tree with uncommitted changes: ' + r['dirty'] + ')' if r['dirty'] else ''}",
        f"- machine: `{r['uname']}`, {os.cpu_count()} logical CPUs, CPU {r['cpu']}",
        f"- Python {platform.python_version()}; load averages (1/5/15 min) at the start: {r['load_start']}, at the end: {r['load_end']}",
        f"- total time of the command: {r['total_s']:.0f} s",
        "",
        "## Goals",
        "",
        "| figure | measured | goal | verdict |",
        "|---|---:|---|---|",
        *(f"| {a} | {b} | {c} | {d} |" for a, b, c, d in goals(r)),
        "",
        "## 1. Flight-core call (`bench/bench_flight_core.py`)",
        "",
        "| calls | median (us), fastest of 3 rounds | p95 (us) | medians of the 3 rounds (us) | other processes' cores |",
        "|---:|---:|---:|---|---:|",
        f"| {fc['calls']} | {fc['median_us']:.1f} | {fc['p95_us']:.1f} | {', '.join(f'{m:.1f}' for m in fc['round_medians_us'])} | {fc['cpu']['other_cores']:.2f} |",
        "",
        "(paper, LEON-3 flight computer: 14 ms)",
        "",
        f"## 2. gnss unit, statistical model (`bench/bench_gnss.py`), {gn['steps']} steps, median (minimum) of {gn['repeats']} repeats",
        "",
        "| what | us per step |",
        "|---|---:|",
        f"| GnssModel.update (both receivers, the ISL) | {gn['model_us'][0]:.1f} ({gn['model_us'][1]:.1f}) |",
        f"| fmus/gnss.fmu through fmpy's FMU2Slave API (set truth, doStep, read every output; ctypes arrays built at each call) | {gn['fmu_us'][0]:.1f} ({gn['fmu_us'][1]:.1f}) |",
        f"| fmus/gnss.fmu as the master drives it (master.engine.fmi.FmuUnit, ctypes arrays prepared once) | {gn['master_fmu_us'][0]:.1f} ({gn['master_fmu_us'][1]:.1f}) |",
        "",
        f"Other processes kept {gn['cpu']['other_cores']:.2f} cores busy meanwhile.",
        "",
        f"## 3. Orbit unit against bare brahe (`bench/bench_orbit.py`), {orb['days']:g} day, {orb['steps']} steps of 10 s, fastest of {orb['rounds']} interleaved rounds",
        "",
        "| what | wall (s) | CPU (s) | ratio to bare, wall | ratio to bare, CPU |",
        "|---|---:|---:|---:|---:|",
        *(f"| {label} | {orb[k][0]:.2f} | {orb[k][1]:.2f} | {orb[k][0] / orb['bare_s'][0]:.2f} | {orb[k][1] / orb['bare_s'][1]:.2f} |"
          for label, k in (("brahe bare propagation, 2 satellites", "bare_s"), ("orbit model, update every 10 s", "unit_s"),
                           ("fmus/orbit.fmu through fmpy's FMU2Slave API (ctypes arrays built at each call)", "fmu_s"),
                           ("fmus/orbit.fmu as the master drives it (master.engine.fmi.FmuUnit, ctypes arrays prepared once)", "master_fmu_s"))),
        "",
        f"Other processes kept {orb['cpu']['other_cores']:.2f} cores busy meanwhile.",
        "",
        f"## 4. Closed loop against the physics, tandemx_n3, {loop['days']:g} days, side by side",
        "",
        "| what | wall (s) | CPU (s) | ratio, wall | ratio, CPU | other processes' cores |",
        "|---|---:|---:|---:|---:|---:|",
        f"| brahe bare propagation of the scenario's two orbits, {loop['days']:g} days | {loop['bare_s']:.1f} | {loop['bare_cpu_s']:.1f} | 1.00 | 1.00 | {loop['bare_cpu']['other_cores']:.2f} |",
        f"| closed loop, `run_scenario` whole call, as `taff run` (checkpoints, the record, summary; status {loop['status']}) | {loop['wall_s']:.1f} | {loop['cpu_s']:.1f} | {loop['ratio']:.2f} | {loop['cpu_ratio']:.2f} | {loop['cpu']['other_cores']:.2f} |",
        "",
    ]
    ut = loop["unit_time_s"] or {}
    total = sum(ut.values()) or float("nan")
    steps = loop["days"] * 8640.0
    lines += [
        "| part | time (s) | share | us per step |",
        "|---|---:|---:|---:|",
        *(f"| {k} | {v:.1f} | {100 * v / total:.0f} % | {1e6 * v / steps:.0f} |" for k, v in ut.items()),
        f"| bare brahe (for comparison, wall) | {loop['bare_s']:.1f} | | {1e6 * loop['bare_s'] / steps:.0f} |",
        "",
        "(`unit_time_s` of summary.json: each unit's set-inputs + doStep + get-outputs through FMI; master = the rest:"
        " FMU loading, the record (outputs into the buffer, truth geometry per part, Parquet parts, compaction), summary.)",
        "",
    ]
    camp = r["campaign_all"]
    lines += [
        f"## 5. Campaign of {camp[0]['runs']} runs of {camp[0]['days']:g} day (tandemx_n3 with its [montecarlo] dispersions) on 1 and 2 workers",
        "",
        "Throughput = runs / runs phase (first submission to last result, cluster already started; each worker's first"
        " run includes its imports and FMU loading, as in any campaign).  The summary phase (campaign.json, campaign.md,"
        " histograms; serial, in the client) and the cluster start-up are given apart; the whole call is 'campaign wall'.",
        "",
        "| workers | cluster start (s) | runs phase (s) | summary phase (s) | campaign wall (s) | runs/min | mean run wall inside the worker (s) | completed | failed | campaign's cores | other processes' cores |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *(f"| {c['workers']} | {c['cluster_start_s']:.1f} | {c['runs_phase_s']:.1f} | {c['summary_phase_s']:.1f} | {c['wall_s']:.1f} | {c['throughput_runs_per_min']:.2f} | {c['run_wall_mean_s']:.2f} | {c['completed']} | {c['failed']} | {c['cpu']['own_cores']:.2f} | {c['cpu']['other_cores']:.2f} |" for c in camp),
        "",
    ]
    camp = r["campaign"]
    speedup = camp[1]["throughput_runs_per_min"] / camp[0]["throughput_runs_per_min"]
    per_core = (camp[1]["throughput_runs_per_min"] / camp[1]["cpu"]["own_cores"]) / (camp[0]["throughput_runs_per_min"] / camp[0]["cpu"]["own_cores"])
    lines += [
        f"Campaigns run interleaved (1, 2, 1, 2 ... workers, {len(r['campaign_all']) // 2} of each); the speed-up uses the fastest of each"
        f" worker count (runs phase {camp[0]['runs_phase_s']:.1f} s on 1, {camp[1]['runs_phase_s']:.1f} s on 2).",
        f"Throughput per core the campaign obtained, 2 workers / 1 worker: {per_core:.2f} (1.0 = no parallel overhead);"
        f" speed-up {speedup:.2f}x, scaling efficiency {100 * speedup / 2:.0f} %.",
        "",
        "## 6. Monte Carlo evidence (read from the committed campaign, not run by this command)",
        "",
    ]
    if mc is None:
        lines += [f"No campaign at {MC_EVIDENCE.relative_to(ROOT).as_posix()}.", ""]
    else:
        wall = f"{mc['runs_phase_s'] / 60:.1f} min" if isinstance(mc["runs_phase_s"], (int, float)) else "not recorded"
        lines += [
            f"- `{mc['path']}`: {mc['completed']} of {mc['runs']} runs of {mc['days']:g} days completed, written {mc['written_utc']}",
            f"- command: `{mc['command']}`",
            (f"- wall time of the runs ({mc['runs_executed']} runs executed by that call): {wall} on {mc['workers']} worker processes; machine: {mc['machine']}"
             if mc["machine"] else "- wall time and machine: not recorded in campaign.json (a campaign written before they were)"),
            "",
        ]
    lines += ["## 7. The hardware-in-the-loop link (`bench/bench_link.py`, docs/hil.md)", ""]
    if r.get("link") is None:
        lines += ["Not measured: no fmus/taff-standalone.fmu with its frozen target (`taff build --standalone`).", ""]
    else:
        import bench_link

        lines += bench_link.markdown(r["link"]) + [
            "",
            "\"Added\" is a path's median minus the flight software's own CPU time for the same inputs (the C host gives the"
            " FMU's start values: the flight core's shortest path); start-up is fmi2Instantiate to the end of"
            " fmi2ExitInitializationMode. The closed loop runs in turns, in-process then with `--target`, the ratio of their"
            " median wall times.", ""]
    lines += [
        "## Notes",
        "",
        f"- The machine has {os.cpu_count()} logical CPUs shared with other sessions. \"Other processes' cores\" is the machine's"
        " busy CPU time minus this benchmark's process tree's, over the part's wall time (psutil): the average number of cores"
        " others took meanwhile. Where it is not near 0 the part competed for the cores and its figures are pessimistic.",
        "- The VM's speed drifts by tens of per cent over seconds to minutes with the load of its host, which the figures"
        " above cannot see (it is not another process of this machine): the orbit part takes the fastest of interleaved"
        " rounds, the closed loop measures bare brahe right before the loop, the campaigns alternate worker counts.",
        "- Ratios are judged on the CPU time of this process (the FMUs run in it; the machine is shared, and CPU time"
        " is what another process's load disturbs least); wall-time ratios are given beside them.",
        "- The gnss and orbit goals are judged on each figure: the model's own work, and the FMU's through fmpy (the model"
        " plus pythonfmu's and fmpy's per-call and per-variable costs), both through fmpy's FMU2Slave API (which builds"
        " its ctypes arrays at every call) and as the testbed's master drives the FMU (master.engine.fmi.FmuUnit: fmpy's FMI"
        " functions on arrays prepared once).",
        "- How each part was profiled and sped up: bench/*profile*.md.",
        "",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=5000, help="flight-core calls timed")
    ap.add_argument("--gnss-days", type=float, default=1.0)
    ap.add_argument("--gnss-repeats", type=int, default=3)
    ap.add_argument("--orbit-days", type=float, default=1.0)
    ap.add_argument("--loop-days", type=float, default=10.0)
    ap.add_argument("--campaign-runs", type=int, default=8)
    ap.add_argument("--campaign-days", type=float, default=0.5)
    ap.add_argument("--campaign-repeats", type=int, default=2, help="campaigns per worker count, interleaved; the best is used")
    ap.add_argument("--link-steps", type=int, default=5000, help="steps of each round-trip measurement of the link")
    ap.add_argument("--link-repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="tiny lengths: checks the script, not the product")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "RESULTS.md")
    args = ap.parse_args(argv)
    if args.quick:
        args.calls, args.gnss_days, args.orbit_days, args.loop_days, args.campaign_days = 500, 0.05, 0.1, 0.2, 0.05
        args.link_steps, args.link_repeats = 500, 1
    from master.fmutools.build import UNITS, ensure_built

    for name in UNITS:  # built before any timing
        ensure_built(name)
    from master.results.provenance import cpu_name

    t_start = time.perf_counter()
    dirty = machine.git("status", "--porcelain", "--untracked-files=no")
    r = {
        "command": " ".join(["python bench/run_all.py", *(argv if argv is not None else sys.argv[1:])]),
        "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "commit": machine.commit(),
        "dirty": ", ".join(line[3:] for line in dirty.splitlines()),
        "uname": " ".join(platform.uname()),
        "cpu": cpu_name(),
        "load_start": _load(),
    }

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="taff-bench-") as tmp:
        work = Path(tmp)
        say("1/7 flight-core call ...")
        r["flight_core"] = bench_flight_core(args.calls)
        say(f"    median {r['flight_core']['median_us']:.1f} us\n2/7 gnss unit ({args.gnss_days:g} day x {args.gnss_repeats}) ...")
        r["gnss"] = bench_gnss(args.gnss_days, args.gnss_repeats)
        say(f"    model {r['gnss']['model_us'][0]:.1f} us, fmu {r['gnss']['fmu_us'][0]:.1f} us\n3/7 orbit unit vs bare brahe ({args.orbit_days:g} day) ...")
        r["orbit"] = bench_orbit(args.orbit_days)
        say(f"    CPU: bare {r['orbit']['bare_s'][1]:.2f} s, unit {r['orbit']['unit_s'][1]:.2f} s, fmu {r['orbit']['fmu_s'][1]:.2f} s\n"
            f"4/7 bare brahe and closed loop ({args.loop_days:g} days) ...")
        r["closed_loop"] = bench_closed_loop(args.loop_days, work)
        say(f"    bare {r['closed_loop']['bare_cpu_s']:.1f} s, loop {r['closed_loop']['cpu_s']:.1f} s CPU ({r['closed_loop']['cpu_ratio']:.2f}x)\n"
            f"5/7 campaign of {args.campaign_runs} x {args.campaign_days:g} day on 1 and 2 workers ...")
        # interleaved 1, 2, 1, 2 ... workers: contention by other sessions drifts over minutes, and the
        # best of each count is the least disturbed measurement of it
        r["campaign_all"] = [bench_campaign(args.campaign_runs, args.campaign_days, w, work)
                             for _ in range(args.campaign_repeats) for w in (1, 2)]
        r["campaign"] = [min((c for c in r["campaign_all"] if c["workers"] == w), key=lambda c: c["runs_phase_s"]) for w in (1, 2)]
        say(f"7/7 the hardware-in-the-loop link ({args.link_steps} steps x {args.link_repeats}, closed loop {args.loop_days:g} days x 2) ...")
        r["link"] = bench_link(args.loop_days, args.link_steps, args.link_repeats)
    r["montecarlo"] = montecarlo_evidence()
    r["load_end"] = _load()
    r["total_s"] = time.perf_counter() - t_start
    text = _markdown(r, args)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
